"""The estimator core's true state, by public dotted names (`Estimator.state`, `load_state`).

Only what the filter has learned or is in the middle of: the axes' x and P (the aperiodic
component's phasor with them) and the aperiodic component's learned driving variance and phase, the cycles'
phases, rates and their covariances, the quaternion and its variance, the monitors' running
averages and the learned model error, the beat clock, the phase offsets, the synchronizer's waiting request, the pitch
trackers' buffers, the direct predictor's weights and samples, the status and the outputs of the last step (which the next step reads,
and a host reads before it). Whatever follows from the parameters (layout, regressor, process
noise, arcs) or from this state (the regressor's rows, the predicted readout, the trackers'
grid and taper) is rebuilt, not saved.
"""
from __future__ import annotations

import copy
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from fmu_common.state import Field, StateError, StateSchema

from .aperiodic import HIGH as APERIODIC_HIGH
from .aperiodic import LOW as APERIODIC_LOW
from .aperiodic import TWO_PI
from .beat_clock import WINDOW
from .blocks import MAX_DIFFUSION
from .cycles import CYCLES
from .direct import BATCH_FITS, MAX_ROWS, PRIOR_FLOOR, WIDTH, DirectPredictor
from .ekf import NOISE_CEILING, NOISE_FLOOR
from .interface import OUTPUTS
from .pitch import PitchTracker
from .status import Status
from .uncertainty import AheadError

if TYPE_CHECKING:
    from .estimator import Estimator

NAME, VERSION = "HeartLanderEstimator", 1
_PAIRS = {  # FrequencyBlock's per-cycle lists, by state name
    "omega": "omega", "omega_variance": "P", "phase_variance": "phase_variance", "phase_omega_covariance": "cross",
    "readout_excess": "readout_excess", "phase_diffusion": "phase_diffusion",
    "phase_innovation_mean": "_phase_mean", "phase_noise_mean": "_noise_mean",
    "diffusion_excess": "_excess", "diffusion_excess_square": "_excess_square",
}
_NONNEGATIVE = ("omega_variance", "phase_variance", "phase_noise_mean", "phase_diffusion", "diffusion_excess_square")
_LOW = {**dict.fromkeys(_NONNEGATIVE, 0.0), "omega": 2.0 * np.pi * 0.01}  # rad/s: half the readouts' lowest
_HIGH = {"phase_diffusion": MAX_DIFFUSION, "omega": 2.0 * np.pi * 10.0}  # twice their highest
_OUTPUT_KINDS = {"Real": "float", "Boolean": "bool", "Integer": "int", "Enumeration": "int"}
UNIT_TOLERANCE = 1e-6  # how far a saved quaternion's norm may be from 1


