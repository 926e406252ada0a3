"""The estimator core's true state, by public dotted names (`Estimator.state`, `load_state`).

Only what the filter has learned or is in the middle of: the axes' x and P, the cycles'
phases, rates and their covariances, the quaternion and its variance, the monitors' running
averages and the learned model error, the beat clock, the phase offsets, the synchronizer's waiting request, the rate
searches' buffers, the status and the outputs of the last step (which the next step reads,
and a host reads before it). Whatever follows from the parameters (layout, regressor, process
noise, arcs) or from this state (the regressor's rows, the predicted readout, the searches'
Fourier basis) is rebuilt, not saved.
"""
from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from fmu_common.state import Field, StateError, StateSchema

from .beat_clock import WINDOW
from .blocks import MAX_DIFFUSION
from .cycles import CYCLES, Cycle
from .ekf import NOISE_CEILING, NOISE_FLOOR
from .interface import OUTPUTS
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
MAX_WINDOW = 10_000  # samples of a rate search's window (4 periods of 0.04 Hz at 10 ms)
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
        Field("coasting.start", "array", (18,), optional=True),
        Field("walk_share", "array", (6,), low=0.0),
        Field("beat.lengths", "array", (WINDOW,), low=0.0),
        Field("beat.count", "int", low=0, high=WINDOW),
        Field("beat.since", "float", finite=False, low=0.0),
        Field("beat.last_length", "float", low=0.0),
        Field("beat.predicted", "float", low=0.0),
        Field("beat.spread", "float", low=0.0),
        Field("beat.last_level", "bool"),
        Field("beat.valid", "bool"),
        Field("searches.suspected", "array", (2,), dtype="?"),
        Field("searches.timed", "array", (2,), dtype="?"),
        Field("searches.E", "array", (3,), optional=True),
    ]
    if ekf.learn_noise:
        fields.append(Field("ekf.position_variance", "array", (3,), low=NOISE_FLOOR, high=NOISE_CEILING))
    for cycle in CYCLES:
        prefix = f"offsets.{cycle.label}"
        fields += [Field(f"{prefix}.mean", "array", (2,), low=-1.0, high=1.0), Field(f"{prefix}.events", "int", low=0),
                   Field(f"{prefix}.since", "float", finite=False, low=0.0), Field(f"{prefix}.last_level", "bool"),
                   Field(f"{prefix}.moved", "bool")]
    for cycle, search in zip(CYCLES, core.stopped_readouts.searches):
        if search is None:
            continue
        prefix = f"searches.{cycle.label}"
        fields += [Field(f"{prefix}.running", "bool"), Field(f"{prefix}.dt", "float", low=0.0),
                   Field(f"{prefix}.frequency", "float", low=0.0), Field(f"{prefix}.window", "int", low=0, high=MAX_WINDOW),
                   Field(f"{prefix}.buffer", "array", (None, 4)), Field(f"{prefix}.count", "int", low=0),
                   Field(f"{prefix}.since", "int", low=0),
                   Field(f"{prefix}.template", "array", (2, 3, _template_width(core, cycle)), optional=True)]
    fields += [Field(f"outputs.{v.name}", _OUTPUT_KINDS[v.kind]) for v in OUTPUTS]
    return StateSchema(NAME, VERSION, tuple(fields))


def _template_width(core: Estimator, cycle: Cycle) -> int:
    layout = core.ekf.layout
    return layout.hr if cycle == Cycle.RESPIRATION else layout.hc


