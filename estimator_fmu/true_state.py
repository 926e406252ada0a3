"""A core's true state as data: named fields of a kind, a shape and bounds (`Field`, `StateSchema`).

The protocol's types, as the FMU state codec (fmu_common.state, format 3) defines them: this
module holds them until that codec is on this branch, and is then replaced by an import of it.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_TEXT = 4096  # characters of a "str" field
KINDS = ("array", "float", "int", "bool", "str", "rng")
DTYPES = {"f8": "<f8", "i8": "<i8", "?": "|b1"}  # the dtypes a state's arrays have
# numpy's PCG64 bit-generator state: the only generator the cores use (numpy.random.default_rng)
PCG64_KEYS = {"bit_generator", "state", "has_uint32", "uinteger"}


class StateError(ValueError):
    """A state that cannot be saved or restored; the message says why (naming the field)."""


@dataclass(frozen=True)
class Field:
    """One named value of a state.

    kind: "array" (a numpy array of `dtype` and `shape`, a dimension None of any length),
    "float", "int", "bool", "str" (at most MAX_TEXT characters) or "rng" (a numpy Generator's
    `bit_generator.state`, a PCG64's). `finite`: no NaN or inf (floats and float arrays);
    `low`, `high`: inclusive bounds (elementwise for an array; a NaN is outside any bound);
    `choices`: the values an int or str may take; `optional`: None is a value too.
    """
    name: str
    kind: str
    shape: tuple[int | None, ...] = ()
    dtype: str = "f8"
    finite: bool = True
    low: float | None = None
    high: float | None = None
    optional: bool = False
    choices: tuple = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS or self.dtype not in DTYPES:
            raise ValueError(f"field {self.name!r}: kind {self.kind!r}, dtype {self.dtype!r} not known")

    def problem(self, value: Any) -> str:
        """Why `value` is not a value of this field ('' if it is)."""
        if value is None:
            return "" if self.optional else "missing (None)"
        return getattr(self, "_" + self.kind)(value)

    def _array(self, value: Any) -> str:
        if type(value) is not np.ndarray or value.dtype != np.dtype(DTYPES[self.dtype]):
            return f"must be an array of dtype {self.dtype}, got {_kind_of(value)}"
        if value.ndim != len(self.shape) or any(n is not None and n != m for n, m in zip(self.shape, value.shape)):
            return f"must have shape {_shape_text(self.shape)}, got {value.shape}"
        if self.dtype == "?" or value.size == 0:
            return ""
        if self.finite and not np.isfinite(value).all():
            return "must be finite (holds NaN or inf)"
        return self._bounds(value.min(), value.max()) if self.dtype == "i8" else self._bounds_array(value)

    def _bounds_array(self, value: np.ndarray) -> str:
        if self.low is not None and not (value >= self.low).all():
            return f"must be >= {self.low!r}, holds {value.min()!r}"
        if self.high is not None and not (value <= self.high).all():
            return f"must be <= {self.high!r}, holds {value.max()!r}"
        return ""

    def _float(self, value: Any) -> str:
        if not isinstance(value, float):
            return f"must be a float, got {_kind_of(value)}"
        if self.finite and not math.isfinite(value):
            return f"must be finite, got {value!r}"
        return self._bounds(value, value)

    def _int(self, value: Any) -> str:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            return f"must be an int, got {_kind_of(value)}"
        if self.choices and value not in self.choices:
            return f"must be one of {list(self.choices)[:16]}, got {value!r}"
        return self._bounds(value, value)

    def _bounds(self, least: Any, most: Any) -> str:
        if self.low is not None and not least >= self.low:
            return f"must be >= {self.low!r}, got {least!r}"
        if self.high is not None and not most <= self.high:
            return f"must be <= {self.high!r}, got {most!r}"
        return ""

    @staticmethod
    def _bool(value: Any) -> str:
        return "" if isinstance(value, (bool, np.bool_)) else f"must be a bool, got {_kind_of(value)}"

    def _str(self, value: Any) -> str:
        if type(value) is not str or len(value) > MAX_TEXT:
            return f"must be a str of at most {MAX_TEXT} characters, got {_kind_of(value)}"
        if self.choices and value not in self.choices:
            return f"must be one of {list(self.choices)[:16]}, got {value[:80]!r}"
        return ""

    @staticmethod
    def _rng(value: Any) -> str:
        """A PCG64 state as numpy writes it, read as data: its keys and integer ranges."""
        if type(value) is not dict or set(value) != PCG64_KEYS or value["bit_generator"] != "PCG64":
            return "must be a PCG64 bit-generator state {bit_generator, state, has_uint32, uinteger}"
        inner = value["state"]
        if type(inner) is not dict or set(inner) != {"state", "inc"} \
                or not all(type(inner[k]) is int and 0 <= inner[k] < 1 << 128 for k in ("state", "inc")):
            return "must hold 'state' and 'inc', each an int in [0, 2**128)"
        if value["has_uint32"] not in (0, 1) or type(value["has_uint32"]) is not int \
                or type(value["uinteger"]) is not int or not 0 <= value["uinteger"] < 1 << 32:
            return "must hold has_uint32 in {0, 1} and uinteger in [0, 2**32)"
        return ""


@dataclass(frozen=True)
class StateSchema:
    """The fields of one kind of state (a core's, or a whole FMU's), under a name and a version
    that the serialized state's header carries."""
    name: str
    version: int
    fields: tuple[Field, ...]

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"schema {self.name}: field names repeat")

    def check(self, values: Any) -> None:
        """None if `values` holds exactly these fields, each as its field says; else StateError
        naming the first field that is not."""
        if type(values) is not dict:
            raise StateError(f"{self.name}: the values are not a dict")
        names = {f.name for f in self.fields}
        missing, unknown = sorted(names - set(values)), sorted(set(values) - names, key=str)
        if missing or unknown:
            raise StateError(f"{self.name}: fields not as the schema says (missing {missing[:8]}, "
                             f"unknown {[str(n)[:80] for n in unknown[:8]]})")
        for f in self.fields:
            problem = f.problem(values[f.name])
            if problem:
                raise StateError(f"field '{f.name}': {problem}")

    def prefixed(self, prefix: str) -> StateSchema:
        """The same fields named `prefix` + name."""
        return StateSchema(self.name, self.version, prefixed(prefix, self.fields))


def _kind_of(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of dtype {value.dtype} and shape {value.shape}"
    return f"a {type(value).__name__}"


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("any" if n is None else str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"



def prefixed(prefix: str, fields: Iterable[Field]) -> tuple[Field, ...]:
    """Fields renamed `prefix` + name (a part's fields under its owner's name)."""
    return tuple(Field(prefix + f.name, f.kind, f.shape, f.dtype, f.finite, f.low, f.high, f.optional, f.choices)
                 for f in fields)