def schema(core: Estimator) -> StateSchema:
    """The fields of `core`'s state: their shapes follow its parameters."""
    ekf = core.ekf
    n = ekf.layout.block_size
    fields = [
        Field("status", "int", choices=tuple(int(s) for s in Status)),
        Field("converged", "bool"),
        Field("held_E", "array", (3,)),
        Field("rejected_for", "float", low=0.0),
        Field("unseen_for", "float", low=0.0),
        Field("synchronizer.waiting", "bool"),
        Field("detector.mean", "array", (3,)),
        Field("turn_detector.mean", "array", (3,)),
        Field("ekf.axes.x", "array", (3, n)),
        Field("ekf.axes.P", "array", (3, n, n)),
        Field("ekf.axes.moving", "bool"),
        Field("ekf.phi", "array", (2,), low=0.0, high=2.0 * np.pi),
        Field("ekf.dt", "float", low=0.0),
        *(Field(f"ekf.frequencies.{name}", "array", (2,), low=_LOW.get(name), high=_HIGH.get(name)) for name in _PAIRS),
        Field("ekf.frequencies.rate_innovation_mean", "array", (2,)),
        Field("ekf.frequencies.live", "array", (2,), dtype="?"),
        Field("ekf.quaternion.q", "array", (4,), low=-1.0 - UNIT_TOLERANCE, high=1.0 + UNIT_TOLERANCE),
        Field("ekf.quaternion.variance", "float", low=0.0),
        Field("ekf.turn.per_mm", "array", (3,), low=-np.pi, high=np.pi),
        Field("ekf.turn.learned", "bool"),
        Field("ekf.turn.start", "array", (4,), low=-1.0 - UNIT_TOLERANCE, high=1.0 + UNIT_TOLERANCE, optional=True),
        Field("ekf.turn.travel", "float"),
        Field("ekf.noise_samples", "int", low=0),
        Field("clock.phase_variance", "float", low=0.0),
        Field("clock.runs", "bool"),
        Field("clock.rate_std", "float", low=0.0),
        Field("model_error.mean", "array", (3,)),
        Field("model_error.last", "array", (3,), optional=True),
        Field("ahead_error.predictive", "array", (3,)),
        Field("ahead_error.written", "array", (None, 6)),
        Field("coasting.start", "array", (21,), optional=True),
        Field("walk_share", "array", (6,), low=0.0),
        Field("beat.lengths", "array", (WINDOW,), low=0.0),
        Field("beat.count", "int", low=0, high=WINDOW),
        Field("beat.since", "float", finite=False, low=0.0),
        Field("beat.last_length", "float", low=0.0),
        Field("beat.predicted", "float", low=0.0),
        Field("beat.spread", "float", low=0.0),
        Field("beat.last_level", "bool"),
        Field("beat.valid", "bool"),
        Field("ekf.frequencies.motion_measured", "array", (2,), dtype="?"),
        Field("pitch.beat_ratio", "int", low=1, high=2),
        Field("pitch.smoothed", "float", low=0.0),
        Field("pitch.travel", "array", (3,)),
        Field("pitch.readout", "float", low=0.0),
        Field("pitch.disagreement", "float"),
        Field("pitch.readout_jumped", "float"),
        Field("pitch.readout_ratio", "int", low=1, high=2),
        Field("ekf.frequencies.motion_disagreement", "array", (2,), low=0.0),
    ]
    if ekf.learn_noise:
        fields.append(Field("ekf.position_variance", "array", (3,), low=NOISE_FLOOR, high=NOISE_CEILING))
    if ekf.aperiodic is not None:
        fields += [Field("ekf.aperiodic.rate", "array", (3,), low=APERIODIC_LOW, high=APERIODIC_HIGH),
                   Field("ekf.aperiodic.last", "array", (3,)), Field("ekf.aperiodic.dt", "float", low=0.0),
                   Field("ekf.aperiodic.phase", "float", low=0.0, high=TWO_PI),
                   Field("ekf.aperiodic.growth", "float", low=1.0)]
    for cycle in CYCLES:
        prefix = f"offsets.{cycle.label}"
        fields += [Field(f"{prefix}.mean", "array", (2,), low=-1.0, high=1.0), Field(f"{prefix}.events", "int", low=0),
                   Field(f"{prefix}.since", "float", finite=False, low=0.0), Field(f"{prefix}.last_level", "bool"),
                   Field(f"{prefix}.moved", "bool")]
    for cycle in CYCLES:
        prefix = f"pitch.{cycle.label}"
        fields += [Field(f"{prefix}.dt", "float", low=0.0), Field(f"{prefix}.buffer", "array", (None, 3)),
                   Field(f"{prefix}.count", "int", low=0), Field(f"{prefix}.block", "array", (3,)),
                   Field(f"{prefix}.held", "int", low=0), Field(f"{prefix}.jumps", "int", low=0),
                   Field(f"{prefix}.recent", "array", (None,), low=0.0),
                   Field(f"{prefix}.estimate", "array", (2,), low=0.0, optional=True)]
    if core.direct is not None:
        fields += _direct_fields(core.direct)
    fields += [Field(f"outputs.{v.name}", _OUTPUT_KINDS[v.kind]) for v in OUTPUTS]
    return StateSchema(NAME, VERSION, tuple(fields))


