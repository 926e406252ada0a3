"""The environment a native host (one that runs no Python of its own) needs for our FMUs.

pythonfmu's binary takes the Python C-API from the host process, so a native host must
preload this interpreter's shared libpython, start it at its home and find this
environment's packages. The binary shim (fmu_common.shim) records the same three things in
the FMU at build time; `heartlander host-env` prints them for FMUs without the shim.
"""
from __future__ import annotations

import importlib.metadata
import os
import sys
import sysconfig
from pathlib import Path


class HostEnvError(RuntimeError):
    """This interpreter cannot run our FMUs in a native host; the message says why, in one line."""


def libpython() -> Path:
    """This interpreter's shared libpython; HostEnvError if it was built without one."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise HostEnvError(f"{sys.executable} was built without a shared libpython (Py_ENABLE_SHARED=0): "
                           "a native host cannot run our FMUs with it")
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    for folder in (sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LIBPL")):
        if folder and name and (Path(folder) / name).exists():
            return Path(folder) / name
    raise HostEnvError(f"the shared libpython {name} of {sys.executable} is not in "
                       f"{sysconfig.get_config_var('LIBDIR')}")


def site_packages() -> list[Path]:
    """This environment's site-packages folders (where numpy and the hosts' packages are)."""
    paths = {sysconfig.get_paths()[key] for key in ("purelib", "platlib")}
    return sorted(Path(p) for p in paths if Path(p).is_dir())


def libtbb_dir() -> Path | None:
    """The folder of libtbb.so.12 from the PyPI `tbb` wheel, if installed (None: rely on the system's)."""
    try:
        files = importlib.metadata.files("tbb") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in files:
        if file.name == "libtbb.so.12":
            return Path(file.locate()).resolve().parent
    return None


def host_env() -> dict[str, str]:
    """LD_PRELOAD, PYTHONHOME, PYTHONPATH and (with the tbb wheel) LD_LIBRARY_PATH for a native host,
    and HEARTLANDER_PYTHON/HEARTLANDER_SITE_PACKAGES, which the shim takes first (python_loader.c).

    PYTHONHOME is the interpreter's base prefix, never a venv (there the embedded interpreter
    would not find its standard library), so that another python3 first on PATH is not taken.
    """
    packages = os.pathsep.join(map(str, site_packages()))
    env = {"LD_PRELOAD": str(libpython()), "PYTHONHOME": sys.base_prefix, "PYTHONPATH": packages,
           "HEARTLANDER_PYTHON": str(libpython()), "HEARTLANDER_SITE_PACKAGES": packages}
    tbb = libtbb_dir()
    if tbb is not None:
        env["LD_LIBRARY_PATH"] = str(tbb)
    return env


def native_env(prepared: bool = True, needed: dict[str, str] | None = None) -> dict[str, str]:
    """This process's environment for a native host's child process: with `prepared`, plus
    `needed` (default host_env()), its PYTHONPATH and LD_LIBRARY_PATH ahead of the caller's;
    unprepared, without LD_PRELOAD and PYTHONHOME and with only the library path of `needed`
    (a host's own libraries), as a user starts it."""
    needed = host_env() if needed is None else needed
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME")}
    if not prepared:
        needed = {k: v for k, v in needed.items() if k == "LD_LIBRARY_PATH"}
    env.update(needed)
    for name in ("PYTHONPATH", "LD_LIBRARY_PATH"):
        if name in needed and os.environ.get(name):
            env[name] = needed[name] + os.pathsep + os.environ[name]
    return env


def python_env() -> dict[str, str]:
    """What the shim records to start this interpreter in a native host (resources/python-env.txt);
    an empty libpython when there is no shared one (the shim then says so in a native host)."""
    try:
        library = str(libpython())
    except HostEnvError:
        library = ""
    return {"libpython": library, "home": sys.base_prefix, "stdlib": sysconfig.get_paths()["stdlib"],
            "path": os.pathsep.join(map(str, site_packages())), "version": sys.version.split()[0]}
