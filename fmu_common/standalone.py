"""Put the build interpreter inside a built FMU: `heartlander build --standalone`.

A standalone FMU carries what its Python needs, under `resources/python3.X/` (a Python prefix):

    lib/libpython3.X.so.1.0            the shared libpython, its debug symbols stripped
    lib/python3X.zip                   the standard library the models import, byte-compiled
    lib/python3.X/lib-dynload/         the standard library's extension modules they import, stripped
    lib/python3.X/site-packages/       numpy and numpy.libs, without tests, headers, f2py, distutils
    licenses/                          Python's LICENSE.txt; numpy/: numpy's (OpenBLAS, LAPACK, GCC
                                       runtime included) and its vendored code's

`resources/python-env.txt` then says `standalone=python3.X`: the shim loads that libpython with
that prefix as PYTHONHOME when the host process has no Python (a Python host keeps its own),
and the model description declares `needsExecutionTool="false"`.

Which modules: for each FMU of a build, a child process imports its slave from its own resources,
runs it through its life cycle (steps, gets, a state saved, serialized and restored) and reports
`sys.modules`; the standard library's modules and packages among them, for all the FMUs of the
build together, go in whole (the first FMU's Python serves all in one process), numpy goes in
whole, any other third-party package is refused (a standalone FMU can carry numpy only).
"""
from __future__ import annotations

import importlib.metadata
import io
import json
import py_compile
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from .host_env import libpython

VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"
PREFIX = f"resources/python{VERSION}"
STDLIB_ZIP = f"lib/python{VERSION.replace('.', '')}.zip"
DYNLOAD = f"lib/python{VERSION}/lib-dynload"
SITE = f"lib/python{VERSION}/site-packages"
ENV_FILE = "resources/python-env.txt"
CARRIED = ("numpy",)  # the third-party packages a standalone FMU carries
# Modules a failing call imports (an exception's traceback, a warning) though a good run may not.
ON_ERROR = ("traceback", "linecache", "tokenize", "warnings", "encodings")
# Folders of numpy left out: tests, C headers, and the build tools (f2py, distutils) a model never runs.
LEFT_OUT = ("tests", "__pycache__", "include", "_pyinstaller", "f2py", "distutils")

_DRIVER = r"""
import importlib, json, sys
startup = sorted(sys.modules)
resources = sys.argv[1]
sys.path.insert(0, resources)
name = open(resources + "/slavemodule.txt").read().strip()
module = importlib.import_module(name)
cls = next(c for c in vars(module).values()
           if isinstance(c, type) and c.__module__ == module.__name__ and hasattr(c, "do_step"))
slave = cls(instance_name="record", resources=resources, visible=False)
fmi3 = hasattr(slave, "get_float64")  # pythonfmu3's Fmi3Slave, else pythonfmu's Fmi2Slave
slave.setup_experiment(0.0) if fmi3 else slave.setup_experiment(0.0, None, None)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
get = slave.get_float64 if fmi3 else slave.get_real
reals = [v.value_reference for v in slave.vars.values() if type(v).__name__ in ("Real", "Float64")]
t = 0.0
for _ in range(20):
    slave.do_step(t, 0.001)
    t += 0.001
    get(reals)
state = slave._get_fmu_state()
slave._set_fmu_state(cls._fmu_state_from_bytes(cls._fmu_state_to_bytes(state)))
slave.do_step(t, 0.001)
slave.terminate()
for extra in sys.argv[2:]:
    importlib.import_module(extra)
print(json.dumps({"startup": startup,
                  "modules": {n: getattr(m, "__file__", None) for n, m in list(sys.modules.items())}}))
"""


class StandaloneError(RuntimeError):
    """A standalone FMU could not be made; the message says why, in one line."""


def imported_modules(fmu: Path) -> dict[str, str | None]:
    """{module name: its file} after the FMU's slave, from its own resources, ran its life cycle;
    without the third-party modules that the build environment's .pth files import at start."""
    with tempfile.TemporaryDirectory(prefix="heartlander-standalone-") as folder:
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder, [n for n in archive.namelist() if n.startswith("resources/")])
        done = subprocess.run([sys.executable, "-I", "-c", _DRIVER, f"{folder}/resources", *ON_ERROR],
                              capture_output=True, text=True, cwd=folder)
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or ["no output"]
        raise StandaloneError(f"running {fmu.name}'s slave to find its modules failed: {lines[-1]}")
    found = json.loads(done.stdout.strip().splitlines()[-1])
    return {name: file for name, file in found["modules"].items()
            if name not in found["startup"] or file is None or "site-packages" not in Path(file).parts}


def _stdlib() -> tuple[Path, Path]:
    stdlib = Path(sysconfig.get_paths()["stdlib"]).resolve()  # the base interpreter's, in a venv too
    return stdlib, stdlib / "lib-dynload"


def stdlib_files(modules: dict[str, str | None]) -> tuple[set[Path], set[Path]]:
    """(the standard library's .py files, its extension modules) that `modules` came from: a
    package in whole, with every package above it; StandaloneError for a third-party package
    other than numpy."""
    stdlib, dynload = _stdlib()
    sources: set[Path] = set()
    extensions: set[Path] = set()
    for name, file in modules.items():
        if file is None:
            continue  # built in or frozen
        path = Path(file).resolve()
        if path.is_relative_to(dynload):
            extensions.add(path)
        elif path.is_relative_to(stdlib) and "site-packages" not in path.parts:
            top = stdlib / path.relative_to(stdlib).parts[0]
            sources.update([top] if top.suffix == ".py" else _package_sources(top))
        elif "site-packages" in path.parts and name.split(".")[0] not in CARRIED and "resources" not in path.parts:
            raise StandaloneError(f"the model imports {name} ({path}): a standalone FMU carries only "
                                  f"{', '.join(CARRIED)} and the standard library")
    return sources, extensions


