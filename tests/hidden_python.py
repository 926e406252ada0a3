"""Commands run where no Python is visible: a mount namespace (`unshare -m`) in which empty
folders are bound over every Python installation, pyenv, the venvs and the interpreters'
files, and an environment holding only PATH=/usr/bin:/bin."""
from __future__ import annotations

import glob
import os
import shlex
import subprocess
import sys
import tempfile
from functools import cache
from pathlib import Path

BARE_PATH = "/usr/bin:/bin"
PYTHON_FOLDERS = ("/usr/lib/python3*", "/usr/local/lib/python3*", "/root/.pyenv", "/opt/python*",
                  "/work/*/.venv", "/work/*/*/.venv", "/tmp/*/pyvenv.cfg")
PYTHON_FILES = ("/usr/lib/x86_64-linux-gnu/libpython*", "/usr/lib/libpython*", "/usr/local/lib/libpython*",
                "/usr/bin/python*", "/usr/local/bin/python*")


@cache
def can_hide() -> bool:
    """Whether this process may make a mount namespace (root, unshare and mount present)."""
    try:
        return subprocess.run(["unshare", "-m", "sh", "-c", "mount --bind / /mnt 2>/dev/null || exit 1"],
                              capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def python_folders(extra: tuple[str, ...] = ()) -> list[str]:
    """The folders to hide: the build interpreter's prefixes, every venv, the system's Pythons."""
    found = {sys.prefix, sys.base_prefix, *(os.environ.get(k, "") for k in ("VIRTUAL_ENV", "PYENV_ROOT")), *extra}
    for pattern in PYTHON_FOLDERS:
        for path in glob.glob(pattern):
            found.add(str(Path(path).parent) if path.endswith("pyvenv.cfg") else path)
    folders = sorted(str(Path(p).resolve()) for p in found if p and Path(p).is_dir())
    # one inside another is hidden with it (and no longer a mount point once the outer is bound over)
    return [f for f in folders if not any(Path(f).is_relative_to(o) and f != o for o in folders)]


def python_files() -> list[str]:
    """The interpreters' files, resolved: a link is hidden with what it points at."""
    return sorted({str(Path(p).resolve()) for pattern in PYTHON_FILES for p in glob.glob(pattern) if Path(p).is_file()})


@cache
def _empty_folder() -> str:
    return tempfile.mkdtemp(prefix="heartlander-hidden-")


def hidden(command: list[str], env: dict[str, str] | None = None, folders: tuple[str, ...] = (),
           files: tuple[str, ...] = ()) -> list[str]:
    """`command` in a mount namespace where `folders` are empty and `files` /dev/null, with `env`
    (default PATH=/usr/bin:/bin alone)."""
    mounts = [f"mount --bind /dev/null {shlex.quote(file)}" for file in files]  # first: some lie in the folders
    mounts += [f"mount --bind {shlex.quote(_empty_folder())} {shlex.quote(folder)}" for folder in folders]
    environment = " ".join(shlex.quote(f"{k}={v}") for k, v in (env or {"PATH": BARE_PATH}).items())
    script = " && ".join([*mounts, f"exec env -i {environment} {shlex.join(command)}"])
    return ["unshare", "-m", "sh", "-c", script]


def without_python(command: list[str], env: dict[str, str] | None = None) -> list[str]:
    """`command` with every Python on the machine hidden."""
    return hidden(command, env, tuple(python_folders()), tuple(python_files()))


def machine_pythons_with_numpy() -> list[str]:
    """The places the shim searches that hold a Python of this minor version with numpy."""
    minor = f"{sys.version_info[0]}.{sys.version_info[1]}"
    found = []
    for prefix in ["/usr/local", "/usr"]:
        libraries = glob.glob(f"{prefix}/lib/libpython{minor}.so.1.0") + glob.glob(f"{prefix}/lib/*/libpython{minor}.so.1.0")
        sites = [f"{prefix}/lib/python{minor}/site-packages", f"{prefix}/local/lib/python{minor}/dist-packages",
                 f"{prefix}/lib/python3/dist-packages"]
        if libraries and any(Path(s, "numpy", "__init__.py").is_file() for s in sites):
            found.append(prefix)
    return found
