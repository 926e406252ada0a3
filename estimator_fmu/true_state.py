"""A core's true state described as data: named fields of a kind, a shape and bounds.

The estimator core's `state_schema()` returns a `StateSchema`, its `state()` a flat dict of
those fields' values and `load_state(values)` takes one back (estimator_fmu.core_state).
These are the protocol's own types, to be taken from the FMU state codec (fmu_common.state)
once it defines them.
"""
from __future__ import annotations

from dataclasses import dataclass

KINDS = ("array", "float", "int", "bool", "str", "rng")


@dataclass(frozen=True)
class Field:
    """One named value of a state: `kind` one of KINDS; `shape` for an array (a None dimension
    has a length known only at run time); `finite`: whether inf and NaN are refused; `low`
    and `high`: bounds of every element, where they exist."""
    name: str
    kind: str
    shape: tuple[int | None, ...] = ()
    dtype: str = "f8"
    finite: bool = True
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"field '{self.name}': kind {self.kind!r} is none of {KINDS}")


@dataclass(frozen=True)
class StateSchema:
    """The fields of one core's state, for the parameters it was built with."""
    name: str
    version: int
    fields: tuple[Field, ...]

    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)
