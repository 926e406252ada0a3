"""A run's metrics against the plant's truth: the declared metrics (metric_table.py) of a record."""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from fmpy.model_description import ModelDescription

from . import metric_table
from .signals import Run

# The estimator's phase windows, which the window shares are judged on (its parameters).
WINDOW_NAMES = ("window.resp.lower", "window.resp.upper", "window.cardiac.lower", "window.cardiac.upper")


def phase_windows(estimator: ModelDescription, start_values: Mapping[str, object] | None = None) -> dict[str, float]:
    """The phase windows a run used: its start values where it set them, else the estimator
    FMU's own defaults (its model description's start values)."""
    defaults = {v.name: v.start for v in estimator.modelVariables if v.name in WINDOW_NAMES}
    chosen = {**defaults, **{k: v for k, v in (start_values or {}).items() if k in WINDOW_NAMES}}
    return {name: float(chosen[name]) for name in WINDOW_NAMES}


def finite_or_none(value):
    if isinstance(value, (float, np.floating)) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [finite_or_none(v) for v in value]
    return value


def evaluate(table, windows: Mapping[str, float]) -> dict[str, object]:
    """Metrics of one recorded run (a name -> column mapping with a `time` column), the
    window shares judged on `windows` (`phase_windows`): every declared metric that applies
    (metric_table.METRICS), a value never reached (inf) or undefined (nan) as None."""
    return {name: finite_or_none(value) for name, value in metric_table.computed(Run(table, windows)).items()}
