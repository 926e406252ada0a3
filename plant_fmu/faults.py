"""Faults injected between the phantom and its sensors, each with its ground truth.

* Tracker dropouts (a scripted window, and random single samples): the tracker holds its
  last sample and `tracker.valid` turns false (no NaN crosses an FMI connection).
* Outlier bursts: with `outlier.probability` per sample, the position jumps by
  `outlier.magnitude` in a random direction (`truth.outlier`).
* Magnetic distortion: from `distortion.time`, the position drifts at `distortion.rate`
  along (1, 1, 0)/sqrt(2) (`truth.distortion.*`).
* Quaternion glitches: with `quaternion.glitch_probability` per sample, the quaternion is
  sign-flipped or scaled off the unit sphere by 1.2, alternately (`truth.q_glitch`).
* Readouts stopping: after `ventilator.stop_time` / `ecg.stop_time` the rate holds its last
  value and `ventilator.valid` / `ecg.valid` turn false.
* Rate changes: a step of `*.step_factor` at `*.step_time` and a ramp to `*.ramp_factor`
  over `*.ramp_duration` from `*.ramp_time`, for the respiration and the heart rate.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.state import Field, StateError, nested, part, prefixed

from .parameters import PlantParameters
from .sensors import NoiseStream, block_fields

DISTORTION_DIRECTION = (math.sqrt(0.5), math.sqrt(0.5), 0.0)
_NO_DRAW = [0.0] * 6
EPS = 1e-9  # times accumulate in floats: an event at 10 s starts at the sample labelled 10 s


def rate_factor(t: float, step_time: float, step_factor: float, ramp_time: float, ramp_duration: float,
                ramp_factor: float) -> float:
    """Multiplier of a base rate at time t: a step, then (or and) a linear ramp."""
    t += EPS
    factor = step_factor if 0.0 <= step_time <= t else 1.0
    if 0.0 <= ramp_time <= t:
        share = min((t - ramp_time) / ramp_duration, 1.0)
        factor *= 1.0 + share * (ramp_factor - 1.0)
    return factor


class TrackerFaults:
    """Corrupts each tracker sample as the parameters say, and keeps the truth of it.

    Parameters
    ----------
    p : PlantParameters
        Its tracker-fault parameters (dropouts, distortion, outliers, quaternion glitches).
    rng : numpy.random.Generator
        The stream for the fault draws.
    """

    def __init__(self, p: PlantParameters, rng: np.random.Generator) -> None:
        self.p = p
        self.active = (p.dropout_time >= 0.0 or p.distortion_time >= 0.0 or p.dropout_probability > 0.0
                       or p.outlier_probability > 0.0 or p.quaternion_glitch_probability > 0.0)
        self.draws = NoiseStream(rng, 6)  # uniforms for the events, normals for the jump direction
        self.glitches = 0
        self.held: tuple[list[float], list[float]] | None = None
        self.dropout = self.outlier = self.glitch = False
        self.distortion = [0.0, 0.0, 0.0]

    # --- state (fmu_common.state): the sample held, the glitch count, the draws; the flags and the
    # distortion are set by every apply
    @staticmethod
    def state_fields() -> tuple[Field, ...]:
        return (Field("held.position", "array", (3,), optional=True), Field("held.quaternion", "array", (4,), optional=True),
                Field("glitches", "int", low=0, high=2**62), *prefixed("draws.", block_fields()))

    def state(self) -> dict:
        held = (None, None) if self.held is None else (np.array(self.held[0]), np.array(self.held[1]))
        return {"held.position": held[0], "held.quaternion": held[1], "glitches": self.glitches,
                **nested("draws.", self.draws.state())}

    def load_state(self, values: dict) -> None:
        position, q = values["held.position"], values["held.quaternion"]
        if (position is None) != (q is None):
            raise StateError("field 'faults.held.quaternion': a held sample has a position and a quaternion, or neither")
        self.held = None if position is None else (position.tolist(), q.tolist())
        self.glitches = values["glitches"]
        self.draws.load_state(part("draws.", values))

    def apply(self, t: float, position: list[float], q: list[float]) -> tuple[list[float], list[float], bool]:
        """(position, quaternion, valid) as the tracker reports them at time t."""
        if not self.active:
            return position, q, True
        p = self.p
        t += EPS
        random = p.outlier_probability or p.quaternion_glitch_probability or p.dropout_probability
        u = self.draws.draw() if random else _NO_DRAW  # normals: events by their CDF, directions as they are
        drift = p.distortion_rate * (t - p.distortion_time) if 0.0 <= p.distortion_time <= t else 0.0
        self.distortion = [drift * c for c in DISTORTION_DIRECTION]
        position = [x + d for x, d in zip(position, self.distortion)]
        self.outlier = _happens(u[0], p.outlier_probability)
        if self.outlier:
            norm = math.sqrt(u[3] ** 2 + u[4] ** 2 + u[5] ** 2) or 1.0
            position = [x + p.outlier_magnitude * c / norm for x, c in zip(position, u[3:])]
        self.glitch = _happens(u[1], p.quaternion_glitch_probability)
        if self.glitch:
            self.glitches += 1
            q = [-c for c in q] if self.glitches % 2 else [1.2 * c for c in q]
        scripted = 0.0 <= p.dropout_time <= t < p.dropout_time + p.dropout_duration
        self.dropout = scripted or _happens(u[2], p.dropout_probability)
        if self.dropout and self.held is not None:
            return self.held[0], self.held[1], False
        self.held = (position, q)
        return position, q, not self.dropout


def _happens(normal: float, probability: float) -> bool:
    """An event of the given probability, decided by a standard normal draw."""
    return probability > 0.0 and 0.5 * math.erfc(-normal / math.sqrt(2.0)) < probability
