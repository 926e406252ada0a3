"""The aperiodic component D of each axis: what a heart that is not periodic adds to the series.

A real heart's beat changes from one beat to the next (shape, timing, amplitude): what the
Fourier series of eq. (1)-(3) leaves is smooth from frame to frame and lies near the second
harmonic of the motion's fundamental. Each axis block carries it as two more slots, D and
D_prev, with the measurement row 1 on D (F = E + R + C + D) and the AR(2) transition

    [D, D_prev]_k+1 = T [D, D_prev]_k + [u_k, 0],   T = [[a1, a2], [1, 0]],   u_k ~ N(0, q_D,j)   (1)
    a1 = 2 rho cos(theta),  a2 = -rho^2,  rho = exp(-beta dt),  theta = 2 pi kappa f_c dt

with f_c the cardiac fundamental (w_c / 2 pi), beta `aperiodic.damping` and kappa
`aperiodic.resonance`: a damped resonance at kappa times the fundamental, the same at any
sample step. D is zero-mean and stationary, so E stays the robot's place. It starts at its
stationary variance

    var D = q (1 - a2) / ((1 + a2) ((1 - a2)^2 - a1^2)).                                       (2)

m steps on (any real m >= 0), the first row of T^m is

    rho^m [sin((m + 1) theta), -rho sin(m theta)] / sin(theta),                                (3)

which carries D over `prediction.horizon` in F_ahead's row.

q_D,j is learned from the innovations' whiteness (Mehra's correlation test as a learning rule):
with e_k = nu_k / sqrt(S_k) an accepted sample's normalized innovation,

    log q_D,j <- log q_D,j + g (dt / tau) clip(e_k e_k-1, -9, 9),                              (4)

g `aperiodic.learning_gain`, tau `aperiodic.time_constant`, q_D within LOW..HIGH x dt. Too
small a q_D leaves consecutive innovations correlated (the model lags the motion), too large
a one makes them alternate (the filter chases the noise).
"""
from __future__ import annotations

import math

import numpy as np

from .layout import E_SLOT

TWO_PI = 2.0 * math.pi
LOW, HIGH = 1e-6, 10.0  # mm2/s: the learned driving variance rate's bounds
CLIP = 9.0  # a lag-one product counts up to 3 standard deviations each
MIN_SINE = 1e-9  # below this sin(theta), eq. (3) takes its limit theta -> 0


def coefficients(damping: float, resonance: float, rate_hz: float, dt: float) -> tuple[float, float, float, float]:
    """(a1, a2, rho, theta) of eq. (1) at the cardiac fundamental `rate_hz` and step dt."""
    rho = math.exp(-damping * dt)
    theta = TWO_PI * resonance * rate_hz * dt
    return 2.0 * rho * math.cos(theta), -rho * rho, rho, theta


def stationary_variance(q: float, a1: float, a2: float) -> float:
    """Eq. (2): the stationary variance of x_k = a1 x_k-1 + a2 x_k-2 + u, var u = q."""
    return q * (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1))


def ahead_row(rho: float, theta: float, steps: float) -> tuple[float, float]:
    """Eq. (3): D `steps` steps on is t0 D + t1 D_prev."""
    sine = math.sin(theta)
    if abs(sine) < MIN_SINE:
        return rho ** steps * (steps + 1.0), -rho ** (steps + 1.0) * steps
    scale = rho ** steps / sine
    return scale * math.sin((steps + 1.0) * theta), -scale * rho * math.sin(steps * theta)


