"""The signals a run's metrics are computed from, each computed once, when first asked for.

`Run` wraps a recorded table (a name -> column mapping with a `time` column, as a Record or
`Record.read_csv` gives it) and the phase windows the run used; the metric declarations
(`metric_table.py`) read its attributes.
"""
from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import numpy as np

from . import baseline, phase_labels, predictors
from . import metrics as m

STEADY_AFTER = 10.0  # s: steady-state metrics start here
PHASE_AXIS = 1  # y: the axis the phases are read from (the paper's IS axis)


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


class Run:
    """One recorded run's signals: positions, errors, the masks of its motion, its step lags."""

    def __init__(self, table, windows: Mapping[str, float]):
        self.table = table
        self.windows = windows
        self.t = np.asarray(table["time"])
        self.dt = float(np.median(np.diff(self.t))) if len(self.t) > 1 else float("nan")

    def has(self, column: str) -> bool:
        return column in self.table

    def column(self, name: str) -> np.ndarray:
        return np.asarray(self.table[name])

    @cached_property
    def E(self) -> np.ndarray:
        return m.vectors(self.table, "E.")

    @cached_property
    def E_true(self) -> np.ndarray:
        E_true = m.vectors(self.table, "truth.E.")
        if "truth.drift.x" in self.table:
            # A slow drift of the whole heart is indistinguishable from the robot's own position:
            # the filter's E is where the robot is on the drifting heart.
            E_true = E_true + m.vectors(self.table, "truth.drift.")
        return E_true

    @cached_property
    def F(self) -> np.ndarray:
        return m.vectors(self.table, "F.")

    @cached_property
    def F_true(self) -> np.ndarray:
        return m.vectors(self.table, "truth.F.")

    @cached_property
    def tracker(self) -> np.ndarray:
        return m.vectors(self.table, "tracker.")

    @cached_property
    def error(self) -> np.ndarray:
        """The distance of the E output from the true E [mm]."""
        return m.distance(self.E, self.E_true)

    @cached_property
    def filter_error(self) -> np.ndarray:
        """The distance of the filter's own E, F - R - C, from the true E: the E output holds
        the first sample while converging."""
        own = self.F - m.vectors(self.table, "R.") - m.vectors(self.table, "C.")
        return m.distance(own, self.E_true)

    @cached_property
    def late(self) -> np.ndarray:
        """The steady state: after STEADY_AFTER."""
        return self.t > STEADY_AFTER

    @cached_property
    def extension(self) -> np.ndarray:
        return m.extending(self.table)

    @cached_property
    def slipping(self) -> np.ndarray:
        return self.column("truth.slipping") > 0.5

    @cached_property
    def still(self) -> slice:
        """The initial convergence, judged until the robot first moves (a step onset or a slip)."""
        moves = np.nonzero(self.extension | self.slipping)[0]
        return slice(0, moves[0] if len(moves) else len(self.t))

    def late_rms(self, difference: np.ndarray) -> float:
        return m.rms(difference[self.late]) if self.late.any() else float("nan")

    def late_mean_abs(self, values: np.ndarray) -> float:
        values = np.asarray(values)[self.late]
        return float(np.mean(np.abs(values))) if len(values) else float("nan")

    @cached_property
    def ekf_lags(self) -> list[float]:
        return m.step_lags(self.t, self.E, self.E_true, self.extension, excluded=self.slipping)

    @cached_property
    def ekf_worst_lag(self) -> float:
        return max(abs(v) for v in self.ekf_lags)  # inf with a failed step

    @cached_property
    def rate(self) -> float:
        return respiration_rate(self.table)

    @cached_property
    def baseline_lags(self) -> list[float]:
        base = baseline.apply(self.tracker, 1.0 / self.dt, self.rate)
        return m.step_lags(self.t, base, self.E_true, self.extension, after=5.0, excluded=self.slipping)

    @cached_property
    def after_slip(self) -> np.ndarray:
        """A slip and the second after it: a slip across the curved surface turns the robot by
        itself (degrees in a quarter second), which the filter learns from the tracker's
        quaternion, not from the wires."""
        return m.widened(self.slipping, int(round(1.0 / self.dt)) if self.dt > 0 else 0)

    @cached_property
    def stepping(self) -> np.ndarray:
        """Stepping, apart from a slip and the second after it."""
        return (self.column("truth.stepping") > 0.5) & ~self.after_slip

    @cached_property
    def quaternion_error(self) -> np.ndarray:
        return m.quaternion_angle(m.vectors(self.table, "q.", "wxyz"), m.vectors(self.table, "truth.q", "wxyz"))

    @cached_property
    def onsets(self) -> np.ndarray:
        return m.onsets(self.extension)

    @cached_property
    def requests(self) -> np.ndarray:
        """Indices of the operator's step requests (rises of `step_request`)."""
        return m.requests(self.column("step_request") > 0.5) if self.has("step_request") else np.array([], dtype=int)

    @cached_property
    def waits(self) -> list[float]:
        """Per served request: the time to the onset of its step [s]."""
        return m.request_waits(self.t, self.requests, self.onsets)

    def window_share(self, cycle: str) -> float:
        """The share of step onsets whose true `cycle` phase (resp, cardiac) is in its window."""
        phases = self.column(f"truth.{cycle}_phase")[self.onsets]
        return m.window_share(phases, self.windows[f"window.{cycle}.lower"], self.windows[f"window.{cycle}.upper"])

    @cached_property
    def labels(self) -> phase_labels.PhaseLabels | None:
        """The phases labelled from the tracker on y as the paper labelled its trials, the filters
        set to the monitors' rates (the ventilator's, the ECG's median readouts); None for a
        record too short for them, or without a heart rate."""
        heart = float(np.median(self.column("heart_rate"))) if self.has("heart_rate") else None
        try:
            return phase_labels.label(self.t, self.tracker[:, PHASE_AXIS], self.rate, heart)
        except ValueError:
            return None

    def labelled_window_share(self, cycle: str) -> float:
        """The share of labelled step onsets whose `cycle` phase labelled from the track is in its
        window (nan without labels)."""
        if self.labels is None:
            return float("nan")
        labelled = (self.labels.resp_phase if cycle == "resp" else self.labels.cardiac_phase)[self.onsets]
        labelled = labelled[np.isfinite(labelled)]
        return m.window_share(labelled, self.windows[f"window.{cycle}.lower"], self.windows[f"window.{cycle}.upper"])

    def phase_error(self, cycle: str, truth: str) -> float:
        """The mean absolute error of the estimated `cycle` phase against the column `truth`."""
        error = m.respiration_phase_error if cycle == "resp" else m.cardiac_phase_error
        return self.late_mean_abs(error(self.table[f"{cycle}_phase"], self.table[truth]))


