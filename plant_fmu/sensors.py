"""The microBIRD magnetic tracker and the ventilator/ECG rate readouts."""
from __future__ import annotations

import math

import numpy as np

from .surface import quaternion_multiply, rotation_vector_quaternion


class Tracker:
    """6-DOF sensor on the front foot: Gaussian position noise [mm] and orientation noise [deg].

    The orientation noise is a rotation vector with independent N(0, sigma^2) components,
    applied in the robot frame: q_measured = q_true * exp(delta / 2). The quaternion is
    scalar first, rotates robot-frame vectors into the tracker frame, and is reported
    with qw >= 0.
    """

    def __init__(self, position_noise: float, orientation_noise_deg: float, rng: np.random.Generator) -> None:
        self.position_noise = position_noise
        self.orientation_noise = math.radians(orientation_noise_deg)
        self.rng = rng

    def measure(self, position: np.ndarray, quaternion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        noise = self.rng.standard_normal(6)
        measured_position = position + self.position_noise * noise[:3]
        q = quaternion_multiply(quaternion, rotation_vector_quaternion(self.orientation_noise * noise[3:]))
        q /= math.sqrt(q @ q)
        return measured_position, (q if q[0] >= 0.0 else -q)


class RateReadout:
    """A measured rate [Hz]: the current cycle's true rate plus Gaussian noise."""

    def __init__(self, noise: float, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng

    def measure(self, rate: float) -> float:
        if self.noise <= 0.0:
            return rate
        return rate + self.noise * self.rng.standard_normal()
