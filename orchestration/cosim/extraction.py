"""The folders FMUs are extracted into, and their removal once nothing uses them.

fmpy's `extract` unzips an FMU into a new temporary folder on each call, one per instance
here, and removes none. A folder has two users. One is its instance: the binary, the model
description and the resources, until fmi2FreeInstance. The other, for a pythonfmu FMU, is
the process: the binary imports the FMU's Python packages from resources/ into the one
sys.modules, and every later instance of that FMU in the process runs those modules, whose
further imports, tracebacks and package data are looked up in that folder. So `release`
removes a freed instance's folder at once unless a loaded module came from it; such a
folder is removed when the interpreter exits.
"""
from __future__ import annotations

import atexit
import os
import shutil
import sys
from pathlib import Path

from fmpy import extract as _extract

_AT_EXIT: set[Path] = set()  # folders the process's modules were imported from


def extract(fmu: Path) -> Path:
    """Unzip the FMU into a new temporary folder, which `release` removes."""
    return Path(_extract(str(fmu)))


def release(folder: Path) -> None:
    """The instance extracted into `folder` is freed: remove the folder now, or at exit if a
    loaded module was imported from it."""
    folder = Path(folder)
    if not imported_from(folder):
        shutil.rmtree(folder, ignore_errors=True)
        return
    if not _AT_EXIT:
        atexit.register(_remove_at_exit)
    _AT_EXIT.add(folder)


def imported_from(folder: Path) -> bool:
    """Whether a module in sys.modules was loaded from a file inside `folder`."""
    prefixes = tuple({str(folder) + os.sep, str(Path(folder).resolve()) + os.sep})
    return any(isinstance(f, str) and f.startswith(prefixes)
               for f in (getattr(m, "__file__", None) for m in list(sys.modules.values())))


def _remove_at_exit() -> None:
    for folder in _AT_EXIT:
        shutil.rmtree(folder, ignore_errors=True)
    _AT_EXIT.clear()
