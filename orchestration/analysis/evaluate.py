"""A run's metrics against the plant's truth, with the paper's numbers beside them."""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from fmpy.model_description import ModelDescription

from . import baseline
from . import metrics as m

STEADY_AFTER = 10.0  # s: steady-state metrics start here

# The paper's results (section III) that our metrics reproduce; None where it gives none.
PAPER = {
    "E_settling_1mm_s": 2.0,         # "E requires approximately two seconds to converge"
    "ekf_max_step_lag_s": 0.0,       # "no noticeable lag"
    "baseline_min_step_lag_s": 0.6,  # "a lag of approximately 0.6 seconds"
    "resp_window_share": {"sync-trial": 0.94, "unsync-trial": 0.35},
    "cardiac_window_share": {"sync-trial": 0.77, "unsync-trial": 0.63},
}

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
    window shares judged on `windows` (`phase_windows`)."""
    t = np.asarray(table["time"])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    E, E_true = m.vectors(table, "E."), m.vectors(table, "truth.E.")
    if "truth.drift.x" in table:
        # A slow drift of the whole heart is indistinguishable from the robot's own position:
        # the filter's E is where the robot is on the drifting heart.
        E_true = E_true + m.vectors(table, "truth.drift.")
    F, F_true = m.vectors(table, "F."), m.vectors(table, "truth.F.")
    tracker = m.vectors(table, "tracker.")
    error = m.distance(E, E_true)
    late = t > STEADY_AFTER
    extension = m.extending(table)
    stepping = np.asarray(table["truth.stepping"]) > 0.5
    # the initial convergence, judged until the robot first moves (a step onset or a slip)
    moves = np.nonzero(extension | (np.asarray(table["truth.slipping"]) > 0.5))[0]
    still = slice(0, moves[0] if len(moves) else len(t))
    # the filter's own E, F - R - C: the E output holds the first sample while converging
    filter_error = m.distance(F - m.vectors(table, "R.") - m.vectors(table, "C."), E_true)
    out: dict[str, object] = {
        "duration_s": float(t[-1]) if len(t) else 0.0,
        "E_settling_1mm_s": m.settling_time(t[still], error[still], 1.0),
        "E_settling_05mm_s": m.settling_time(t[still], error[still], 0.5),
        "E_rise_mm": _rise(error[still]),
        "E_filter_settling_1mm_s": m.settling_time(t[still], filter_error[still], 1.0),
        "E_filter_rise_mm": _rise(filter_error[still]),
        "E_rms_mm": m.rms((E - E_true)[late]) if late.any() else float("nan"),
        "F_rms_mm": m.rms((F - F_true)[late]) if late.any() else float("nan"),
        "tracker_noise_rms_mm": m.rms((tracker - F_true)[late]) if late.any() else float("nan"),
        "resp_phase_error": _mean_abs(m.respiration_phase_error(table["resp_phase"], table["truth.resp_phase"])[late]),
        "cardiac_phase_error": _mean_abs(m.cardiac_phase_error(table["cardiac_phase"], table["truth.cardiac_phase"])[late]),
        "steps": int(np.asarray(table["truth.step_count"])[-1]) if len(t) else 0,
    }
    for name in ("resp", "cardiac"):  # against the Shechter phase of the motion itself
        if f"truth.motion_{name}_phase" in table:
            errors = (m.respiration_phase_error if name == "resp" else m.cardiac_phase_error)(
                table[f"{name}_phase"], table[f"truth.motion_{name}_phase"])
            out[f"{name}_phase_error_motion"] = _mean_abs(errors[late])
    slipping = np.asarray(table["truth.slipping"]) > 0.5
    lags = m.step_lags(t, E, E_true, extension, excluded=slipping)
    if lags:
        rate = respiration_rate(table)
        base = baseline.apply(tracker, 1.0 / dt, rate)
        baseline_lags = m.step_lags(t, base, E_true, extension, after=5.0, excluded=slipping)
        worst = max(abs(v) for v in lags)  # inf with a failed step
        out.update(ekf_step_lags_s=lags, ekf_failed_steps=m.failed_steps(lags), ekf_max_step_lag_s=worst,
                   baseline_respiration_rate_hz=rate, baseline_step_lags_s=baseline_lags,
                   baseline_failed_steps=m.failed_steps(baseline_lags))
        if baseline_lags:
            out.update(baseline_min_step_lag_s=min(baseline_lags), lag_ratio=min(baseline_lags) / max(worst, dt))
    # q while stepping, apart from a slip and the second after it: a slip across the curved
    # surface turns the robot by itself (degrees in a quarter second), which the filter learns
    # from the tracker's quaternion, not from the wires; that slip window has its own row
    after_slip = m.widened(slipping, int(round(1.0 / dt)) if dt > 0 else 0)
    angle = m.quaternion_angle(m.vectors(table, "q.", "wxyz"), m.vectors(table, "truth.q", "wxyz"))
    stepping = stepping & ~after_slip
    if stepping.any():
        out["quaternion_max_error_stepping_deg"] = float(angle[stepping].max())
    if after_slip.any():
        out["quaternion_max_error_slip_deg"] = float(angle[after_slip].max())
    if slipping.any():
        out["slip_recovery_s"] = m.recovery_time(t, error, slipping, 1.0)
    onsets = m.onsets(extension)
    out["onsets"] = int(len(onsets))
    if len(onsets):
        resp = np.asarray(table["truth.resp_phase"])[onsets]
        cardiac = np.asarray(table["truth.cardiac_phase"])[onsets]
        out["resp_window_share"] = m.window_share(resp, windows["window.resp.lower"], windows["window.resp.upper"])
        out["cardiac_window_share"] = m.window_share(cardiac, windows["window.cardiac.lower"],
                                                     windows["window.cardiac.upper"])
    return {k: finite_or_none(float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in out.items()}


def respiration_rate(table) -> float:
    """The run's respiration rate for the baseline's notches: the ventilator's readout (its
    median over the samples it was live), else the phantom's 0.25 Hz."""
    if "resp_rate" not in table:
        return 0.25
    rate = np.asarray(table["resp_rate"], dtype=float)
    if "ventilator.valid" in table:
        live = np.asarray(table["ventilator.valid"]) > 0.5
        rate = rate[live] if live.any() else rate
    return float(np.median(rate))


def _rise(error: np.ndarray) -> float:
    """How far an error climbs above its initial value."""
    return float(error.max() - error[0]) if len(error) else float("nan")


def _mean_abs(values: np.ndarray) -> float:
    return float(np.mean(np.abs(values))) if len(values) else float("nan")


def paper_value(metric: str, scenario: str):
    value = PAPER.get(metric)
    return value.get(scenario) if isinstance(value, dict) else value
