"""The aperiodic component D of each axis: what a heart that is not periodic adds to the series.

A real heart's beat changes from one beat to the next (shape, timing, amplitude): what the
Fourier series of eq. (1)-(3) leaves is smooth from frame to frame and lies near the second
harmonic of the motion's fundamental. D is a damped oscillator there, driven by white noise,

    D'' + 2 beta D' + (beta^2 + Omega^2) D = Omega r(t),   Omega = kappa w_c,                 (1)

beta `aperiodic.damping`, kappa `aperiodic.resonance`. Its impulse response is
exp(-beta t) sin(Omega t) = Im(exp(-beta t) e^(i Omega t)): with the resonance's own phase
psi = sum kappa w_c dt, D = Im(zeta e^(i psi)) where the phasor zeta = p + i q, in the frame
that turns with psi, decays without turning. Each axis block carries p and q as two slots:

    D = p sin(psi) + q cos(psi) = h . [p, q],                                                 (2)
    [p, q]_k+1 = rho [p, q]_k + r_k g_k,   rho = exp(-beta dt),   g_k = [cos(psi_k), -sin(psi_k)],   (3)

so D's measurement row h is one more sine and cosine beside the series', and its transition
is the scalar rho, which does not turn: the prediction of the axis block [P; x^T] is one
elementwise product with

    S = [s s^T; s^T],   s = 1 on every slot but rho on p and q,                               (4)

made once per step size, and the driving variance added along g (the quadrature: a kick
moves D's rate, not D), q_D / sin(theta)^2 g g^T, theta = kappa w_c dt.

Spectrum: a kick r_k in the step from k to k + 1 reaches D_k+m as rho^(m-1) h_k+m . g_k r_k
= rho^(m-1) sin(m theta) r_k, which is sin(theta) times the response of the AR(2)

    D_k+1 = a1 D_k + a2 D_k-1 + u_k,   a1 = 2 rho cos(theta),   a2 = -rho^2,   var u = q_D,    (5)

to u_k = sin(theta) r_k: with the scaling above D is that AR(2) process (the same autocovariance,
the same spectrum q_D / (|1 - rho e^i(omega - theta)|^2 |1 - rho e^i(omega + theta)|^2)),
resonant at kappa times the fundamental at any sample step, zero-mean and stationary, so E
stays the robot's place. p and q start at D's stationary variance

    var D = q_D (1 - a2) / ((1 + a2) ((1 - a2)^2 - a1^2)),                                     (6)

each (then h P h^T is var D at any phase). h seconds on, D's expectation is

    D(t + h) = exp(-beta h) [p sin(psi + kappa w_c h) + q cos(psi + kappa w_c h)],             (7)

the row at the advanced phase times exp(-beta h) (F_ahead's). psi is the resonance's, not the
heartbeat's: the updates of the cardiac phase phi_c (the motion's, the ECG's) leave it, and
D, as they are, and D takes no part in dF/dphi_c.

q_D,j is learned from the innovations' whiteness (Mehra's correlation test as a learning rule):
with e_k = nu_k / sqrt(S_k) an accepted sample's normalized innovation,

    log q_D,j <- log q_D,j + g (dt / tau) clip(e_k e_k-1, -9, 9),                              (8)

g `aperiodic.learning_gain`, tau `aperiodic.time_constant`, q_D within LOW..HIGH x dt. Too
small a q_D leaves consecutive innovations correlated (the model lags the motion), too large
a one makes them alternate (the filter chases the noise).
"""
from __future__ import annotations

import math

import numpy as np

from .layout import E_SLOT

LOW, HIGH = 1e-6, 10.0  # mm2/s: the learned driving variance rate's bounds
CLIP = 9.0  # a lag-one product counts up to 3 standard deviations each
MIN_SINE = 1e-3  # sin(theta) at least this: a resonance that hardly turns in a step
TWO_PI = 2.0 * math.pi


def decay(damping: float, dt: float) -> float:
    """rho of eq. (3): the phasor's decay over one step dt."""
    return math.exp(-damping * dt)


def turn(resonance: float, rate_hz: float, dt: float) -> float:
    """theta of eq. (5): the resonance's turn over one step dt at the cardiac fundamental `rate_hz`."""
    return TWO_PI * resonance * rate_hz * dt


def stationary_variance(q: float, rho: float, theta: float) -> float:
    """Eq. (6): D's stationary variance with driving variance q (eq. 5)."""
    a1, a2 = 2.0 * rho * math.cos(theta), -rho * rho
    return q * (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1))


def kick_scale(theta: float) -> float:
    """1 / sin(theta)^2: the phasor's driving variance along g per unit q_D (eq. 3, 5)."""
    sine = max(abs(math.sin(theta)), MIN_SINE)
    return 1.0 / (sine * sine)


