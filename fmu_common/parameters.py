"""Declared parameters: one dotted name, unit, description and valid range per setting.

The model cores declare their settings as dataclass fields made with `parameter`;
the FMU adapters register them under the same names, and `check_ranges` gives the
one error message format for a bad value: it names the parameter.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any


def parameter(name: str, default: Any, unit: str, description: str, *,
              low: float | None = None, high: float | None = None,
              low_open: bool = False, tunable: bool = False) -> Any:
    """A dataclass field carrying its FMI name, unit, description and valid range."""
    meta = dict(name=name, unit=unit, description=description, low=low, high=high,
                low_open=low_open, tunable=tunable)
    return dataclasses.field(default=default, metadata=meta)


def declared(params: Any) -> list[tuple[dataclasses.Field, dict]]:
    """The (field, metadata) pairs of a parameter dataclass, in declaration order."""
    return [(f, f.metadata) for f in dataclasses.fields(params) if "name" in f.metadata]


def check_ranges(params: Any) -> None:
    """Raise ValueError naming the first parameter outside its declared range."""
    for f, meta in declared(params):
        value = getattr(params, f.name)
        if isinstance(value, bool):
            continue
        if not math.isfinite(value):
            raise ValueError(f"parameter '{meta['name']}' must be finite, got {value}")
        low, high = meta["low"], meta["high"]
        if low is not None and (value <= low if meta["low_open"] else value < low):
            relation = ">" if meta["low_open"] else ">="
            raise ValueError(f"parameter '{meta['name']}' must be {relation} {low:g}, got {value:g}")
        if high is not None and value > high:
            raise ValueError(f"parameter '{meta['name']}' must be <= {high:g}, got {value:g}")
