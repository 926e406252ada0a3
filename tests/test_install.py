"""What the install declares (pyproject.toml) against what the code imports: every import is
declared, the core install imports every module of orchestration, and code that needs an extra
says which to install, in one line, when its package is missing."""
from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import textwrap
import tomllib
from functools import cache
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
PACKAGES = ("plant_fmu", "estimator_fmu", "fmu_common", "orchestration")
FOLDERS = (*PACKAGES, "tests", "benchmarks", "docs", "research")
# modules that run inside an FMI 3.0 FMU, which only the fmi3 extra builds
FMI3_ONLY = {"fmu_common/slave3.py", "plant_fmu/heartlander_plant_fmi3.py", "estimator_fmu/heartlander_estimator_fmi3.py"}
# every extra's import names, hidden from a child interpreter to stand for an install without them
EXTRA_MODULES = ("dask", "distributed", "pyarrow", "pythonfmu3", "fmu_manipulation_toolbox", "libcosimpy", "ecospy")


def _name(requirement: str) -> str:
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", requirement).group(0)).lower()


def _extras_of(requirement: str) -> list[str]:
    found = re.match(r"[A-Za-z0-9_.-]+\[([^\]]+)\]", requirement)
    return [e.strip() for e in found.group(1).split(",")] if found else []


def _requirements(dist: str, extras: list[str]) -> set[str]:
    """The distributions that `dist[extras]` pulls in beyond `dist` itself, from its metadata."""
    pulled = set()
    for line in metadata.requires(dist) or []:
        requirement, _, marker = line.partition(";")
        if any(re.search(rf"extra\s*==\s*['\"]{re.escape(e)}['\"]", marker) for e in extras):
            pulled.add(_name(requirement))
    return pulled


@cache
def declared(part: str | None = None) -> frozenset[str]:
    """The distributions the core (part None) or one extra declares, with the extras they name."""
    found: set[str] = set()
    for requirement in PROJECT["dependencies"] if part is None else PROJECT["optional-dependencies"][part]:
        name, extras = _name(requirement), _extras_of(requirement)
        if name == PROJECT["name"]:
            found |= {d for extra in extras for d in declared(extra)}
            continue
        found.add(name)
        if extras:
            found |= _requirements(name, extras)
    return frozenset(found)


def everything_declared() -> frozenset[str]:
    return declared().union(*(declared(part) for part in PROJECT["optional-dependencies"]))


def _sources() -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py"))


LOCAL = {p.stem for p in _sources()} | set(FOLDERS)


@cache
def imports(path: Path) -> list[tuple[str, bool]]:
    """(top-level module, imported at module level) of every absolute import in the file."""
    tree = ast.parse(path.read_text(), str(path))
    inside = {id(node) for fn in ast.walk(tree) if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
              for node in ast.walk(fn)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name.partition(".")[0], id(node) not in inside) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module.partition(".")[0], id(node) not in inside))
    return found


@cache
def _installed() -> dict[str, list[str]]:
    return metadata.packages_distributions()


def distribution(module: str) -> str:
    """The distribution that installs `module` (its own name where none installed says so)."""
    return _name(_installed().get(module, [module])[0])


def third_party(path: Path) -> list[tuple[str, bool]]:
    return [(m, top) for m, top in imports(path) if m not in sys.stdlib_module_names and m not in LOCAL]


def test_every_import_is_declared():
    undeclared = sorted({f"{p.relative_to(ROOT)}: {m} ({distribution(m)})" for p in _sources()
                         for m, _ in third_party(p) if distribution(m) not in everything_declared()})
    assert undeclared == []


def test_the_check_finds_an_undeclared_import(tmp_path):
    module = tmp_path / "probe.py"
    module.write_text("import numpy\nimport yaml\n\ndef later():\n    import pyarrow\n")
    assert third_party(module) == [("numpy", True), ("yaml", True), ("pyarrow", False)]
    assert distribution("numpy") in declared() and distribution("yaml") not in everything_declared()
    assert "distributed" in declared("sweep") and "distributed" not in declared()  # dask's own extra


def test_the_installed_packages_import_at_module_level_only_what_the_core_declares():
    extra = sorted(f"{p.relative_to(ROOT)}: {m}" for folder in PACKAGES for p in (ROOT / folder).rglob("*.py")
                   if p.relative_to(ROOT).as_posix() not in FMI3_ONLY
                   for m, top in third_party(p) if top and distribution(m) not in declared())
    assert extra == []


