"""The variables of an FMU's interface, declared once: each FMU's `interface` module lists its
inputs and outputs as `Variable`s, and the core's name tuples, the FMU adapter and the model
description are derived from that list.
"""
from __future__ import annotations

from dataclasses import dataclass

AXES = ("x", "y", "z")
QUATERNION = ("w", "x", "y", "z")


@dataclass(frozen=True)
class Variable:
    """One FMI variable: `kind` is its FMI type (Real, Integer, Boolean), `causality` input or
    output; `start` is an input's start value (outputs start at zero and are calculated)."""
    name: str
    kind: str
    causality: str
    description: str
    unit: str = ""
    start: float | int | bool | None = None


ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False}


def zeros(variables: tuple[Variable, ...]) -> dict:
    """A zero of the right FMI type for each variable: the outputs before the model exists."""
    return {v.name: ZERO[v.kind] for v in variables}


def starts(variables: tuple[Variable, ...]) -> dict:
    """Each variable's start value: the inputs before a host sets them."""
    return {v.name: v.start for v in variables}


def names(variables: tuple[Variable, ...]) -> tuple[str, ...]:
    return tuple(v.name for v in variables)


def output_variable(name: str, kind: str, unit: str, description: str) -> Variable:
    return Variable(name, kind, "output", description, unit)


def input_variable(name: str, kind: str, unit: str, start: float | int | bool, description: str) -> Variable:
    return Variable(name, kind, "input", description, unit, start)


def per_axis(prefix: str, what: str, unit: str, labels: dict[str, str]) -> tuple[Variable, ...]:
    """Real outputs `prefix.x`, `prefix.y`, `prefix.z`, described as `what, <axis label>`."""
    return tuple(Variable(f"{prefix}.{a}", "Real", "output", f"{what}, {labels[a]}", unit) for a in AXES)
