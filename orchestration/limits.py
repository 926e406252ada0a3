"""Bounds on what a run or a sweep may ask for, checked before anything is allocated.

A run keeps every communication point of both FMUs in memory (their outputs in their C
types, then a float64 table of the same rows): about 1.4 kB per point for the plant and
the estimator together. MAX_POINTS bounds a run at 1.4 GB: 10,000 s (2.8 h) at the usual
100 Hz; a longer study is a sweep of shorter runs, or a loop of its own that keeps sums
(tests/test_long_run.py). Integer start values and seeds must fit FMI 2.0's fmi2Integer
(32-bit signed): a larger one would wrap silently in the C call.
"""
from __future__ import annotations

import math

MAX_POINTS = 1_000_000          # communication points per run (duration / step_size + 1)
MAX_RECORD_BYTES = 2 * 2**30    # the run's record, checked with the FMUs' real column count
MAX_RUNS = 1_000_000            # runs per sweep (each keeps a summary file and a table row)
INT32 = (-2**31, 2**31 - 1)     # fmi2Integer


class LimitError(ValueError):
    """A request beyond a documented bound; the message names the value and the bound."""


def points(duration: float, step_size: float) -> float:
    """The communication points of a run (inf where the ratio overflows)."""
    ratio = duration / step_size if step_size > 0.0 else math.inf
    return math.floor(ratio + 0.5) + 1.0 if math.isfinite(ratio) else math.inf


def check_points(duration: float, step_size: float, where: str) -> int:
    """The number of communication points, or LimitError when it exceeds MAX_POINTS."""
    count = points(duration, step_size)
    if not count <= MAX_POINTS:
        raise LimitError(f"{where}: duration {duration:g} s at step_size {step_size:g} s asks for {count:.3g} "
                         f"communication points; at most {MAX_POINTS:,} are kept in memory (docs/bad-input.md)")
    return int(count)


def check_int32(value: int, where: str) -> int:
    """An integer that fits an fmi2Integer, else LimitError."""
    if not INT32[0] <= value <= INT32[1]:
        raise LimitError(f"{where}: {value} does not fit FMI's 32-bit Integer ({INT32[0]} .. {INT32[1]})")
    return value
