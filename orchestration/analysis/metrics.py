"""Scores of an estimate against the plant's truth, from recorded columns only.

Phases are compared on the circle: respiration phases span two units per cycle
(-1..1), cardiac phases one (0..1); errors are reported as fractions of a cycle.
"""
from __future__ import annotations

import numpy as np

GAIT_PHASE = "truth.gait_phase"  # the plant's Enumeration of the robot's gait phases

# The items of an Enumeration column in a table that carries none (no `enumerations`: a CSV
# written before the record kept its items, or a plain name -> array mapping): the plant's
# GaitPhase as its FMUs have numbered it since the first. A table with items is read by its
# own items alone, so a renumbered plant needs no change here: only tables without items
# would then be misread, and tests/test_enumerations.py fails first.
UNRECORDED_ITEMS = {GAIT_PHASE: {"EXTEND": 2}}


def item(table, column: str, name: str) -> int:
    """The value of the item `name` of the Enumeration column `column`, from the table's own
    `enumerations` (a Record's), else from UNRECORDED_ITEMS."""
    recorded = getattr(table, "enumerations", {}).get(column)
    return (recorded if recorded is not None else UNRECORDED_ITEMS[column])[name]


def extending(table) -> np.ndarray:
    """Where the robot extends its front foot (gait phase EXTEND): the samples of its steps."""
    return np.asarray(table[GAIT_PHASE]) == item(table, GAIT_PHASE, "EXTEND")


def vectors(table, prefix: str, names: str = "xyz") -> np.ndarray:
    """Stack the columns prefix+x, prefix+y, prefix+z of a result (or any name -> array table)."""
    return np.column_stack([np.asarray(table[prefix + n], dtype=float) for n in names])


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a - b, axis=1)


def settling_time(t: np.ndarray, error: np.ndarray, threshold: float) -> float:
    """The first time after which the error stays at or below the threshold (inf if never)."""
    above = np.nonzero(error > threshold)[0]
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return float("inf")
    return float(t[above[-1] + 1])