def state(core: Estimator) -> dict[str, object]:
    """The values of `schema(core)`'s fields, copies."""
    ekf, frequencies, turn, beat, rates = core.ekf, core.ekf.frequencies, core.ekf.turn, core.beat, core.motion_rates
    values: dict[str, object] = {
        "status": int(core.status), "converged": bool(core.converged), "held_E": np.array(core.held_E, dtype=float),
        "rejected_for": float(core.rejected_for), "unseen_for": float(core.unseen_for),
        "synchronizer.waiting": bool(core.synchronizer.waiting),
        "detector.mean": np.array(core.detector.monitor.mean), "turn_detector.mean": np.array(core.turn_detector.monitor.mean),
        "ekf.axes.x": ekf.axes.x.copy(), "ekf.axes.P": ekf.axes.P.copy(), "ekf.axes.moving": bool(ekf.axes.moving),
        "ekf.phi": np.array(ekf.phi), "ekf.dt": float(ekf._dt),
        **{f"ekf.frequencies.{name}": np.array(getattr(frequencies, attribute)) for name, attribute in _PAIRS.items()},
        "ekf.frequencies.rate_innovation_mean": np.array([m.mean[0] for m in frequencies.monitors]),
        "ekf.frequencies.live": np.array(frequencies.live, dtype=bool),
        "ekf.quaternion.q": np.array(ekf.quaternion.q), "ekf.quaternion.variance": float(ekf.quaternion.p),
        "ekf.turn.per_mm": np.array(turn.per_mm), "ekf.turn.learned": bool(turn.learned),
        "ekf.turn.start": None if turn._start is None else np.array(turn._start),
        "ekf.turn.travel": float(turn._travel), "ekf.noise_samples": int(ekf._noise_samples),
        "clock.phase_variance": float(core.phase_variance), "clock.runs": bool(core.clock_runs),
        "clock.rate_std": float(core.clock_rate_std), "model_error.mean": np.array(core.model_error.mean),
        "model_error.last": None if core.model_error.last is None else np.array(core.model_error.last, dtype=float),
        "ahead_error.predictive": np.array(core.ahead_error.predictive),
        "ahead_error.written": np.array(core.ahead_error.rows(), dtype=float).reshape(-1, 6),
        "coasting.start": None if core.coasting.start is None else np.array(core.coasting.start, dtype=float),
        "walk_share": np.array(core.walk_share.share),
        "beat.lengths": np.array(beat.lengths + [0.0] * (WINDOW - len(beat.lengths))),
        "beat.count": len(beat.lengths), "beat.since": float(beat.since), "beat.last_length": float(beat.last_length),
        "beat.predicted": float(beat.predicted), "beat.spread": float(beat.spread),
        "beat.last_level": bool(beat.last_level), "beat.valid": bool(beat.valid),
        "ekf.frequencies.motion_measured": np.array(frequencies.motion_measured, dtype=bool),
        "pitch.beat_ratio": int(rates.beat_ratio), "pitch.smoothed": float(rates.smoothed),
        "pitch.travel": np.array(rates.travel, dtype=float),
        "pitch.readout": float(rates.readout), "pitch.disagreement": float(rates.disagreement),
        "pitch.readout_jumped": float(rates.readout_jumped), "pitch.readout_ratio": int(rates.readout_ratio),
        "ekf.frequencies.motion_disagreement": np.array(frequencies.motion_disagreement, dtype=float),
    }
    if ekf.learn_noise:
        values["ekf.position_variance"] = np.array(ekf.position_variance)
    if ekf.aperiodic is not None:
        aperiodic = ekf.aperiodic
        values.update({"ekf.aperiodic.rate": np.array(aperiodic.rate), "ekf.aperiodic.last": np.array(aperiodic.last),
                       "ekf.aperiodic.dt": float(aperiodic.dt), "ekf.aperiodic.phase": float(aperiodic.phase),
                       "ekf.aperiodic.growth": float(aperiodic.growth)})
    for cycle, offset in zip(CYCLES, core.offsets):
        prefix = f"offsets.{cycle.label}"
        values.update({f"{prefix}.mean": np.array([offset.mean.real, offset.mean.imag]), f"{prefix}.events": int(offset.events),
                       f"{prefix}.since": float(offset.since), f"{prefix}.last_level": bool(offset.last_level),
                       f"{prefix}.moved": bool(offset.moved)})
    for cycle, tracker in zip(CYCLES, rates.trackers):
        values.update(_tracker_state(f"pitch.{cycle.label}", tracker))
    if core.direct is not None:
        values.update(_direct_state(core.direct))
    values.update({f"outputs.{name}": value for name, value in core.outputs.items()})
    return values


