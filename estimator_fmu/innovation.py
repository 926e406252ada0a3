"""The innovation monitor: unmodelled motion shows as innovations that are no longer white.

Under the model a measurement's innovations nu_j are white with variance S_j. Their
exponential average

    m <- (1 - a) m + a nu,   a = min(1, dt / tau),

then has variance S_j a / (2 - a), so the statistic sum_j m_j^2 (2 - a) / (a S_j) is about
chi-square with as many degrees of freedom as m has components. Beyond its level the
innovations carry a bias that the model does not explain, and m is that bias's size. One
monitor serves every detector of the filter: the slips on the positions and the turns on the
quaternion (`disturbance`), and the rate changes on the readouts (`blocks.FrequencyBlock`).
"""
from __future__ import annotations


class InnovationMonitor:
    """The exponential average `mean` of one measurement's innovations and its statistic.

    Parameters
    ----------
    size : int
        Components of the innovation.
    time_constant : float
        tau, the averaging time [s].
    """

    def __init__(self, size: int, time_constant: float) -> None:
        self.time_constant = time_constant
        self.mean = [0.0] * size
        self._weights = (-1.0, 0.0, 1.0, 0.0)  # dt, a, 1 - a, (2 - a) / a: computed once per step size

    def add(self, nu: list[float], S: list[float], dt: float) -> float:
        """Average the innovation nu (variances S under the model) in over dt [s]; returns the statistic."""
        if dt != self._weights[0]:
            a = min(1.0, dt / self.time_constant)
            self._weights = (dt, a, 1.0 - a, (2.0 - a) / a)
        _, a, b, scale = self._weights
        mean, statistic = self.mean, 0.0
        for j in range(len(mean)):
            m = mean[j] = b * mean[j] + a * nu[j]
            statistic += m * m / S[j]
        return statistic * scale

    def variance_scale(self) -> float:
        """a / (2 - a): the variance of the mean per unit variance of an innovation, at the last step size."""
        return 1.0 / self._weights[3]

    def reset(self) -> None:
        """Forget the average (the bias it showed has been absorbed)."""
        self.mean = [0.0] * len(self.mean)