def rms(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    if values.ndim == 2:
        return float(np.sqrt(np.mean(np.sum(values**2, axis=1))))
    return float(np.sqrt(np.mean(values**2)))


def respiration_phase_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Signed error in fractions of a cycle, for phases in -1..1 (two units per cycle)."""
    return (((np.asarray(estimate) - truth + 1.0) % 2.0) - 1.0) / 2.0


def cardiac_phase_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Signed error in fractions of a cycle, for phases in 0..1."""
    return ((np.asarray(estimate) - truth + 0.5) % 1.0) - 0.5


def quaternion_angle(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Angle [deg] of the rotation between unit quaternions (rows), q and -q alike."""
    dot = np.abs(np.sum(q * p, axis=1) / (np.linalg.norm(q, axis=1) * np.linalg.norm(p, axis=1)))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in a boolean array (stop exclusive)."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))


def widened(mask: np.ndarray, after: int) -> np.ndarray:
    """The mask with each run of True extended by `after` samples."""
    mask = np.asarray(mask, dtype=bool)
    out = mask.copy()
    for _, stop in runs(mask):
        out[stop:stop + after] = True
    return out


def half_crossing(t: np.ndarray, progress: np.ndarray, half: float) -> float:
    """Interpolated time at which a progress signal first reaches `half` (inf if never)."""
    reached = np.nonzero(progress >= half)[0]
    if len(reached) == 0:
        return float("inf")
    i = reached[0]
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (half - progress[i - 1]) / (progress[i] - progress[i - 1]) * (t[i] - t[i - 1]))


def step_lags(t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, extension: np.ndarray,
              after: float = 1.0, excluded: np.ndarray | None = None) -> list[float]:
    """Per step: the time at which the estimate reaches half of the step, minus the truth's.

    A step is a run of True in `extension` (`extending(table)`: the extension phase); its displacement is the truth's from just
    before to just after the run, and progress is measured along it. Signals are read
    up to `after` seconds past the extension, so that a lagging estimate is still seen.
    A step with an `excluded` sample (a slip: it moves the truth too, and its recovery is
    measured on its own) during its extension, or before both have reached half of it,
    has no lag of its own and is left out.

    A step whose estimate never reaches half of it within the window is a failed step: its
    lag is inf (`failed_steps` counts them), never dropped. A step too close to the end of
    the record for its whole window is not judged.
    """
    lags = []
    dt = float(np.median(np.diff(t)))
    for start, stop in runs(extension):
        if start == 0 or stop >= len(t):
            continue
        begin, end = truth[start - 1], truth[stop]
        length = float(np.linalg.norm(end - begin))
        if length == 0.0:
            continue
        direction = (end - begin) / length
        window = slice(start - 1, min(len(t), stop + int(after / dt)))
        along_truth = (truth[window] - begin) @ direction
        along_estimate = (estimate[window] - estimate[start - 1]) @ direction
        crossed_estimate = half_crossing(t[window], along_estimate, length / 2)
        crossed_truth = half_crossing(t[window], along_truth, length / 2)
        if not np.isfinite(crossed_estimate) and stop + int(after / dt) > len(t):
            continue  # the record ends before the step's window does
        if excluded is not None:  # a slip during the step, or before both reached half of it
            last = max(crossed_estimate, crossed_truth, t[stop]) if np.isfinite(crossed_estimate) else t[window][-1]
            if np.any(excluded[window][t[window] <= last]):
                continue
        lags.append(crossed_estimate - crossed_truth)
    return lags


def failed_steps(lags: list[float]) -> int:
    """Steps whose estimate never reached half of the step (an infinite lag)."""
    return sum(not np.isfinite(v) for v in lags)


def recovery_time(t: np.ndarray, error: np.ndarray, slipping: np.ndarray, threshold: float = 1.0) -> float:
    """Time from the end of the last slip until the error stays within the threshold."""
    slips = runs(slipping)
    if not slips:
        return float("nan")
    end = slips[-1][1]
    if end >= len(t):
        return float("nan")
    return settling_time(t[end:], error[end:], threshold) - float(t[end])


def onsets(extension: np.ndarray) -> np.ndarray:
    """Indices of step onsets: the first sample of each run of True in `extension` (`extending`)."""
    return np.array([start for start, _ in runs(extension)], dtype=int)


def in_window(phase: np.ndarray, lower: float, upper: float) -> np.ndarray:
    phase = np.asarray(phase)
    return (phase >= lower) & (phase <= upper)


def window_share(phase: np.ndarray, lower: float, upper: float) -> float:
    """The share of phase values inside [lower, upper] (nan for no values)."""
    phase = np.asarray(phase)
    return float(np.mean(in_window(phase, lower, upper))) if len(phase) else float("nan")


def requests(pending: np.ndarray) -> np.ndarray:
    """Indices of step requests: the first sample of each run of True in the operator's
    `step_request` (pending until the robot accepts a step command)."""
    return np.array([start for start, _ in runs(pending)], dtype=int)


def request_waits(t: np.ndarray, request_indices: np.ndarray, onset_indices: np.ndarray) -> list[float]:
    """Per request: the time from the request to the onset of the step it leads to, the first
    onset at or after it. A request still waiting when the record ends has no wait of its own
    (its step is not in the record) and is left out."""
    t = np.asarray(t)
    onset_indices = np.asarray(onset_indices, dtype=int)
    waits = []
    for i in request_indices:
        later = onset_indices[onset_indices >= i]
        if len(later):
            waits.append(float(t[later[0]] - t[i]))
    return waits


def steps_per_minute(t: np.ndarray, request_indices: np.ndarray, onset_indices: np.ndarray) -> float:
    """Steps a minute over the trial: the onsets from the first request to the last onset,
    over that span (nan with no onset after a request)."""
    t = np.asarray(t)
    if not len(request_indices):
        return float("nan")
    first = int(request_indices[0])
    served = np.asarray(onset_indices, dtype=int)
    served = served[served >= first]
    span = float(t[served[-1]] - t[first]) if len(served) else 0.0
    return 60.0 * len(served) / span if span > 0.0 else float("nan")
