"""The FMU kit: what makes and hardens a pythonfmu FMU, knowing no model.

Its public face: `DeclaredSlave` (the FMI 2.0 slave base, `fmu_common.slave`), `build_fmu` and
`build_all` (`fmu_common.build`), and the state codec `encode`/`decode` (`fmu_common.state`).
They load on first use, so that a model importing `fmu_common.phase` pulls in neither
pythonfmu nor the build.
"""
from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = {"DeclaredSlave": "slave", "build_fmu": "build", "build_all": "build", "encode": "state", "decode": "state"}


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'fmu_common' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)


__all__ = sorted(_PUBLIC)