def state(core: Estimator) -> dict[str, object]:
    """The values of `schema(core)`'s fields, copies."""
    ekf, frequencies, turn, beat, readouts = core.ekf, core.ekf.frequencies, core.ekf.turn, core.beat, core.stopped_readouts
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
        "searches.suspected": np.array(readouts._suspected, dtype=bool), "searches.timed": np.array(readouts.timed, dtype=bool),
        "searches.E": None if readouts._E is None else np.array(readouts._E, dtype=float),
    }
    if ekf.learn_noise:
        values["ekf.position_variance"] = np.array(ekf.position_variance)
    for cycle, offset in zip(CYCLES, core.offsets):
        prefix = f"offsets.{cycle.label}"
        values.update({f"{prefix}.mean": np.array([offset.mean.real, offset.mean.imag]), f"{prefix}.events": int(offset.events),
                       f"{prefix}.since": float(offset.since), f"{prefix}.last_level": bool(offset.last_level),
                       f"{prefix}.moved": bool(offset.moved)})
    for cycle, search in zip(CYCLES, readouts.searches):
        if search is None:
            continue
        prefix, template, running = f"searches.{cycle.label}", readouts._templates[cycle], search.running
        values.update({
            f"{prefix}.running": running, f"{prefix}.dt": float(search.dt),
            f"{prefix}.frequency": float(search.frequency) if running else 0.0,
            f"{prefix}.window": int(search.window) if running else 0,
            f"{prefix}.buffer": search._buffer.copy() if running else np.zeros((0, 4)),
            f"{prefix}.count": int(search._count) if running else 0,
            f"{prefix}.since": int(search._since) if running else 0,
            f"{prefix}.template": None if template is None else np.array([template.real, template.imag]),
        })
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
    _load_searches(core, v)
    for name in core.outputs:
        core.outputs[name] = _output(v[f"outputs.{name}"])


def _check_consistent(core: Estimator, v: dict[str, object]) -> None:
    """What no single field's bounds can say."""
    for axis, P in enumerate(np.asarray(v["ekf.axes.P"])):
        if not (np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() >= -1e-9 * max(1.0, float(np.abs(P).max()))):
            raise StateError(f"field 'ekf.axes.P': axis {axis}'s covariance is not symmetric positive semi-definite")
    for name in ("ekf.quaternion.q", "ekf.turn.start"):
        q = v[name]
        if q is not None and abs(float(np.sqrt(np.dot(q, q))) - 1.0) > UNIT_TOLERANCE:
            raise StateError(f"field '{name}': not a unit quaternion")
    count = v["beat.count"]
    if count and not (np.asarray(v["beat.lengths"])[:count].min() > 0.0 and v["beat.predicted"] > 0.0
                      and v["beat.spread"] > 0.0):
        raise StateError("field 'beat.lengths': a beat of no length, or its prediction none")
    for cycle, search in zip(CYCLES, core.stopped_readouts.searches):
        prefix = f"searches.{cycle.label}"
        if search is None or not v[f"{prefix}.running"]:
            continue
        window, buffer = v[f"{prefix}.window"], np.asarray(v[f"{prefix}.buffer"])
        if not (window >= 8 and buffer.shape[0] == window and v[f"{prefix}.dt"] > 0.0 and v[f"{prefix}.frequency"] > 0.0):
            raise StateError(f"field '{prefix}.buffer': a running search needs a window of 8 samples or more, "
                             "its buffer as long, a step and a frequency")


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
    ekf.time_heart_by_motion(core.converged and not core.clock_runs)  # as the last step left it
    ekf._regress()


def _load_searches(core: Estimator, v: dict[str, object]) -> None:
    readouts = core.stopped_readouts
    readouts._suspected = [bool(b) for b in np.asarray(v["searches.suspected"])]
    readouts.timed = [bool(b) for b in np.asarray(v["searches.timed"])]
    readouts._E = None if v["searches.E"] is None else np.array(v["searches.E"], dtype=float)
    for cycle, search in zip(CYCLES, readouts.searches):
        if search is None:
            continue
        prefix, template = f"searches.{cycle.label}", v[f"searches.{cycle.label}.template"]
        readouts._templates[cycle] = None if template is None else template[0] + 1j * template[1]
        search.dt = float(v[f"{prefix}.dt"])
        if not v[f"{prefix}.running"]:
            search.stop()
            continue
        search.build(float(v[f"{prefix}.frequency"]), int(v[f"{prefix}.window"]))
        search._buffer = np.array(v[f"{prefix}.buffer"], dtype=float)
        search._count, search._since = int(v[f"{prefix}.count"]), int(v[f"{prefix}.since"])
        search.running = True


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