def load(core: Estimator, values: dict[str, object]) -> None:
    """Set `core` (built from the parameters the state was taken with) to the state `values`;
    what follows from it is recomputed. StateError naming the field where a value is not as its
    field says, or where the values do not go together (a covariance that is not positive
    semi-definite, a quaternion off the unit sphere, a beat of no length)."""
    v = values
    schema(core).check(v)
    _check_consistent(core, v)
    core.status = Status(v["status"])
    core.converged, core.held_E = bool(v["converged"]), np.array(v["held_E"], dtype=float)
    core.rejected_for, core.unseen_for = float(v["rejected_for"]), float(v["unseen_for"])
    core.synchronizer.waiting = bool(v["synchronizer.waiting"])
    core.detector.monitor.mean = _floats(v["detector.mean"])
    core.turn_detector.monitor.mean = _floats(v["turn_detector.mean"])
    core.phase_variance, core.clock_runs = float(v["clock.phase_variance"]), bool(v["clock.runs"])
    core.clock_rate_std = float(v["clock.rate_std"])
    core.model_error.mean = _floats(v["model_error.mean"])
    core.model_error.last = None if v["model_error.last"] is None else _floats(v["model_error.last"])
    _load_ahead_error(core.ahead_error, v)
    core.coasting.start = None if v["coasting.start"] is None else _floats(v["coasting.start"])
    core.walk_share.share = _floats(v["walk_share"])
    _load_pitch(core, v)
    _load_filter(core, v)
    beat = core.beat
    beat.lengths = _floats(v["beat.lengths"])[:v["beat.count"]]
    beat.since, beat.last_length = float(v["beat.since"]), float(v["beat.last_length"])
    beat.predicted, beat.spread = float(v["beat.predicted"]), float(v["beat.spread"])
    beat.last_level, beat.valid = bool(v["beat.last_level"]), bool(v["beat.valid"])
    for cycle, offset in zip(CYCLES, core.offsets):
        prefix = f"offsets.{cycle.label}"
        re, im = _floats(v[f"{prefix}.mean"])
        offset.mean, offset.events = complex(re, im), int(v[f"{prefix}.events"])
        offset.since, offset.last_level = float(v[f"{prefix}.since"]), bool(v[f"{prefix}.last_level"])
        offset.moved = bool(v[f"{prefix}.moved"])
    for name in core.outputs:
        core.outputs[name] = _output(v[f"outputs.{name}"])
    if core.direct is not None:
        _load_direct(core.direct, v, [core.outputs[f"F.{a}"] for a in "xyz"])


def _check_consistent(core: Estimator, v: dict[str, object]) -> None:
    """What no single field's bounds can say."""
    for axis, P in enumerate(np.asarray(v["ekf.axes.P"])):
        if not (np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() >= -1e-9 * max(1.0, float(np.abs(P).max()))):
            raise StateError(f"field 'ekf.axes.P': axis {axis}'s covariance is not symmetric positive semi-definite")
    for name in ("ekf.quaternion.q", "ekf.turn.start"):
        q = v[name]
        if q is not None and abs(float(np.sqrt(np.dot(q, q))) - 1.0) > UNIT_TOLERANCE:
            raise StateError(f"field '{name}': not a unit quaternion")
    if core.direct is not None:
        _check_direct(core.direct, v)
    count = v["beat.count"]
    if count and not (np.asarray(v["beat.lengths"])[:count].min() > 0.0 and v["beat.predicted"] > 0.0
                      and v["beat.spread"] > 0.0):
        raise StateError("field 'beat.lengths': a beat of no length, or its prediction none")
    for cycle, tracker in zip(CYCLES, core.motion_rates.trackers):
        prefix = f"pitch.{cycle.label}"
        dt, buffer = v[f"{prefix}.dt"], np.asarray(v[f"{prefix}.buffer"])
        if dt > 0.0:
            tracker = copy.copy(tracker)
            tracker.start(dt)  # a copy sized as the saved one was: its sizes follow from dt
            if buffer.shape[0] != tracker.size or v[f"{prefix}.held"] >= tracker.stride:
                raise StateError(f"field '{prefix}.buffer': {buffer.shape[0]} samples and a block of "
                                 f"{v[f'{prefix}.held']}, not {tracker.size} and fewer than {tracker.stride} at dt = {dt:g} s")
        elif buffer.shape[0]:
            raise StateError(f"field '{prefix}.buffer': a tracker not started (dt 0) holds no samples")


