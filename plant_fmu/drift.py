"""Slow non-periodic drift of the heart (the paper's Discussion: "physiological motion
may include non-periodic components").

Each axis follows an Ornstein-Uhlenbeck process with standard deviation sigma and time
constant tau, exactly discretized over a step dt:

    D(t + dt) = D(t) exp(-dt / tau) + sigma sqrt(1 - exp(-2 dt / tau)) n,   n ~ N(0, 1)

It starts at zero, so a run begins on the undisturbed heart.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.state import Field, nested, part, prefixed

from .sensors import NoiseStream, block_fields

# A drift beyond this many standard deviations is no state of the process.
MAX_DEVIATIONS = 100.0


class Drift:
    """A slow drift of the whole heart: per axis, the Ornstein-Uhlenbeck process above.

    Parameters
    ----------
    sigma : float
        Stationary standard deviation per axis [mm].
    time_constant : float
        Correlation time [s].
    rng : numpy.random.Generator
        The stream for its noise.
    """

    def __init__(self, sigma: float, time_constant: float, rng: np.random.Generator) -> None:
        self.sigma = sigma
        self.time_constant = time_constant
        self.noise = NoiseStream(rng, 3)
        self.value = [0.0, 0.0, 0.0]
        self._dt = None

    # --- state (fmu_common.state): the displacement and the noise; the step's factors are recomputed
    def state_fields(self) -> tuple[Field, ...]:
        reach = MAX_DEVIATIONS * self.sigma
        return Field("value", "array", (3,), low=-reach, high=reach), *prefixed("noise.", block_fields())

    def state(self) -> dict:
        return {"value": np.array(self.value), **nested("noise.", self.noise.state())}

    def load_state(self, values: dict) -> None:
        self.value = values["value"].tolist()
        self.noise.load_state(part("noise.", values))

    def advance(self, dt: float) -> None:
        if dt != self._dt:
            self._dt = dt
            self._decay = math.exp(-dt / self.time_constant)
            self._spread = self.sigma * math.sqrt(1.0 - self._decay * self._decay)
        n = self.noise.draw()
        decay, spread = self._decay, self._spread
        self.value = [decay * d + spread * e for d, e in zip(self.value, n)]