class AperiodicComponent:
    """The phasor (p, q) of D in the axis blocks' slots `slot`, `slot` + 1: its transition
    (eq. 3, 4), its decay ahead (eq. 7) and its learned driving variance q_D (eq. 8).

    Parameters
    ----------
    slot : int
        p's slot in each axis block (q's is the next).
    damping : float
        beta [1/s] of eq. (1).
    resonance : float
        kappa of eq. (1).
    rate : float
        q_D's start, a variance rate [mm2/s] (x dt per step).
    gain, time_constant : float
        g [1] and tau [s] of eq. (8); a gain of 0 keeps q_D at its start.
    """

    def __init__(self, slot: int, damping: float, resonance: float, rate: float, gain: float,
                 time_constant: float) -> None:
        self.slot = slot
        self.damping, self.resonance = damping, resonance
        self.rate = [rate, rate, rate]  # q_D / dt per axis [mm2/s], learned
        self.last = [0.0, 0.0, 0.0]  # the last accepted normalized innovation (x, y, z)
        self.gain, self.time_constant = gain, time_constant
        self.dt = 0.0  # the last prediction's step (0: none yet)
        self.phase = 0.0  # psi of eq. (2) [rad]
        self._scale_dt = 0.0  # the step that `_scale` (eq. 4's S) was made for

    def _make_scale(self, n: int, dt: float) -> None:
        rho = decay(self.damping, dt)
        s = np.ones(n)
        s[self.slot:self.slot + 2] = rho
        self._scale = np.vstack((np.outer(s, s), s))
        self._scale_dt, self._rho = dt, rho

    def predict(self, M: np.ndarray, flat: memoryview, rate_hz: float, dt: float) -> None:
        """Eq. (3) on the axis blocks' [P; x^T] (3, n + 1, n), `flat` its items in order: the
        product with eq. (4)'s S, then the driving variance along g at the step's start, then
        psi's turn at the cardiac fundamental `rate_hz`. At the first prediction p and q take
        D's stationary variance (eq. 6; the step is known from then on). Before the blocks' own
        process noise, which leaves D's slots alone."""
        D, n = self.slot, M.shape[2]
        if dt != self._scale_dt:
            self._make_scale(n, dt)
        theta = TWO_PI * self.resonance * rate_hz * dt
        if self.dt <= 0.0:
            for j in range(3):
                M[j, D, D] = M[j, D + 1, D + 1] = stationary_variance(self.rate[j] * dt, self._rho, theta)
        self.dt = dt
        M *= self._scale
        sine, cosine = math.sin(self.phase), math.cos(self.phase)
        scale = kick_scale(theta) * dt
        gpp, gpq, gqq = scale * cosine * cosine, -scale * cosine * sine, scale * sine * sine
        stride = (n + 1) * n
        pp = D * n + D
        pq, qp, qq = pp + 1, pp + n, pp + n + 1
        for j, q in enumerate(self.rate):
            at = j * stride
            flat[pp + at] += q * gpp
            flat[qq + at] += q * gqq
            cross = q * gpq
            flat[pq + at] += cross
            flat[qp + at] += cross
        self.phase = (self.phase + theta) % TWO_PI

    def row_ahead(self, omega: float, horizon: float) -> tuple[float, float]:
        """D's row (p, q) `horizon` seconds on (eq. 7), `omega` the cardiac fundamental [rad/s]."""
        if horizon <= 0.0:
            return math.sin(self.phase), math.cos(self.phase)
        left, angle = math.exp(-self.damping * horizon), self.phase + self.resonance * omega * horizon
        return left * math.sin(angle), left * math.cos(angle)

    def rows(self, now: np.ndarray, ahead: np.ndarray, omega: float, horizon: float) -> None:
        """Write D's row into the regressor's rows `now` (eq. 2) and `ahead` (eq. 7)."""
        D = self.slot
        now[D], now[D + 1] = math.sin(self.phase), math.cos(self.phase)
        ahead[D], ahead[D + 1] = self.row_ahead(omega, horizon)

    def learn(self, nu: list[float], S: list[float]) -> None:
        """Eq. (8) with an accepted sample's innovation nu and its variance S (x, y, z), dt the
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
        """A slip (unmodelled motion, `disturbance`): what D took of it moves to E, and p and q
        restart at zero, known for the moment (q_D regrows their variance within D's decay
        time), so that the jump is E's, not a resonance's that would decay and leave E to catch
        it up. E + D, its variance and its covariances stay as they were, now all E's."""
        D = self.slot
        x, P = axes.x, axes.P
        h = np.array((math.sin(self.phase), math.cos(self.phase)))
        x[:, E_SLOT] += x[:, D:D + 2] @ h
        P[:, E_SLOT, :] += h @ P[:, D:D + 2, :]
        P[:, :, E_SLOT] += P[:, :, D:D + 2] @ h
        x[:, D:D + 2] = 0.0
        P[:, D:D + 2, :] = 0.0
        P[:, :, D:D + 2] = 0.0