class AperiodicComponent:
    """D and D_prev in the axis blocks' slots `slot`, `slot` + 1: their transition (eq. 1), their
    row ahead (eq. 3) and their learned driving variance q_D (eq. 4).

    Parameters
    ----------
    slot : int
        D's slot in each axis block (D_prev's is the next).
    damping, resonance : float
        beta [1/s] and kappa [1] of eq. (1).
    rate : float
        q_D's start, a variance rate [mm2/s] (x dt per step).
    gain, time_constant : float
        g [1] and tau [s] of eq. (4); a gain of 0 keeps q_D at its start.
    """

    def __init__(self, slot: int, damping: float, resonance: float, rate: float, gain: float,
                 time_constant: float) -> None:
        self.slot = slot
        self.damping, self.resonance = damping, resonance
        self.rate = [rate, rate, rate]  # q_D / dt per axis [mm2/s], learned
        self.last = [0.0, 0.0, 0.0]  # the last accepted normalized innovation (x, y, z)
        self.gain, self.time_constant = gain, time_constant
        self.dt = 0.0
        self.pole = (1.0, 0.0)  # (rho, theta) of the last transition
        self.T = np.array(((1.0, 0.0), (1.0, 0.0)))  # eq. (1)'s T, its first row written each step
        self.T_transposed = np.array(((1.0, 1.0), (0.0, 0.0)))
        self._views()

    def _views(self) -> None:
        # T's items written without numpy calls: a prediction in a few calls
        self._T = memoryview(self.T).cast("B").cast("d")
        self._T_transposed = memoryview(self.T_transposed).cast("B").cast("d")

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_T"], state["_T_transposed"]  # views of T: rebuilt on the restored one
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()

    def predict(self, M: np.ndarray, flat: memoryview, rate_hz: float, dt: float) -> None:
        """Eq. (1) on the axis blocks' [P; x^T] (3, n + 1, n), `flat` its items in order: T on
        D's rows of P, then on D's columns of [P; x^T] (the state's pair with them); then q_D on
        D's variance. At the first prediction D and D_prev take their stationary variance
        (eq. 2; the step is known from then on). Before the blocks' own process noise, which
        leaves D's slots alone."""
        a1, a2, rho, theta = coefficients(self.damping, self.resonance, rate_hz, dt)
        D, n = self.slot, M.shape[2]
        if self.dt <= 0.0:
            for j in range(3):
                variance = stationary_variance(self.rate[j] * dt, a1, a2)
                M[j, D, D] = M[j, D + 1, D + 1] = variance
        self.dt, self.pole = dt, (rho, theta)
        self._T[0], self._T[1] = a1, a2
        self._T_transposed[0], self._T_transposed[2] = a1, a2
        rows = M[:, D:D + 2, :]
        np.matmul(self.T, rows, out=rows)  # in and out overlap: numpy buffers the operands
        columns = M[:, :, D:D + 2]
        np.matmul(columns, self.T_transposed, out=columns)
        q0, q1, q2 = self.rate
        stride = (n + 1) * n
        first = D * n + D
        flat[first] += q0 * dt
        flat[first + stride] += q1 * dt
        flat[first + 2 * stride] += q2 * dt

    def row_ahead(self, horizon: float) -> tuple[float, float]:
        """D's and D_prev's regressor `horizon` seconds after the last prediction (eq. 3)."""
        if horizon <= 0.0 or self.dt <= 0.0:
            return 1.0, 0.0
        rho, theta = self.pole
        return ahead_row(rho, theta, horizon / self.dt)

    def learn(self, nu: list[float], S: list[float]) -> None:
        """Eq. (4) with an accepted sample's innovation nu and its variance S (x, y, z), dt the
        last prediction's (none before the first)."""
        e0, e1, e2 = nu[0] / math.sqrt(S[0]), nu[1] / math.sqrt(S[1]), nu[2] / math.sqrt(S[2])
        l0, l1, l2 = self.last
        self.last = [e0, e1, e2]
        step = self.gain * self.dt / self.time_constant
        p0, p1, p2 = e0 * l0, e1 * l1, e2 * l2
        p0 = CLIP if p0 > CLIP else (-CLIP if p0 < -CLIP else p0)
        p1 = CLIP if p1 > CLIP else (-CLIP if p1 < -CLIP else p1)
        p2 = CLIP if p2 > CLIP else (-CLIP if p2 < -CLIP else p2)
        r0, r1, r2 = self.rate
        r0, r1, r2 = r0 * math.exp(step * p0), r1 * math.exp(step * p1), r2 * math.exp(step * p2)
        self.rate = [LOW if r0 < LOW else (HIGH if r0 > HIGH else r0), LOW if r1 < LOW else (HIGH if r1 > HIGH else r1),
                     LOW if r2 < LOW else (HIGH if r2 > HIGH else r2)]

    def yield_to_position(self, axes) -> None:
        """A slip (unmodelled motion, `disturbance`): what D took of it moves to E, and D and
        D_prev restart at zero, known for the moment (their rows and columns of P zero; q_D
        regrows their variance within D's decay time), so that the jump is E's, not a
        resonance's that would decay and leave E to catch it up."""
        D = self.slot
        x, P = axes.x, axes.P
        x[:, E_SLOT] += x[:, D]
        x[:, D:D + 2] = 0.0
        P[:, D:D + 2, :] = 0.0
        P[:, :, D:D + 2] = 0.0
