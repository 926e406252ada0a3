"""Build the FMUs with pythonfmu (FMI 2.0) or their twins with pythonfmu3 (FMI 3.0), each in a
fresh interpreter. The FMI 3.0 twins go to `<out>/fmi3/` under the same FMU names.

pythonfmu's builder imports the slave script with its folder first on sys.path and
leaves it there; a child process keeps that away from the caller. Where a C compiler is
present, `orchestration.cosim.shim` then puts its binary in front of pythonfmu's in the FMI 2.0 FMUs
(so that native hosts run them without preparation); elsewhere they keep pythonfmu's binary.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import estimator_fmu
import fmu_common
import plant_fmu

from .cosim.shim import HERE as SHIM_DIR
from .cosim.shim import ShimError, install_shim
from .extras import require


@dataclass(frozen=True)
class FmuRecipe:
    name: str
    script: Path
    packages: tuple[Path, ...]
    fmi: int = 2


def _package_dir(module) -> Path:
    return Path(module.__file__).resolve().parent


FMI3_DIR = "fmi3"  # the FMI 3.0 twins' subfolder of the FMU folder


def recipes(fmi: int = 2) -> list[FmuRecipe]:
    if fmi not in (2, 3):
        raise ValueError(f"FMI version must be 2 or 3, got {fmi}")
    common = _package_dir(fmu_common)
    plant, estimator = _package_dir(plant_fmu), _package_dir(estimator_fmu)
    suffix = "" if fmi == 2 else "_fmi3"
    found = [FmuRecipe("HeartLanderPlant", plant / f"heartlander_plant{suffix}.py", (plant, common), fmi)]
    script = estimator / f"heartlander_estimator{suffix}.py"
    if script.exists():
        found.append(FmuRecipe("HeartLanderEstimator", script, (estimator, common), fmi))
    return found


def build_fmu(recipe: FmuRecipe, out_dir: Path) -> Path:
    """Build one FMU into out_dir; raises RuntimeError with the builder's last line on failure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "orchestration.build", str(recipe.fmi), str(recipe.script), str(out_dir),
               *map(str, recipe.packages)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
        raise RuntimeError(f"building {recipe.name}.fmu failed: {lines[-1]}")
    fmu = out_dir / f"{recipe.name}.fmu"
    try:
        if recipe.fmi == 2:
            install_shim(fmu)
    except ShimError as error:
        raise RuntimeError(f"building {recipe.name}.fmu failed: {error}") from None
    return fmu


def build_all(out_dir: Path, fmi: int = 2) -> list[Path]:
    """Build both FMUs into out_dir (FMI 2.0) or out_dir/fmi3 (FMI 3.0)."""
    if fmi == 3:
        require("pythonfmu3", "fmi3")
    target = Path(out_dir) if fmi == 2 else Path(out_dir) / FMI3_DIR
    return [build_fmu(recipe, target) for recipe in recipes(fmi)]


def stale(out_dir: Path) -> bool:
    """Whether an FMU in out_dir is missing or older than a source file it is built from."""
    for recipe in recipes():
        fmu = Path(out_dir) / f"{recipe.name}.fmu"
        if not fmu.exists():
            return True
        built = fmu.stat().st_mtime
        sources = [recipe.script, *(f for package in recipe.packages for f in package.rglob("*.py")),
                   *SHIM_DIR.glob("*.[ch]"), *SHIM_DIR.glob("*.py")]
        if any(f.stat().st_mtime > built for f in sources):
            return True
    return False


def _child(fmi: str, script: str, out_dir: str, *packages: str) -> None:
    if fmi == "3":
        from pythonfmu3.builder import FmuBuilder as Builder3
        Builder3.build_FMU(script, dest=out_dir, project_files=list(packages))
        return
    from pythonfmu.builder import FmuBuilder

    FmuBuilder.build_FMU(script, dest=out_dir, project_files=list(packages),
                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)


if __name__ == "__main__":
    _child(*sys.argv[1:])
