"""Declared metrics: one name, unit, label, description, better-when, never-reached rule, paper
value and computing function per metric, in one table that everything else reads.

The run's JSON summary (`evaluate.evaluate`) holds one key per declared metric that applies
to the run, in declaration order; the sweep's run table (`sweeps.table`) has a column per
metric typed by its `kind`; both reports label a row `label [shown unit]` and scale the value
to the shown unit. A value that is never reached (a settling time, the lag of a failed step)
is None in the JSON summary (JSON has no inf); for a metric declared `never`, the sweep's run
table holds it as inf, so that no failure is dropped, and a report shows it as "never".
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import metrics as m
from .signals import ReplayRun, Run, rise

# The stored unit -> the unit a report shows and the factor to it
SHOWN = {"cycle": ("% of cycle", 100.0), "fraction": ("%", 100.0)}
NEVER_TEXT = "never"


def _always(run: Run | ReplayRun) -> bool:
    return True


@dataclass(frozen=True)
class Metric:
    name: str          # the key in the JSON summary, the column in the sweep's run table
    unit: str          # of the value as stored ("" for a count or a ratio)
    label: str         # a report row's words, without the unit
    description: str
    compute: Callable[[Run | ReplayRun], object]
    applies: Callable[[Run | ReplayRun], bool] = _always  # whether the run has the metric at all
    better: str | None = "lower"  # "lower", "higher" or None (a fact of the run, not a score)
    never: bool = False  # None means never reached: inf in a sweep table, "never" in a report
    kind: str = "float"  # the run table's type: "float", "int" or "list" (of float)
    paper: float | dict[str, float] | None = None  # the paper's value (by scenario), section III
    reported_for: tuple[str, ...] = ()  # scenarios whose paper comparison shows it

    @property
    def shown_unit(self) -> str:
        return SHOWN.get(self.unit, (self.unit, 1.0))[0]

    @property
    def scale(self) -> float:
        """The factor from the stored value to the shown unit."""
        return SHOWN.get(self.unit, (self.unit, 1.0))[1]

    @property
    def heading(self) -> str:
        """The row's words in every table: `label [shown unit]`."""
        return f"{self.label} [{self.shown_unit}]" if self.shown_unit else self.label

    def paper_value(self, scenario: str) -> float | None:
        return self.paper.get(scenario) if isinstance(self.paper, dict) else self.paper


def _lags(run: Run) -> bool:
    return bool(run.ekf_lags)


def _both_lags(run: Run) -> bool:
    return bool(run.ekf_lags) and bool(run.baseline_lags)


def _has_onsets(run: Run) -> bool:
    return len(run.onsets) > 0


def _has_waits(run: Run) -> bool:
    return len(run.waits) > 0


def _motion_phase(cycle: str) -> Callable[[Run], bool]:
    return lambda run: run.has(f"truth.motion_{cycle}_phase")


