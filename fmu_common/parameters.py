"""Declared parameters: one dotted name, unit, description and valid range per setting.

The model cores declare their settings as dataclass fields made with `parameter`;
the FMU adapters register them under the same names, and `check_value` gives the one
error message format for a bad value: it names the parameter. `fmi_bounds` is the range as
the model description declares it (`min` and `max`, both inclusive in FMI: an open lower
end is declared as the next double above it).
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


def check_value(meta: dict, value: Any) -> str | None:
    """Why `value` is not valid for the parameter declared with `meta` (naming it), or None."""
    if isinstance(value, bool):
        return None
    if not math.isfinite(value):
        return f"parameter '{meta['name']}' must be finite, got {value}"
    low, high = meta["low"], meta["high"]
    if low is not None and (value <= low if meta["low_open"] else value < low):
        relation = ">" if meta["low_open"] else ">="
        return f"parameter '{meta['name']}' must be {relation} {low:g}, got {value:g}"
    if high is not None and value > high:
        return f"parameter '{meta['name']}' must be <= {high:g}, got {value:g}"
    return None


def check_ranges(params: Any) -> None:
    """Raise ValueError naming the first parameter outside its declared range."""
    for f, meta in declared(params):
        problem = check_value(meta, getattr(params, f.name))
        if problem:
            raise ValueError(problem)


def fmi_bounds(meta: dict, kind: str) -> tuple[float | int | None, float | int | None]:
    """(min, max) of a Real or Integer parameter as the model description declares them,
    None where it has no bound: FMI's min is inclusive, so an open lower end is the next
    value above it (the next double, or the next integer)."""
    low, high = meta["low"], meta["high"]
    if low is not None and meta["low_open"]:
        low = math.nextafter(low, math.inf) if kind == "Real" else math.floor(low) + 1
    if kind == "Integer":
        return (None if low is None else math.ceil(low)), (None if high is None else math.floor(high))
    return (None if low is None else float(low)), (None if high is None else float(high))


def value_text(value: float) -> str:
    """A number as the range messages show it: the shortest text that reads back as it ("-1", "0.1")."""
    return repr(float(value)).removesuffix(".0")


def range_text(low: float, high: float) -> str:
    """A declared FMI [min, max] as every message shows it (the shim's, the host runners', the
    FMU's documentation): an open end where min is the next double above a shorter number
    ("(0, 5]" for min = 5e-324, `fmi_bounds` of an open lower end), an infinite end for none."""
    below = math.nextafter(low, -math.inf)
    start = f"({value_text(below)}" if math.isfinite(low) and len(value_text(below)) < len(value_text(low)) else f"[{value_text(low)}"
    return f"{start}, {value_text(high)}]"
