"""Detection of unmodelled motion (a slip) from the position innovations, and of the
unmodelled turn that comes with it from the quaternion innovations (TurnDetector).

The positions' innovations feed an innovation monitor (`innovation`): their average m
and its statistic, about chi-square with 3 degrees of freedom. Above the threshold the
motion is declared unmodelled and E's variance is inflated by `inflation * m^2`, so E, not
the Fourier coefficients, absorbs the jump.
"""
from __future__ import annotations

import math

import numpy as np

from .innovation import InnovationMonitor


class DisturbanceDetector:
    """A slip: the positions' innovations, averaged, beyond `threshold` (module docstring).

    Parameters
    ----------
    time_constant : float
        The monitor's averaging time [s].
    threshold : float
        The statistic's level beyond which the motion is unmodelled [1].
    inflation : float
        The factor on m^2 added to E's variance [1].
    """

    def __init__(self, time_constant: float, threshold: float, inflation: float) -> None:
        self.monitor = InnovationMonitor(3, time_constant)
        self.threshold = threshold
        self.inflation = inflation
        self.statistic = 0.0

    def check(self, nu: list[float], S: list[float], dt: float) -> np.ndarray | None:
        """Feed one innovation; returns the variance to add to E when a disturbance is detected."""
        self.statistic = self.monitor.add(nu, S, dt)
        if self.statistic <= self.threshold:
            return None
        inflation = np.array([self.inflation * m * m for m in self.monitor.mean])
        self.monitor.reset()
        return inflation


TURN_LEVEL = 11.34  # chi-square with 3 degrees of freedom, 99 %


class TurnDetector:
    """Unmodelled rotation (a slip turns the robot over the curved surface) from q's innovations.

    q is a random walk with a low process noise (it smooths the tracker's orientation noise),
    so a turn that nothing models leaves it behind, and the positions show a 3 mm slip only
    near its end. The tracker measures q directly, far sooner: the innovation's vector part
    e = vec(q* z) (half the rotation error, body frame) is white with variance S per
    component under the model, and its average m has variance v = S a / (2 - a). Beyond
    TURN_LEVEL v, the excess x = |m|^2 - TURN_LEVEL v is a bias that noise does not explain;
    x^2 / |m|^2 (x weighted by the share of the average that it is) is added to q's variance
    every step it lasts: noise near the level adds next to nothing, a turn adds about its own size.

    Parameters
    ----------
    time_constant : float
        The monitor's averaging time [s].
    """

    def __init__(self, time_constant: float) -> None:
        self.monitor = InnovationMonitor(3, time_constant)

    def check(self, q: list[float], z: list[float], S: float, dt: float) -> float:
        """Feed the state q and the measurement z (q and -z alike) with S, the variance of each
        component of q - z; returns the variance to add to each of q's components (0.0 when
        the innovations are within the model)."""
        qw, qx, qy, qz = q
        zw, zx, zy, zz = z
        w = qw * zw + qx * zx + qy * zy + qz * zz  # the Hamilton product q* z
        x = qw * zx - qx * zw - qy * zz + qz * zy
        y = qw * zy + qx * zz - qy * zw - qz * zx
        v = qw * zz - qx * zy + qy * zx - qz * zw
        k = (1.0 if w >= 0.0 else -1.0) / math.sqrt(w * w + x * x + y * y + v * v)  # renormalized
        statistic = self.monitor.add([k * x, k * y, k * v], [S, S, S], dt)
        if statistic <= TURN_LEVEL:
            return 0.0
        # back to variance units: |m|^2 = statistic v, the excess (statistic - TURN_LEVEL) v
        unit = S * self.monitor.variance_scale()
        excess = (statistic - TURN_LEVEL) * unit
        return excess * excess / (statistic * unit)
