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
is the scalar rho, which does not turn; the driving variance goes along g (the quadrature:
a kick moves D's rate, not D), q_D dt g g^T with q_D a variance rate [mm2/s], which keeps
D's variance (eq. 6) the same at any sample step, as eq. (1)'s white noise does. The blocks
hold the phasor in the frame that also decays, y = G [p, q] with G = rho^-m m steps after
the last renormalization: then

    y_k+1 = y_k + G_k+1 r_k g_k,   D = (h / G) . y,                                           (4)

y's transition is the identity (no product with P at all), its kick's variance is G^2 times
the phasor's and its row h / G. When G passes RENORMALIZE, y's rows and columns of [P; x^T]
are divided by G and G restarts at 1 (once in ln(RENORMALIZE) / (beta dt) steps).

Spectrum: with theta = kappa w_c dt, a kick r_k in the step from k to k + 1 reaches D_k+m
as rho^(m-1) h_k+m . g_k r_k = rho^(m-1) sin(m theta) r_k, which is the response of the AR(2)

    D_k+1 = a1 D_k + a2 D_k-1 + u_k,   a1 = 2 rho cos(theta),   a2 = -rho^2,                   (5)

to u_k = sin(theta) r_k: D is that AR(2) process with var u = q_D dt sin(theta)^2 (the same
autocovariance, the same spectrum var u / (|1 - rho e^i(omega - theta)|^2 |1 - rho e^i(omega + theta)|^2)),
resonant at kappa times the fundamental, zero-mean and stationary, so E stays the robot's
place. (The AR(2) with var u = q dt instead has a variance that grows as 1 / dt^2: 16 times
at 100 Hz what it is at 25 Hz, for the same q.) p and q start at D's stationary variance

    var D = (q_D dt / 2) [1 / (1 - rho^2) - Re(e^2i theta / (1 - rho^2 e^2i theta))]  ~ q_D / (4 beta),   (6)

each (then h P h^T is var D at any phase). h seconds on, D's expectation is

    D(t + h) = exp(-beta h) [p sin(psi + kappa w_c h) + q cos(psi + kappa w_c h)],             (7)

the row at the advanced phase times exp(-beta h) (F_ahead's). psi is the resonance's, not the
heartbeat's: the updates of the cardiac phase phi_c (the motion's, the ECG's) leave it, and
D, as they are, and D takes no part in dF/dphi_c.

q_D,j is learned from the innovations' whiteness (Mehra's correlation test as a learning rule):
with e_k = nu_k / sqrt(S_k) an accepted sample's normalized innovation,

    log q_D,j <- log q_D,j + g (dt / tau) (clip(e_k e_k-1, -9, 9) - c0),                       (8)

g `aperiodic.learning_gain`, tau `aperiodic.time_constant`, q_D within LOW..HIGH. Too small a
q_D leaves consecutive innovations correlated (the model lags the motion), too large a one
makes them alternate (the filter chases the noise). On a periodic heart the series leaves
white innovations whatever q_D (at 100 Hz with a magnetic tracker's 0.5-2.5 mm noise D's
share of them is small): the floor c0 = CORRELATION_FLOOR makes white innovations shrink
q_D, so that D grows only where the innovations stay correlated (a heart that is not
periodic) and on a periodic heart fades instead of following the tracker noise.
"""
from __future__ import annotations

import math

import numpy as np

from .layout import E_SLOT

LOW, HIGH = 1e-6, 10.0  # mm2/s: the learned driving variance rate's bounds
CORRELATION_FLOOR = 0.1  # q_D grows only while consecutive normalized innovations correlate above this
CLIP = 9.0  # a lag-one product counts up to 3 standard deviations each
RENORMALIZE = 100.0  # eq. (4)'s G at most this before y goes back to the phasor itself
TWO_PI = 2.0 * math.pi


def decay(damping: float, dt: float) -> float:
    """rho of eq. (3): the phasor's decay over one step dt."""
    return math.exp(-damping * dt)


def turn(resonance: float, rate_hz: float, dt: float) -> float:
    """theta of eq. (5): the resonance's turn over one step dt at the cardiac fundamental `rate_hz`."""
    return TWO_PI * resonance * rate_hz * dt


def stationary_variance(q: float, rho: float, theta: float) -> float:
    """Eq. (6): D's stationary variance with a kick of variance q (q_D dt) per step along g (eq. 3)."""
    ring = complex(math.cos(2.0 * theta), math.sin(2.0 * theta))
    return 0.5 * q * (1.0 / (1.0 - rho * rho) - (ring / (1.0 - rho * rho * ring)).real)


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
        self.growth = 1.0  # G of eq. (4)
        self._step = (0.0, 1.0, ())  # `_new_step`'s, made for the last step size
        self._rows = (None, None, 0.0, 1.0, None, None)  # `rows`' views of the regressor and exp(-beta h)
        self._row = (0.0, 1.0)  # (sin psi, cos psi) of the last `rows`: h at the next step's start

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_rows"] = (None, None, 0.0, 1.0, None, None)  # views of the regressor's rows: made anew
        return state

    def predict(self, M: np.ndarray, flat: memoryview, rate_hz: float, dt: float) -> None:
        """Eq. (4) on the axis blocks' [P; x^T] (3, n + 1, n), `flat` its items in order: the
        driving variance along g at the step's start, then psi's turn at the cardiac fundamental
        `rate_hz`. At the first prediction p and q take D's stationary variance (eq. 6; the step
        is known from then on). Before the blocks' own process noise, which leaves D's slots alone."""
        if dt != self._step[0]:
            self._new_step(M.shape[2], dt)
        _, growth, (i0, i1, i2, i3, i4, i5, i6, i7, i8) = self._step
        theta = TWO_PI * self.resonance * rate_hz * dt
        if self.dt <= 0.0:
            self._start(M, dt, theta)
        self.dt = dt
        if self.growth > RENORMALIZE:
            self.renormalize(M)
        G = self.growth = self.growth * growth
        sine, cosine = self._row
        kick = G * G * dt
        gpp, gpq, gqq = kick * cosine * cosine, -kick * cosine * sine, kick * sine * sine
        q0, q1, q2 = self.rate
        flat[i0] += q0 * gpp
        flat[i0 + 1] = flat[i1] = flat[i0 + 1] + q0 * gpq
        flat[i2] += q0 * gqq
        flat[i3] += q1 * gpp
        flat[i3 + 1] = flat[i4] = flat[i3 + 1] + q1 * gpq
        flat[i5] += q1 * gqq
        flat[i6] += q2 * gpp
        flat[i6 + 1] = flat[i7] = flat[i6 + 1] + q2 * gpq
        flat[i8] += q2 * gqq
        phase = self.phase + theta
        self.phase = phase - TWO_PI if phase >= TWO_PI else phase

    def _new_step(self, n: int, dt: float) -> None:
        """What `predict` takes from the step size: (dt, 1 / rho, the items of p's and q's
        variances in `flat`)."""
        D, stride = self.slot, (n + 1) * n
        items = []
        for j in range(3):
            pp = j * stride + D * n + D
            items += [pp, pp + n, pp + n + 1]  # pp, qp (pq = pp + 1), qq
        self._step = (dt, 1.0 / decay(self.damping, dt), tuple(items))

    def _start(self, M: np.ndarray, dt: float, theta: float) -> None:
        D, rho = self.slot, decay(self.damping, dt)
        for j in range(3):
            M[j, D, D] = M[j, D + 1, D + 1] = stationary_variance(self.rate[j] * dt, rho, theta)

    def renormalize(self, M: np.ndarray) -> None:
        """y of eq. (4) back to the phasor itself: its rows and columns of [P; x^T] over G, G = 1."""
        D, n = self.slot, M.shape[2]
        inverse = 1.0 / self.growth
        M[:, :, D:D + 2] *= inverse
        M[:, D:D + 2, :n] *= inverse
        self.growth = 1.0

    def physical(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the blocks' x (3, n) and P (3, n, n) with the phasor itself in D's slots (eq. 4's y / G)."""
        D, inverse = self.slot, 1.0 / self.growth
        x, P = x.copy(), P.copy()
        x[:, D:D + 2] *= inverse
        P[:, :, D:D + 2] *= inverse
        P[:, D:D + 2, :] *= inverse
        return x, P

    def row_ahead(self, omega: float, horizon: float) -> tuple[float, float]:
        """y's row `horizon` seconds on (eq. 4, 7), `omega` the cardiac fundamental [rad/s]."""
        left, angle = math.exp(-self.damping * horizon) / self.growth, self.phase + self.resonance * omega * horizon
        return left * math.sin(angle), left * math.cos(angle)

    def rows(self, now: np.ndarray, ahead: np.ndarray, omega: float, horizon: float) -> None:
        """Write y's row into the regressor's rows `now` (eq. 2, 4) and `ahead` (eq. 7), each (n,)
        and contiguous, the same arrays from one call to the next but after a restored state."""
        if now is not self._rows[0] or horizon != self._rows[2]:
            self._rows = (now, memoryview(now).cast("B").cast("d"), horizon, math.exp(-self.damping * horizon),
                          ahead, memoryview(ahead).cast("B").cast("d"))
        _, now_items, _, left, _, ahead_items = self._rows
        phase, inverse, D = self.phase, 1.0 / self.growth, self.slot
        sine, cosine = self._row = math.sin(phase), math.cos(phase)
        now_items[D], now_items[D + 1] = inverse * sine, inverse * cosine
        angle = phase + self.resonance * omega * horizon
        left *= inverse
        ahead_items[D], ahead_items[D + 1] = left * math.sin(angle), left * math.cos(angle)

    def learn(self, nu: list[float], S: list[float]) -> None:
        """Eq. (8) with an accepted sample's innovation nu and its variance S (x, y, z), dt the
        last prediction's (none before the first)."""
        e0, e1, e2 = nu[0] / math.sqrt(S[0]), nu[1] / math.sqrt(S[1]), nu[2] / math.sqrt(S[2])
        l0, l1, l2 = self.last
        self.last = [e0, e1, e2]
        step = self.gain * self.dt / self.time_constant
        p0, p1, p2 = e0 * l0 - CORRELATION_FLOOR, e1 * l1 - CORRELATION_FLOOR, e2 * l2 - CORRELATION_FLOOR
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
        self.renormalize(axes.M)
        D = self.slot
        x, P = axes.x, axes.P
        h = np.array((math.sin(self.phase), math.cos(self.phase)))
        x[:, E_SLOT] += x[:, D:D + 2] @ h
        P[:, E_SLOT, :] += h @ P[:, D:D + 2, :]
        P[:, :, E_SLOT] += P[:, :, D:D + 2] @ h
        P[:, E_SLOT, :] = P[:, :, E_SLOT]  # T P T^T is symmetric: the row as the column, to the last bit
        x[:, D:D + 2] = 0.0
        P[:, D:D + 2, :] = 0.0
        P[:, :, D:D + 2] = 0.0
