"""Build FMUs with pythonfmu (FMI 2.0) or their twins with pythonfmu3 (FMI 3.0), each in a
fresh interpreter. The FMI 3.0 twins go to `<out>/fmi3/` under the same FMU names.

A recipe names an FMU, its slave script and the packages that travel in its resources: the
script's own package and the run-time part of this kit (everything but the build, the shim
and the host environment, which only build FMUs). `RECIPES` lists the project's FMUs by
package and script name; the kit imports none of them.

pythonfmu's builder imports the slave script with its folder first on sys.path and
leaves it there; a child process keeps that away from the caller. What an FMU carries is
staged under a package of its own (`fmu_common.namespace`), so that FMUs in one process each
run their own Python. Where a C compiler is present, `fmu_common.shim` then puts its binary in
front of pythonfmu's (pythonfmu3's) in every FMU (so that native hosts run them without
preparation); elsewhere they keep pythonfmu's binary. Each FMU then documents itself
(`fmu_common.documentation`: its pages, picture, licences and the model description's version,
author, copyright and licence). With `standalone`, `fmu_common.standalone` then puts the build
interpreter inside each FMU.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .documentation import carried_licences, document, project_metadata
from .namespace import SLAVE_SUFFIX, stage
from .shim import HERE as SHIM_DIR
from .shim import ShimError, has_shim, install_shim
from .standalone import StandaloneError, make_standalone

KIT = Path(__file__).resolve().parent
# The kit's modules that build FMUs and stay out of them.
BUILD_ONLY = ("build.py", "documentation.py", "host_env.py", "namespace.py", "standalone.py", "shim", "__pycache__")
# The project's FMUs: (FMU name, package, slave script's stem; FMI 3.0: the stem + "_fmi3").
RECIPES = (("HeartLanderPlant", "plant_fmu", "heartlander_plant"),
           ("HeartLanderEstimator", "estimator_fmu", "heartlander_estimator"))


@dataclass(frozen=True)
class FmuRecipe:
    name: str
    script: Path
    packages: tuple[Path, ...]
    fmi: int = 2


def _package_dir(name: str) -> Path:
    """The folder of an importable package, found without importing it, and never an FMU's copy:
    an FMU run in this process (fmpy) leaves its resources' packages in sys.modules and its
    resources folder (holding slavemodule.txt) on sys.path."""
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        spec = find(name, None) if find is not None else None
        if spec is None or not spec.submodule_search_locations:
            continue
        folder = Path(next(iter(spec.submodule_search_locations))).resolve()
        if not (folder.parent / "slavemodule.txt").exists():
            return folder
    raise RuntimeError(f"no package named {name!r} to build an FMU from")


FMI3_DIR = "fmi3"  # the FMI 3.0 twins' subfolder of the FMU folder


def recipes(fmi: int = 2) -> list[FmuRecipe]:
    if fmi not in (2, 3):
        raise ValueError(f"FMI version must be 2 or 3, got {fmi}")
    suffix = "" if fmi == 2 else "_fmi3"
    found = []
    for name, package, stem in RECIPES:
        folder = _package_dir(package)
        script = folder / f"{stem}{suffix}.py"
        if script.exists():
            found.append(FmuRecipe(name, script, (folder, KIT), fmi))
    return found


def build_fmu(recipe: FmuRecipe, out_dir: Path) -> Path:
    """Build one FMU into out_dir; raises RuntimeError with the builder's last line on failure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="heartlander-build-") as folder:
        packages = [_run_time_kit(Path(folder) / "kit") if p == KIT else p for p in recipe.packages]
        script = stage(recipe.script, packages, Path(folder) / "staged")
        namespace = script.parent / script.stem.removesuffix(SLAVE_SUFFIX)
        command = [sys.executable, "-m", "fmu_common.build", str(recipe.fmi), str(script), str(out_dir), str(namespace)]
        done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
        raise RuntimeError(f"building {recipe.name}.fmu failed: {lines[-1]}")
    fmu = out_dir / f"{recipe.name}.fmu"
    try:
        shimmed = install_shim(fmu)
    except ShimError as error:
        raise RuntimeError(f"building {recipe.name}.fmu failed: {error}") from None
    document(fmu, project_metadata(recipe.packages[0].name), carried_licences(recipe.fmi, shimmed))
    return fmu


def _run_time_kit(folder: Path) -> Path:
    """A copy of the kit without its build-only modules, in `folder`/fmu_common."""
    return Path(shutil.copytree(KIT, folder / KIT.name, ignore=lambda _, names: [n for n in names if n in BUILD_ONLY]))


def _require_fmi3() -> None:
    """The FMI 3.0 twins need pythonfmu3, which only the install's fmi3 extra brings."""
    try:
        import pythonfmu3  # noqa: F401
    except ImportError:
        raise RuntimeError("pythonfmu3 is not installed (the FMI 3.0 twins): pip install 'heartlander[fmi3]'") from None


def build_all(out_dir: Path, fmi: int = 2, standalone: bool = False) -> list[Path]:
    """Build both FMUs into out_dir (FMI 2.0) or out_dir/fmi3 (FMI 3.0); `standalone`: each
    carrying its own interpreter."""
    if fmi == 3:
        _require_fmi3()
    target = Path(out_dir) if fmi == 2 else Path(out_dir) / FMI3_DIR
    fmus = [build_fmu(recipe, target) for recipe in recipes(fmi)]
    if standalone:
        try:
            if not all(has_shim(fmu) for fmu in fmus):
                raise StandaloneError("a standalone FMU needs the binary shim: a C compiler, HEARTLANDER_NO_SHIM "
                                      "unset, and an FMI version whose FMUs get the shim")
            make_standalone(fmus)
        except StandaloneError as error:
            raise RuntimeError(f"building standalone FMUs failed: {error}") from None
    return fmus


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
        Builder3.build_FMU(script, dest=out_dir, project_files=list(packages), canGetAndSetFMUState=True,
                           canSerializeFMUState=True, canHandleVariableCommunicationStepSize=True)
        return
    from pythonfmu.builder import FmuBuilder

    FmuBuilder.build_FMU(script, dest=out_dir, project_files=list(packages),
                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)


if __name__ == "__main__":
    _child(*sys.argv[1:])
