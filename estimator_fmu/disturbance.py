"""Detection of unmodelled motion (a slip) from the position innovations.

Under the model the innovations nu_j are white with variance S_j. Their exponential
average m (time constant tau, weight a = dt / tau) then has variance S a / (2 - a); the
statistic sum_j m_j^2 / var_j is about chi-square with 3 degrees of freedom. Above the
threshold the motion is declared unmodelled and E's variance is inflated by
`inflation * m^2`, so E, not the Fourier coefficients, absorbs the jump.
"""
from __future__ import annotations

import numpy as np


class DisturbanceDetector:
    def __init__(self, time_constant: float, threshold: float, inflation: float) -> None:
        self.time_constant = time_constant
        self.threshold = threshold
        self.inflation = inflation
        self.mean = [0.0, 0.0, 0.0]
        self.statistic = 0.0

    def check(self, nu: list[float], S: list[float], dt: float) -> np.ndarray | None:
        """Feed one innovation; returns the variance to add to E when a disturbance is detected."""
        a = min(1.0, dt / self.time_constant)
        scale = (2.0 - a) / a
        b = 1.0 - a
        m0, m1, m2 = self.mean
        m0, m1, m2 = b * m0 + a * nu[0], b * m1 + a * nu[1], b * m2 + a * nu[2]
        self.mean = [m0, m1, m2]
        self.statistic = (m0 * m0 / S[0] + m1 * m1 / S[1] + m2 * m2 / S[2]) * scale
        if self.statistic <= self.threshold:
            return None
        inflation = np.array([self.inflation * m * m for m in self.mean])
        self.mean = [0.0, 0.0, 0.0]
        return inflation