def rise(error: np.ndarray) -> float:
    """How far an error climbs above its initial value."""
    return float(error.max() - error[0]) if len(error) else float("nan")


class ReplayRun:
    """A replayed record's signals: the track (its position columns), the estimator's F and
    F_ahead, and the split between the fitted and the scored frames."""

    def __init__(self, table, position: tuple[str, str, str], horizon: float | None, fitted: float = 0.8):
        self.table = table
        self.horizon = horizon
        self.t = np.asarray(table["time"])
        self.track = np.column_stack([np.asarray(table[n]) for n in position])
        self.split = predictors.split_index(len(self.t), fitted)

    def has(self, column: str) -> bool:
        return column in self.table

    def final(self, column: str) -> float:
        return float(np.asarray(self.table[column])[-1])

    @cached_property
    def scored(self) -> np.ndarray:
        return self.track[self.split:]

    def one_frame_rms(self, prediction: np.ndarray) -> float:
        """3-D RMS of predictions of the scored frames."""
        return predictors.rms3(prediction - self.scored)

    @cached_property
    def F_rms(self) -> float:
        return self.one_frame_rms(m.vectors(self.table, "F.")[self.split:])

    @cached_property
    def hold_rms(self) -> float:
        return self.one_frame_rms(predictors.hold_one_frame(self.track, self.split))

    @cached_property
    def ar_rms(self) -> float:
        return self.one_frame_rms(predictors.ar_one_frame(self.track, self.split))

    def ahead_rms(self, prediction: np.ndarray) -> float:
        return predictors.ahead_error(self.t, self.track, prediction, self.horizon, self.split)

    @cached_property
    def labels(self) -> phase_labels.PhaseLabels | None:
        """The true phases labelled from the track on y (the estimator's default phase axis), as
        the paper labelled its trials; None for a record too short for them."""
        try:
            return phase_labels.label(self.t, self.track[:, PHASE_AXIS])
        except ValueError:
            return None

    def label_error(self, cycle: str) -> float:
        """The mean absolute error of the estimated `cycle` phase against the track's labels,
        after STEADY_AFTER where labelled (nan without labels)."""
        if self.labels is None:
            return float("nan")
        labelled = self.labels.resp_phase if cycle == "resp" else self.labels.cardiac_phase
        error = m.respiration_phase_error if cycle == "resp" else m.cardiac_phase_error
        scored = (self.t > STEADY_AFTER) & np.isfinite(labelled)
        estimate = np.asarray(self.table[f"{cycle}_phase"])
        return float(np.mean(np.abs(error(estimate[scored], labelled[scored])))) if scored.any() else float("nan")

    @property
    def predicts_ahead(self) -> bool:
        return self.horizon is not None and "F_ahead.x" in self.table