METRICS: tuple[Metric, ...] = (
    Metric("duration_s", "s", "simulated time", "The time of the last sample.",
           lambda r: float(r.t[-1]) if len(r.t) else 0.0, better=None),
    Metric("E_settling_1mm_s", "s", "E settling to 1 mm",
           "The first time after which the E output stays within 1 mm of the true E, judged until the robot "
           "first moves.", lambda r: m.settling_time(r.t[r.still], r.error[r.still], 1.0), never=True,
           paper=2.0, reported_for=("stationary",)),  # "E requires approximately two seconds to converge"
    Metric("E_settling_05mm_s", "s", "E settling to 0.5 mm", "As E settling to 1 mm, to 0.5 mm.",
           lambda r: m.settling_time(r.t[r.still], r.error[r.still], 0.5), never=True),
    Metric("E_rms_mm", "mm", "E RMS after 10 s", "The 3-D RMS error of the E output in the steady state.",
           lambda r: r.late_rms(r.E - r.E_true), reported_for=("stationary",)),
    Metric("F_rms_mm", "mm", "F RMS after 10 s", "The 3-D RMS error of the estimated F in the steady state.",
           lambda r: r.late_rms(r.F - r.F_true), reported_for=("stationary",)),
    Metric("tracker_noise_rms_mm", "mm", "tracker noise RMS after 10 s",
           "The 3-D RMS of the tracker's measurement against the true F in the steady state: the input's noise.",
           lambda r: r.late_rms(r.tracker - r.F_true), better=None),
    Metric("resp_phase_error", "cycle", "respiration phase error",
           "The mean absolute error of the estimated respiration phase in the steady state.",
           lambda r: r.phase_error("resp", "truth.resp_phase"), reported_for=("stationary",)),
    Metric("cardiac_phase_error", "cycle", "cardiac phase error",
           "The mean absolute error of the estimated cardiac phase in the steady state.",
           lambda r: r.phase_error("cardiac", "truth.cardiac_phase"), reported_for=("stationary",)),
    Metric("resp_phase_error_motion", "cycle", "respiration phase error against the motion phase",
           "As the respiration phase error, against the Shechter phase of the motion itself.",
           lambda r: r.phase_error("resp", "truth.motion_resp_phase"), _motion_phase("resp")),
    Metric("cardiac_phase_error_motion", "cycle", "cardiac phase error against the motion phase",
           "As the cardiac phase error, against the Shechter phase of the motion itself.",
           lambda r: r.phase_error("cardiac", "truth.motion_cardiac_phase"), _motion_phase("cardiac"),
           reported_for=("stationary",)),
    Metric("E_rise_mm", "mm", "E error above its initial value on the way, held output",
           "How far the E output's error climbs above its initial value before the robot first moves.",
           lambda r: rise(r.error[r.still])),
    Metric("E_filter_rise_mm", "mm", "E error above its initial value on the way, filter E = F - R - C",
           "How far the filter's own E's error climbs above its initial value before the robot first moves.",
           lambda r: rise(r.filter_error[r.still]), reported_for=("stationary",)),
    Metric("E_filter_settling_1mm_s", "s", "filter E = F - R - C settling to 1 mm",
           "As E settling to 1 mm, for the filter's own E.",
           lambda r: m.settling_time(r.t[r.still], r.filter_error[r.still], 1.0), never=True),
    Metric("steps", "", "steps taken", "The plant's step count at the end.",
           lambda r: int(r.column("truth.step_count")[-1]) if len(r.t) else 0, better=None, kind="int"),
    Metric("ekf_step_lags_s", "s", "EKF step lag per step",
           "Per step: when the E output reaches half of the step minus when the true E does.",
           lambda r: r.ekf_lags, _lags, never=True, kind="list"),
    Metric("ekf_max_step_lag_s", "s", "EKF max step lag", "The largest absolute EKF step lag of the run.",
           lambda r: r.ekf_worst_lag, _lags, never=True, paper=0.0,  # "no noticeable lag"
           reported_for=("stepping",)),
    Metric("ekf_failed_steps", "", "EKF failed steps (never half way)",
           "Steps whose E output never reached half of the step.",
           lambda r: m.failed_steps(r.ekf_lags), _lags, kind="int", reported_for=("stepping",)),
    Metric("baseline_respiration_rate_hz", "Hz", "baseline notch rate",
           "The respiration rate the baseline's notches are set to: the ventilator's readout.",
           lambda r: r.rate, _lags, better=None),
    Metric("baseline_step_lags_s", "s", "baseline step lag per step",
           "Per step: as the EKF step lag, for the low-pass/notch baseline.",
           lambda r: r.baseline_lags, _lags, better=None, never=True, kind="list"),
    Metric("baseline_min_step_lag_s", "s", "baseline min step lag", "The smallest baseline step lag of the run.",
           lambda r: min(r.baseline_lags), _both_lags, better=None, never=True,
           paper=0.6, reported_for=("stepping",)),  # "a lag of approximately 0.6 seconds"
    Metric("baseline_failed_steps", "", "baseline failed steps (never half way)",
           "Steps whose baseline estimate never reached half of the step.",
           lambda r: m.failed_steps(r.baseline_lags), _lags, better=None, kind="int"),
    Metric("lag_ratio", "", "baseline / EKF lag ratio",
           "The baseline's smallest step lag over the EKF's largest (at least one step of the run).",
           lambda r: min(r.baseline_lags) / max(r.ekf_worst_lag, r.dt), _both_lags, better="higher",
           reported_for=("stepping",)),
    Metric("slip_recovery_s", "s", "slip recovery to 1 mm",
           "From the end of the last slip until the E output stays within 1 mm.",
           lambda r: m.recovery_time(r.t, r.error, r.slipping, 1.0), lambda r: bool(r.slipping.any()),
           reported_for=("stepping",)),
    Metric("quaternion_max_error_stepping_deg", "deg", "quaternion max error while stepping",
           "The largest angle between the estimated and the true orientation while stepping, apart from a slip "
           "and the second after it.", lambda r: float(r.quaternion_error[r.stepping].max()),
           lambda r: bool(r.stepping.any())),
    Metric("quaternion_max_error_slip_deg", "deg", "quaternion max error in a slip and the second after",
           "The largest angle between the estimated and the true orientation in a slip and the second after.",
           lambda r: float(r.quaternion_error[r.after_slip].max()), lambda r: bool(r.after_slip.any()),
           reported_for=("stepping",)),
    Metric("resp_window_share", "fraction", "respiration window share at onset",
           "The share of step onsets whose true respiration phase is inside the estimator's window.",
           lambda r: r.window_share("resp"), _has_onsets, better="higher",
           paper={"sync-trial": 0.94, "unsync-trial": 0.35}, reported_for=("sync-trial", "unsync-trial")),
    Metric("cardiac_window_share", "fraction", "cardiac window share at onset",
           "The share of step onsets whose true cardiac phase is inside the estimator's window.",
           lambda r: r.window_share("cardiac"), _has_onsets, better="higher",
           paper={"sync-trial": 0.77, "unsync-trial": 0.63}, reported_for=("sync-trial", "unsync-trial")),
    Metric("resp_window_share_labelled", "fraction", "respiration window share at onset, labelled from the track",
           "As the respiration window share, the phase at each onset labelled from the tracker as the paper labelled "
           "its trials (phase_labels.py), not the plant's truth.", lambda r: r.labelled_window_share("resp"),
           _has_onsets, better="higher", paper={"sync-trial": 0.94, "unsync-trial": 0.35},
           reported_for=("sync-trial", "unsync-trial")),
    Metric("cardiac_window_share_labelled", "fraction", "cardiac window share at onset, labelled from the track",
           "As the respiration window share labelled from the track, for the cardiac phase.",
           lambda r: r.labelled_window_share("cardiac"), _has_onsets, better="higher",
           paper={"sync-trial": 0.77, "unsync-trial": 0.63}, reported_for=("sync-trial", "unsync-trial")),
    Metric("onsets", "", "step onsets", "The number of step onsets (starts of an extension).",
           lambda r: int(len(r.onsets)), better=None, kind="int"),
    Metric("step_requests", "", "step requests", "The number of the operator's step requests (rises of step_request).",
           lambda r: int(len(r.requests)), lambda r: r.has("step_request"), better=None, kind="int"),
    Metric("step_waits_s", "s", "wait from request to onset per step",
           "Per request: the time from the operator's step request to the onset of the step it leads to (a "
           "request still waiting at the end is left out).", lambda r: r.waits, _has_waits, better=None, kind="list"),
    Metric("step_wait_mean_s", "s", "mean wait from request to onset",
           "The mean of the waits from a step request to its onset: what synchronizing costs.",
           lambda r: float(np.mean(r.waits)), _has_waits, reported_for=("sync-trial", "unsync-trial")),
    Metric("step_wait_p95_s", "s", "95th-percentile wait from request to onset",
           "The 95th percentile of the waits from a step request to its onset.",
           lambda r: float(np.percentile(r.waits, 95)), _has_waits, reported_for=("sync-trial", "unsync-trial")),
    Metric("steps_per_minute", "1/min", "steps per minute",
           "The step onsets from the first request to the last onset, over that span, a minute.",
           lambda r: m.steps_per_minute(r.t, r.requests, r.onsets), _has_waits, better="higher",
           reported_for=("sync-trial", "unsync-trial")),
)


