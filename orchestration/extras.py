"""The optional parts of the install (pyproject.toml's extras) and the one error that names the
part to add when code that needs one runs without it.

The core install runs the FMUs, the master, the scenarios and the report; a sweep, the FMI 3.0
twins, the closed-loop container and the other FMI hosts each need an extra.
"""
from __future__ import annotations

import importlib
from types import ModuleType

# {extra: what it serves}
EXTRAS = {"sweep": "Monte Carlo sweeps on Dask, their Parquet table",
          "fmi3": "the FMI 3.0 twins",
          "container": "the closed loop as one FMU (fmu-manipulation-toolbox)",
          "hosts": "the other FMI hosts: libcosim and Ecos"}


class MissingExtra(RuntimeError):
    """A package of an extra is not importable; the message is one line naming the extra."""


def install_command(extra: str) -> str:
    """The command that installs `extra` into this environment."""
    if extra not in EXTRAS:
        raise ValueError(f"no extra named {extra!r}: one of {', '.join(EXTRAS)}")
    return f"pip install 'heartlander[{extra}]'"


def require(module: str, extra: str) -> ModuleType:
    """`module` imported, or MissingExtra naming `extra`: its package is in that extra only."""
    command = install_command(extra)
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtra(f"{module.partition('.')[0]} is not installed ({EXTRAS[extra]}): {command}") from None
