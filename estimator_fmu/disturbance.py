"""Detection of unmodelled motion (a slip) from the position innovations, and of the
unmodelled turn that comes with it from the quaternion innovations (TurnDetector).

Under the model the innovations nu_j are white with variance S_j. Their exponential
average m (time constant tau, weight a = dt / tau) then has variance S a / (2 - a); the
statistic sum_j m_j^2 / var_j is about chi-square with 3 degrees of freedom. Above the
threshold the motion is declared unmodelled and E's variance is inflated by
`inflation * m^2`, so E, not the Fourier coefficients, absorbs the jump.
"""
from __future__ import annotations

import math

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


TURN_LEVEL = 11.34  # chi-square with 3 degrees of freedom, 99 %


class TurnDetector:
    """Unmodelled rotation (a slip turns the robot over the curved surface) from q's innovations.

    q is a random walk with a low process noise (it smooths the tracker's orientation noise),
    so a turn that nothing models leaves it behind, and the positions show a 3 mm slip only
    near its end. The tracker measures q directly, far sooner: the innovation's vector part
    e = vec(q* z) (half the rotation error, body frame) is white with variance S per
    component under the model, and its exponential average m (time constant tau, weight
    a = dt / tau) has variance v = S a / (2 - a). Beyond TURN_LEVEL v, the excess
    x = |m|^2 - TURN_LEVEL v is a bias that noise does not explain; x^2 / |m|^2 (x weighted
    by the share of the average that it is) is added to q's variance every step it lasts:
    noise near the level adds next to nothing, a turn adds about its own size.
    """

    def __init__(self, time_constant: float) -> None:
        self.time_constant = time_constant
        self.mean = [0.0, 0.0, 0.0]
        self._weights = (-1.0, 0.0, 0.0, 0.0)  # dt, a, 1 - a, TURN_LEVEL a / (2 - a): once per dt

    def check(self, q: list[float], z: list[float], S: float, dt: float) -> float:
        """Feed the state q and the measurement z (q and -z alike); returns the variance to add
        to each of q's components (0.0 when the innovations are within the model)."""
        qw, qx, qy, qz = q
        zw, zx, zy, zz = z
        w = qw * zw + qx * zx + qy * zy + qz * zz  # q* z, written out
        x = qw * zx - qx * zw - qy * zz + qz * zy
        y = qw * zy + qx * zz - qy * zw - qz * zx
        v = qw * zz - qx * zy + qy * zx - qz * zw
        if dt != self._weights[0]:
            a = min(1.0, dt / self.time_constant)
            self._weights = (dt, a, 1.0 - a, TURN_LEVEL * a / (2.0 - a))
        _, a, b, level = self._weights
        a = (a if w >= 0.0 else -a) / math.sqrt(w * w + x * x + y * y + v * v)  # and renormalized
        m0, m1, m2 = self.mean
        m0, m1, m2 = b * m0 + a * x, b * m1 + a * y, b * m2 + a * v
        self.mean = [m0, m1, m2]
        energy = m0 * m0 + m1 * m1 + m2 * m2
        excess = energy - level * S
        return excess * excess / energy if excess > 0.0 else 0.0