def _load_filter(core: Estimator, v: dict[str, object]) -> None:
    ekf = core.ekf
    axes, frequencies, turn = ekf.axes, ekf.frequencies, ekf.turn
    axes.x[:], axes.P[:] = v["ekf.axes.x"], v["ekf.axes.P"]  # in place: x and P are views of one matrix
    axes.moving = bool(v["ekf.axes.moving"])
    ekf.phi, ekf._dt = _floats(v["ekf.phi"]), float(v["ekf.dt"])
    for name, attribute in _PAIRS.items():
        setattr(frequencies, attribute, _floats(v[f"ekf.frequencies.{name}"]))
    for monitor, mean in zip(frequencies.monitors, _floats(v["ekf.frequencies.rate_innovation_mean"])):
        monitor.mean = [mean]
    frequencies.live = [bool(b) for b in np.asarray(v["ekf.frequencies.live"])]
    ekf.quaternion.q, ekf.quaternion.p = _floats(v["ekf.quaternion.q"]), float(v["ekf.quaternion.variance"])
    turn.per_mm, turn.learned = _floats(v["ekf.turn.per_mm"]), bool(v["ekf.turn.learned"])
    turn._start = None if v["ekf.turn.start"] is None else _floats(v["ekf.turn.start"])
    turn._travel = float(v["ekf.turn.travel"])
    ekf._noise_samples = int(v["ekf.noise_samples"])
    if ekf.learn_noise:
        ekf.position_variance = _floats(v["ekf.position_variance"])
    if ekf.aperiodic is not None:
        aperiodic = ekf.aperiodic
        aperiodic.rate, aperiodic.last = _floats(v["ekf.aperiodic.rate"]), _floats(v["ekf.aperiodic.last"])
        aperiodic.dt, aperiodic.phase = float(v["ekf.aperiodic.dt"]), float(v["ekf.aperiodic.phase"])
        aperiodic.growth = float(v["ekf.aperiodic.growth"])
    frequencies.motion_measured = [bool(b) for b in np.asarray(v["ekf.frequencies.motion_measured"])]
    frequencies.motion_disagreement = _floats(v["ekf.frequencies.motion_disagreement"])
    ekf.time_heart_by_motion(core.converged and not core.clock_runs)  # as the last step left it
    ekf._regress()


def _tracker_state(prefix: str, tracker: PitchTracker) -> dict[str, object]:
    started = tracker.dt > 0.0
    return {
        f"{prefix}.dt": float(tracker.dt),
        f"{prefix}.buffer": tracker.buffer.copy() if started else np.zeros((0, 3)),
        f"{prefix}.count": int(tracker.count) if started else 0,
        f"{prefix}.block": np.array(tracker.block if started else [0.0] * 3, dtype=float),
        f"{prefix}.held": int(tracker.held) if started else 0,
        f"{prefix}.jumps": int(tracker.jumps) if started else 0,
        f"{prefix}.recent": np.array(tracker.recent if started else [], dtype=float),
        f"{prefix}.estimate": None if tracker.estimate is None else np.array(tracker.estimate, dtype=float),
    }


def _load_pitch(core: Estimator, v: dict[str, object]) -> None:
    """The trackers (started at their saved step, `_check_consistent`) and the rates' fusion."""
    rates = core.motion_rates
    rates.beat_ratio, rates.smoothed = int(v["pitch.beat_ratio"]), float(v["pitch.smoothed"])
    rates.travel = _floats(v["pitch.travel"])
    rates.readout, rates.disagreement = float(v["pitch.readout"]), float(v["pitch.disagreement"])
    rates.readout_jumped, rates.readout_ratio = float(v["pitch.readout_jumped"]), int(v["pitch.readout_ratio"])
    rates._read_rate, rates._read_pitch = 0.0, None  # the next readout is taken afresh
    for cycle, tracker in zip(CYCLES, rates.trackers):
        prefix = f"pitch.{cycle.label}"
        if v[f"{prefix}.dt"] > 0.0:
            tracker.start(float(v[f"{prefix}.dt"]))
            tracker.buffer = np.array(v[f"{prefix}.buffer"], dtype=float)
            tracker.count, tracker.held, tracker.jumps = int(v[f"{prefix}.count"]), int(v[f"{prefix}.held"]), int(v[f"{prefix}.jumps"])
            tracker.block = _floats(v[f"{prefix}.block"])
            tracker.recent = _floats(v[f"{prefix}.recent"])
        else:
            tracker.dt = 0.0
        estimate = v[f"{prefix}.estimate"]
        tracker.estimate = None if estimate is None else tuple(_floats(estimate))


