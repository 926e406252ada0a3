"""The microBIRD magnetic tracker and the rate readout of a device."""
from __future__ import annotations

import math

import numpy as np

from fmu_common.quaternion import perturb

BLOCK = 1024  # noise samples drawn at a time: one generator call per block, not per step


class NoiseStream:
    """Standard normal samples of a fixed width, drawn from one generator in blocks.

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream.
    width : int
        Samples per draw.
    """

    def __init__(self, rng: np.random.Generator, width: int) -> None:
        self.rng = rng
        self.width = width
        self._block: list[list[float]] = []
        self._next = 0

    def draw(self) -> list[float]:
        i = self._next
        if i == len(self._block):
            self._block = self.rng.standard_normal((BLOCK, self.width)).tolist()
            i = 0
        self._next = i + 1
        return self._block[i]


class Tracker:
    """6-DOF sensor on the front foot: position noise [mm] per axis and orientation noise [deg].

    The position noise is Gaussian, or Student-t with `heavy_tails` (a StudentStream), of
    the set standard deviation per axis; with `bias` (a FieldBias) the position is also off
    by the field's static bias at the true position (`self.bias`). The orientation noise is a
    rotation vector with independent N(0, sigma^2) components, applied in the robot frame:
    q_measured = q_true * exp(delta / 2). The quaternion is scalar first, rotates
    robot-frame vectors into the tracker frame, and is reported with qw >= 0.

    Parameters
    ----------
    position_noise : tuple of float
        Standard deviation per axis (x, y, z) [mm].
    orientation_noise_deg : float
        Standard deviation of each rotation-vector component [deg].
    rng : numpy.random.Generator
        The stream for the Gaussian noise.
    heavy_tails : StudentStream, optional
        Student-t position noise instead of Gaussian.
    bias : FieldBias, optional
        The field's static position bias.
    """

    def __init__(self, position_noise: tuple[float, float, float], orientation_noise_deg: float,
                 rng: np.random.Generator, heavy_tails=None, bias=None) -> None:
        self.position_noise = tuple(position_noise)
        self.orientation_noise = math.radians(orientation_noise_deg)
        self.noise = NoiseStream(rng, 6)
        self.heavy_tails = heavy_tails
        self.field = bias
        self.bias = [0.0, 0.0, 0.0]

    def measure(self, position: list[float], quaternion: list[float]) -> tuple[list[float], list[float]]:
        n = self.noise.draw()
        sx, sy, sz = self.position_noise
        e = n if self.heavy_tails is None else self.heavy_tails.draw()
        measured = [position[0] + sx * e[0], position[1] + sy * e[1], position[2] + sz * e[2]]
        if self.field is not None:
            self.bias = self.field.at(position)
            measured = [m + b for m, b in zip(measured, self.bias)]
        sigma = self.orientation_noise
        return measured, perturb(quaternion, [sigma * n[3], sigma * n[4], sigma * n[5]])


class RateReadout:
    """A measured rate [Hz]: a rate plus Gaussian noise, drawn at each fresh reading and held
    in between. From `stop_time` (if not negative) it holds its last value and reports
    itself invalid.

    Parameters
    ----------
    noise : float
        Standard deviation of a reading [Hz].
    rng : numpy.random.Generator
        The stream for its noise.
    stop_time : float
        Time from which it holds its value and is invalid [s]; negative: never.
    """

    def __init__(self, noise: float, rng: np.random.Generator, stop_time: float = -1.0) -> None:
        self.noise_std = noise
        self.noise = NoiseStream(rng, 1)
        self.stop_time = stop_time
        self.value = float("nan")
        self.valid = True

    def measure(self, t: float, rate: float, fresh: bool = True) -> float:
        stopped = 0.0 <= self.stop_time <= t + 1e-9  # times accumulate in floats
        if (fresh and not stopped) or self.value != self.value:  # a stopped readout still has a first value
            self.value = rate + (self.noise_std * self.noise.draw()[0] if self.noise_std > 0.0 else 0.0)
        self.valid = not stopped
        return self.value