def _package_sources(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*.py") if not {"tests", "test", "__pycache__"} & set(p.parts)]


def stdlib_zip(sources: set[Path]) -> bytes:
    """The modules byte-compiled (sourceless .pyc) in an uncompressed zip: the FMU's own zip
    compresses it, and zipimport then needs no zlib to start."""
    stdlib = _stdlib()[0]
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory() as folder, zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as out:
        for source in sorted(sources):
            name = source.relative_to(stdlib).with_suffix(".pyc").as_posix()
            compiled = Path(folder) / "module.pyc"
            py_compile.compile(str(source), cfile=str(compiled), dfile=name[:-1], doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
            out.write(compiled, name)
    return buffer.getvalue()


def stripped(library: Path, folder: Path, name: str | None = None) -> Path:
    """A copy of a shared library in `folder`, without debug symbols where `strip` exists."""
    copy = Path(shutil.copy2(library.resolve(), folder / (name or library.name)))
    strip = shutil.which("strip")
    if strip is not None:
        subprocess.run([strip, "--strip-debug", str(copy)], check=True, capture_output=True)
    return copy


def carried_packages() -> dict[str, Path]:
    """{path inside site-packages: file} for numpy and numpy.libs, without tests and headers."""
    import numpy
    package = Path(numpy.__file__).resolve().parent
    files = {}
    for folder in (package, package.parent / "numpy.libs"):
        for path in folder.rglob("*"):
            relative = path.relative_to(package.parent)
            if path.is_file() and not set(LEFT_OUT) & set(relative.parts) and path.suffix != ".pyi":
                files[relative.as_posix()] = path
    return files


def licences() -> dict[str, bytes]:
    """{path under licenses/: text}: Python's licence, and numpy's licence files (its own, with the
    bundled OpenBLAS, LAPACK and GCC runtime's, and those of the code it vendors) under numpy/."""
    found = {"python-LICENSE.txt": (_stdlib()[0] / "LICENSE.txt").read_bytes()}
    for file in importlib.metadata.files("numpy") or []:
        parts = file.parts
        if not parts[0].endswith(".dist-info"):
            continue
        if "licenses" in parts[1:-1] or file.name.startswith(("LICENSE", "COPYING")):
            inner = parts[parts.index("licenses") + 1:] if "licenses" in parts else parts[1:]
            found["numpy/" + "/".join(inner)] = Path(file.locate()).read_bytes()
    if "numpy/LICENSE.txt" not in found:
        raise StandaloneError("numpy's installed metadata holds no LICENSE.txt to ship with it")
    return found


def standalone_env() -> str:
    return ("# A standalone FMU: the shim loads the Python under resources/ when the host has none\n"
            f"# (docs/fmu-binary-shim.md).\nstandalone=python{VERSION}\nversion={sys.version.split()[0]}\n")


def no_execution_tool(description: bytes) -> bytes:
    """The model description with needsExecutionTool="false" (FMI Cross-Check rule 9.1.3)."""
    changed, count = re.subn(rb'needsExecutionTool="true"', b'needsExecutionTool="false"', description)
    if count == 0 and b'needsExecutionTool="false"' not in description:
        changed = re.sub(rb"<(CoSimulation|ModelExchange)\b", rb'<\1 needsExecutionTool="false"', description)
    return changed


def make_standalone(fmus: list[Path]) -> list[Path]:
    """Rewrite built FMUs (with the shim) in place so that each carries its own interpreter, with
    the standard library that all of them import: in one process the first one's Python serves
    them all (a container of both, say)."""
    modules: dict[str, str | None] = {}
    for fmu in fmus:
        modules.update(imported_modules(Path(fmu)))
    files = stdlib_files(modules)
    return [_bundle(Path(fmu), *files) for fmu in fmus]


def _bundle(fmu: Path, sources: set[Path], extensions: set[Path]) -> Path:
    with tempfile.TemporaryDirectory(prefix="heartlander-standalone-") as folder:
        rewritten = Path(folder) / fmu.name
        with zipfile.ZipFile(fmu) as archive, zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as out:
            for info in archive.infolist():
                if info.filename == "modelDescription.xml":
                    out.writestr(info, no_execution_tool(archive.read(info)))
                elif info.filename != ENV_FILE and not info.filename.startswith(PREFIX + "/"):
                    out.writestr(info, archive.read(info))
            out.writestr(ENV_FILE, standalone_env())
            out.write(stripped(libpython(), Path(folder), f"libpython{VERSION}.so.1.0"),
                      f"{PREFIX}/lib/libpython{VERSION}.so.1.0")
            out.writestr(f"{PREFIX}/{STDLIB_ZIP}", stdlib_zip(sources))
            for extension in sorted(extensions):
                out.write(stripped(extension, Path(folder)), f"{PREFIX}/{DYNLOAD}/{extension.name}")
            for name, path in sorted(carried_packages().items()):
                out.write(path, f"{PREFIX}/{SITE}/{name}")
            for name, text in licences().items():
                out.writestr(f"{PREFIX}/licenses/{name}", text)
        shutil.move(str(rewritten), fmu)
    return fmu