def _without_extras(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """`code` in a fresh interpreter in which no extra's package can be imported."""
    hide = f"import sys\nsys.modules.update(dict.fromkeys({EXTRA_MODULES!r}))\n"
    return subprocess.run([sys.executable, "-c", hide + textwrap.dedent(code)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


# What code that needs an extra does without it, each case one call in one child interpreter
# (the interpreter's start and the imports cost more than the calls).
CASES = {
    "dask": "from orchestration.sweeps.runner import client_for\nclient_for().__enter__()",
    "arrow-table": "from orchestration.sweeps.table import arrow_table\narrow_table(None, [])",
    "parquet": "from orchestration.sweeps.runner import consolidate\nconsolidate(None, '.')",
    "libcosim": "HOSTS['libcosim'](SSP, 0.02, 0.01, 'stepping')",
    "ecospy": "HOSTS['ecospy'](SSP, 0.02, 0.01, 'stepping')",
}


@pytest.fixture(scope="module")
def without_extras(fmu_dir, tmp_path_factory) -> dict:
    """{case: the one-line error it gave} for CASES, "modules": every orchestration module
    imported, "hidden": an extra's package could not be, "build": `heartlander build --fmi 3`'s
    exit status and stderr."""
    from orchestration.cosim.ssp import write_ssp
    folder = tmp_path_factory.mktemp("extras")
    ssp = write_ssp(fmu_dir, folder / "HeartLander.ssp")
    modules = sorted(".".join(p.relative_to(ROOT).with_suffix("").parts) for p in (ROOT / "orchestration").rglob("*.py"))
    done = _without_extras(f"""
        import contextlib, importlib, io, json
        from pathlib import Path
        found = {{}}
        for name in {modules!r}:
            importlib.import_module(name)
        found["modules"] = True
        try:
            import pyarrow
            found["hidden"] = False
        except ImportError:
            found["hidden"] = True
        from orchestration.cosim.hosts import HOSTS, HostError
        from orchestration.extras import MissingExtra
        SSP = Path({str(ssp)!r})
        for case, code in {CASES!r}.items():
            try:
                exec(code)
                found[case] = None
            except (MissingExtra, HostError) as error:
                found[case] = str(error)
        from orchestration.cli import main
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            status = main(["build", "--fmi", "3", "--out", {str(folder / "build")!r}])
        found["build"] = [status, err.getvalue()]
        print(json.dumps(found))
    """)
    assert done.returncode == 0, done.stderr
    return {**json.loads(done.stdout.strip().splitlines()[-1]), "folder": folder}


def test_every_module_of_orchestration_imports_on_the_core_install(without_extras):
    assert without_extras["modules"] and without_extras["hidden"]  # and the extras were hidden there


@pytest.mark.parametrize("case", ["dask", "arrow-table", "parquet"])
def test_a_sweep_without_its_extra_says_to_install_it(without_extras, case):
    assert re.fullmatch(r"(distributed|pyarrow) is not installed \(.+\): pip install 'heartlander\[sweep\]'",
                        without_extras[case])


def test_the_fmi3_build_without_its_extra_exits_1_with_one_line(without_extras):
    assert without_extras["build"] == [1, "heartlander build: pythonfmu3 is not installed (the FMI 3.0 twins): "
                                          "pip install 'heartlander[fmi3]'\n"]
    assert not (without_extras["folder"] / "build" / "fmi3").exists()


@pytest.mark.parametrize("host", ["libcosim", "ecospy"])
def test_a_host_without_its_extra_says_to_install_it(without_extras, host):
    message = without_extras[host]
    assert len(message.splitlines()) == 1 and "(pip install 'heartlander[hosts]')" in message


def test_an_unknown_extra_is_refused():
    from orchestration.extras import install_command, require
    with pytest.raises(ValueError, match="no extra named 'plots'"):
        install_command("plots")
    assert require("numpy", "sweep").__name__ == "numpy"  # present: the module itself


def test_every_c_source_is_package_data():
    """A wheel install builds the shim and the container's guard too: every C source and header
    a package holds (in its own folder or a data folder below it) is shipped with it."""
    import fnmatch
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = setuptools["packages"]
    found = 0
    for package in packages:
        folder = ROOT.joinpath(*package.split("."))
        for source in (p for p in folder.rglob("*") if p.suffix in (".c", ".h")):
            owner = source.parent
            while ".".join(owner.relative_to(ROOT).parts) not in packages:
                owner = owner.parent  # the nearest package holds it (a data folder has no __init__)
            if owner != folder:
                continue  # a subpackage's own
            name = source.relative_to(folder).as_posix()
            found += 1
            assert any(fnmatch.fnmatch(name, pattern) for pattern in setuptools["package-data"].get(package, [])), \
                (package, name)
    assert found
