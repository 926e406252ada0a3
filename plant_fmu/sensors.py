"""The microBIRD magnetic tracker and the rate readout of a device."""
from __future__ import annotations

import math

import numpy as np

from fmu_common.quaternion import perturb
from fmu_common.state import Field, copy_rng, nested, part, prefixed, rng_state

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
        self._block_start: dict = {}  # the generator's state the block was drawn from
        self._next = 0

    def draw(self) -> list[float]:
        i = self._next
        if i == len(self._block):
            self._refill()
            i = 0
        self._next = i + 1
        return self._block[i]

    def _refill(self) -> None:
        self._block_start = self.rng.bit_generator.state
        self._block = self.rng.standard_normal((BLOCK, self.width)).tolist()

    # --- state (fmu_common.state): the block is redrawn from the state it was drawn from ------------
    @staticmethod
    def state_fields() -> tuple[Field, ...]:
        return block_fields()

    def state(self) -> dict:
        return block_state(self)

    def load_state(self, values: dict) -> None:
        load_block(self, values)


def block_fields() -> tuple[Field, ...]:
    """A block stream's true state: its generator's state when the current block was drawn
    (or now, before the first) and how many of the block's samples were drawn."""
    return Field("rng", "rng"), Field("drawn", "int", low=0, high=BLOCK)


def block_state(stream) -> dict:
    if stream._block:
        return {"rng": copy_rng(stream._block_start), "drawn": stream._next}
    return {"rng": rng_state(stream.rng), "drawn": 0}


def load_block(stream, values: dict) -> None:
    """Set a block stream (NoiseStream, tracker_noise.StudentStream) to `block_state`'s values:
    the block redrawn, the generator after it, as they were."""
    stream.rng.bit_generator.state = values["rng"]
    stream._block, stream._next = [], 0
    if values["drawn"]:
        stream._refill()
        stream._next = values["drawn"]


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

    # --- state (fmu_common.state): the noise streams; `bias` is set at every measurement ----------
    def state_fields(self) -> tuple[Field, ...]:
        heavy = prefixed("heavy_tails.", block_fields()) if self.heavy_tails is not None else ()
        return (*prefixed("noise.", block_fields()), *heavy)

    def state(self) -> dict:
        heavy = nested("heavy_tails.", block_state(self.heavy_tails)) if self.heavy_tails is not None else {}
        return {**nested("noise.", self.noise.state()), **heavy}

    def load_state(self, values: dict) -> None:
        self.noise.load_state(part("noise.", values))
        if self.heavy_tails is not None:
            load_block(self.heavy_tails, part("heavy_tails.", values))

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

    def state_fields(self) -> tuple[Field, ...]:
        """The reading held (finite: one is taken at the start) and the noise stream; `valid`
        is set at every reading."""
        return (Field("value", "float"), *prefixed("noise.", block_fields()))

    def state(self) -> dict:
        return {"value": self.value, **nested("noise.", self.noise.state())}

    def load_state(self, values: dict) -> None:
        self.value = values["value"]
        self.noise.load_state(part("noise.", values))

    def measure(self, t: float, rate: float, fresh: bool = True) -> float:
        stopped = 0.0 <= self.stop_time <= t + 1e-9  # times accumulate in floats
        if (fresh and not stopped) or self.value != self.value:  # a stopped readout still has a first value
            self.value = rate + (self.noise_std * self.noise.draw()[0] if self.noise_std > 0.0 else 0.0)
        self.valid = not stopped
        return self.value