def _direct_fields(direct: DirectPredictor) -> list[Field]:
    """The direct predictor's (estimator_fmu.direct): weights, normal equations and the prior's
    weight, the averaged misses, the held correction, the ring's pace, counters and rows (the
    samples, the forecasts awaiting their targets) and the fits not yet taken."""
    n = direct.beta.shape[1]
    return [Field("direct.weights", "array", (2, n, 3)), Field("direct.normal", "array", (2, n + 3, n + 3)),
            Field("direct.prior_weight", "float", low=PRIOR_FLOOR, high=1.0),
            Field("direct.errors", "array", (4, 6)), Field("direct.noise", "array", (6,), low=0.0),
            Field("direct.correction", "array", (6,)),
            Field("direct.dt", "float", low=0.0), Field("direct.horizon", "float", low=0.0),
            Field("direct.since", "int", low=0), Field("direct.since_blend", "int", low=0),
            Field("direct.samples", "array", (None, WIDTH)),
            Field("direct.pending", "array", (None,), dtype="i8", low=0)]


def _direct_state(direct: DirectPredictor) -> dict[str, object]:
    return {"direct.weights": direct.beta.copy(), "direct.normal": direct.normal.copy(),
            "direct.prior_weight": float(direct.prior_weight), "direct.errors": direct.errors.copy(),
            "direct.noise": direct.fit_noise.copy(),
            "direct.correction": np.array(direct.correction, dtype=float),
            "direct.dt": float(direct.dt), "direct.horizon": float(direct.horizon), "direct.since": int(direct.since),
            "direct.since_blend": int(direct.since_blend), "direct.samples": direct.samples(),
            "direct.pending": np.array(direct.pending_backs(), dtype=np.int64)}


def _check_direct(direct: DirectPredictor, v: dict[str, object]) -> None:
    dt, horizon, rows = v["direct.dt"], v["direct.horizon"], len(v["direct.samples"])
    pending = v["direct.pending"]
    if dt == 0.0 and rows == 0 and len(pending) == 0:
        return
    if not (dt > 0.0 and rows <= direct.ring_size(dt, horizon) <= MAX_ROWS):
        raise StateError("field 'direct.samples': more rows than the ring keeps at 'direct.dt' and "
                         "'direct.horizon', rows without a step, or a step too short for a ring")
    if len(pending) > BATCH_FITS or np.any(np.diff(pending) >= 0) or np.any(pending > rows - direct.fit_rows(dt, horizon)):
        raise StateError("field 'direct.pending': more fits than a batch, not newest last, or a fit "
                         "whose rows 'direct.samples' does not hold")


def _load_direct(direct: DirectPredictor, v: dict[str, object], last: list[float]) -> None:
    direct.beta, direct.normal = np.array(v["direct.weights"], dtype=float), np.array(v["direct.normal"], dtype=float)
    direct.errors = np.array(v["direct.errors"], dtype=float)
    direct.prior_weight, direct.fit_noise = float(v["direct.prior_weight"]), np.array(v["direct.noise"], dtype=float)
    if v["direct.dt"] > 0.0:
        direct.lay_out(float(v["direct.dt"]), float(v["direct.horizon"]))  # with the weights loaded: w G as saved
        direct.load_samples(np.asarray(v["direct.samples"], dtype=float), last,
                            [int(back) for back in v["direct.pending"]])
    direct.since, direct.since_blend = int(v["direct.since"]), int(v["direct.since_blend"])
    direct.correction = _floats(v["direct.correction"])
    direct.fold()


def _floats(values: object) -> list[float]:
    return [float(x) for x in np.asarray(values, dtype=float).ravel()]


def _output(value: object) -> float | bool | int:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    return float(value)


def _load_ahead_error(ahead: AheadError, v: dict) -> None:
    """The F_ahead kept for the positions one horizon on: the next step sets their lag (`pace`)."""
    ahead.predictive = _floats(v["ahead_error.predictive"])
    rows = [tuple(float(c) for c in row) for row in v["ahead_error.written"]]
    ahead.written = deque(rows, maxlen=len(rows) + 1)
    ahead.lag, ahead.paced = max(1, len(rows) - 1), (0.0, 0.0)
