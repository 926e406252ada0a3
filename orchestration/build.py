"""Build the FMUs with pythonfmu, each in a fresh interpreter.

pythonfmu's builder imports the slave script with its folder first on sys.path and
leaves it there; a child process keeps that away from the caller.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import estimator_fmu
import fmu_common
import plant_fmu


@dataclass(frozen=True)
class FmuRecipe:
    name: str
    script: Path
    packages: tuple[Path, ...]


def _package_dir(module) -> Path:
    return Path(module.__file__).resolve().parent


def recipes() -> list[FmuRecipe]:
    common = _package_dir(fmu_common)
    plant, estimator = _package_dir(plant_fmu), _package_dir(estimator_fmu)
    found = [FmuRecipe("HeartLanderPlant", plant / "heartlander_plant.py", (plant, common))]
    script = estimator / "heartlander_estimator.py"
    if script.exists():
        found.append(FmuRecipe("HeartLanderEstimator", script, (estimator, common)))
    return found


def build_fmu(recipe: FmuRecipe, out_dir: Path) -> Path:
    """Build one FMU into out_dir; raises RuntimeError with the builder's last line on failure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "orchestration.build", str(recipe.script), str(out_dir),
               *map(str, recipe.packages)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
        raise RuntimeError(f"building {recipe.name}.fmu failed: {lines[-1]}")
    return out_dir / f"{recipe.name}.fmu"


def build_all(out_dir: Path) -> list[Path]:
    return [build_fmu(recipe, out_dir) for recipe in recipes()]


def stale(out_dir: Path) -> bool:
    """Whether an FMU in out_dir is missing or older than a source file it is built from."""
    for recipe in recipes():
        fmu = Path(out_dir) / f"{recipe.name}.fmu"
        if not fmu.exists():
            return True
        built = fmu.stat().st_mtime
        sources = [recipe.script, *(f for package in recipe.packages for f in package.rglob("*.py"))]
        if any(f.stat().st_mtime > built for f in sources):
            return True
    return False


def _child(script: str, out_dir: str, *packages: str) -> None:
    from pythonfmu.builder import FmuBuilder

    FmuBuilder.build_FMU(script, dest=out_dir, project_files=list(packages),
                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)


if __name__ == "__main__":
    _child(*sys.argv[1:])