def _ahead(run: ReplayRun) -> bool:
    return run.predicts_ahead


# A replay scenario's (`orchestration.runs.replay`): one-frame-ahead scores on the last fifth
# of the frames, against the record itself
REPLAY_METRICS: tuple[Metric, ...] = (
    Metric("frames", "", "frames", "The record's frames replayed.", lambda r: int(len(r.t)), better=None, kind="int"),
    Metric("scored_from_s", "s", "scored from", "The time of the first scored frame.",
           lambda r: float(r.t[r.split]), better=None),
    Metric("F_one_frame_rms_mm", "mm", "F one frame ahead RMS",
           "The 3-D RMS of F, the estimator's prediction of each frame from the frames before it.",
           lambda r: r.F_rms),
    Metric("hold_one_frame_rms_mm", "mm", "hold one frame ahead RMS",
           "The 3-D RMS of the last frame taken as the prediction of the next.", lambda r: r.hold_rms, better=None),
    Metric("ar12_one_frame_rms_mm", "mm", "AR(12) one frame ahead RMS",
           "The 3-D RMS of an AR(12) per axis fitted on the frames before the scored ones.",
           lambda r: r.ar_rms, better=None),
    Metric("F_to_hold", "", "F RMS / hold RMS", "F's one-frame RMS over the hold's.",
           lambda r: r.F_rms / r.hold_rms),
    Metric("F_to_ar12", "", "F RMS / AR(12) RMS", "F's one-frame RMS over the AR(12)'s.",
           lambda r: r.F_rms / r.ar_rms),
    Metric("heart_rate_est_final_hz", "Hz", "final heart rate estimate", "The estimator's heart rate at the end.",
           lambda r: r.final("heart_rate_est"), better=None),
    Metric("resp_rate_est_final_hz", "Hz", "final respiration rate estimate",
           "The estimator's respiration rate at the end.", lambda r: r.final("resp_rate_est"), better=None),
    Metric("resp_phase_error_labels", "cycle", "respiration phase error against the track's labels",
           "The mean absolute error of the estimated respiration phase after 10 s against the phases labelled "
           "from the track as the paper labelled its trials (phase_labels.py: zero-phase filtering, "
           "end-expiration picked).", lambda r: r.label_error("resp"), lambda r: r.has("resp_phase")),
    Metric("cardiac_phase_error_labels", "cycle", "cardiac phase error against the track's labels",
           "As the respiration phase error against the track's labels, for the cardiac phase (end-diastole "
           "picked).", lambda r: r.label_error("cardiac"), lambda r: r.has("cardiac_phase")),
    Metric("prediction_horizon_s", "s", "prediction horizon", "The horizon of F_ahead.",
           lambda r: r.horizon, _ahead, better=None),
    Metric("F_ahead_rms_mm", "mm", "F_ahead RMS at the horizon",
           "The 3-D RMS of F_ahead against the record one horizon later.",
           lambda r: r.ahead_rms(m.vectors(r.table, "F_ahead.")), _ahead),
    Metric("hold_ahead_rms_mm", "mm", "hold RMS at the horizon",
           "The 3-D RMS of the last frame against the record one horizon later.",
           lambda r: r.ahead_rms(np.roll(r.track, 1, axis=0)), _ahead, better=None),
)

BY_NAME: dict[str, Metric] = {metric.name: metric for metric in (*METRICS, *REPLAY_METRICS)}


class UndeclaredMetric(ValueError):
    """A metric name that no declaration in metric_table.METRICS has."""


def declared(name: str) -> Metric:
    """The declaration of the metric `name`; UndeclaredMetric names it otherwise."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise UndeclaredMetric(f"metric '{name}' is not declared in orchestration/analysis/metric_table.py") from None


def computed(run: Run | ReplayRun, metrics: tuple[Metric, ...] = METRICS) -> dict[str, object]:
    """Each applying metric's value for the run, in declaration order (numpy scalars as Python's)."""
    values = {}
    for metric in metrics:
        if metric.applies(run):
            value = metric.compute(run)
            values[metric.name] = float(value) if isinstance(value, (np.floating, np.integer)) else value
    return values
