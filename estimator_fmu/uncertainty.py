"""What the estimator knows of its own error: the standard deviations of its outputs.

From the filter's covariance (block-diagonal, ekf), at the phases of the last prediction:

    var E_j       = P_j[E, E] - P_a,j / 2 + s_D^2                              (1)
    var F_j       = H P_j H^T + g_cj^2 P_phi,c + U_j                           (2)
    var F_ahead_j = V_j + U_j + G_j,   G_j = W_j - r_j shrunk (eq. 7),
          V_j     = H P_j H^T + g_cj(h)^2 P_phi,c(h),
                    P_phi(h) = P_phi + 2 h P_phi,w + h^2 P_w                   (3)

with H the regressor row (eq. 1-3), g_c = dF/dphi_c and g_c(h) the same at the phase F_ahead
predicts, one horizon on (rows the filter evaluates with every prediction: the phase error
carried over the horizon moves F_ahead as fast as the heart moves there), P_a the share of
E's variance that its random walk put there (`WalkShare`, eq. 9), the heart's phase variance and its covariance with the frequency
(`blocks.FrequencyBlock`), or while the ECG times the heart the beat clock's phase variance,
(2 pi psi sigma)^2 for a beat psi of the way through whose length has the relative spread sigma,
and one horizon on (2 pi (psi + h f) sigma)^2 (estimator_fmu.beat_clock).
H P H^T is the position innovation's, S - r, which the filter computes anyway (evaluated
only in a step without one). F_ahead takes it too: a harmonic's two coefficients are about
equally uncertain once learned, so the row one horizon on, A, gives about the same A P A^T;
what differs, the phase carried over the horizon, is in g_c(h)^2 P_phi(h). Respiration's phase is its
coefficients' (the positions time the heart alone), and g_r^2 h^2 P_w,r is below 1e-4 mm2.

U_j is the model error, learned online (`ModelError`): a heart that is not the filter's
model (content beyond the harmonics, per-axis offsets, beat-to-beat variability) leaves an
error in F that varies slowly against the tracker's white noise. Then consecutive position
innovations nu_k = e_k + v_k share it: E[nu_k nu_(k-1)] = E[e_k e_(k-1)] - K_F r, which is
zero under the model and, beyond it, the variance of the error the model does not know of.
Averaged, it is noisy: its sampling variance, were U zero, is a / (2 - a) S_j^2 for white
innovations (a the average's weight a step, consecutive products uncorrelated), and U_j counts
by its positive-part James-Stein estimate (`shrunk`),

    U = u - s / u where u^2 > s, else 0,    s = a / (2 - a) S^2                          (7)

(u the average): a model error within its own noise counts little, a large one nearly whole,
so that on a heart the model fits U does not hold the positive half of its noise. G_j is
W_j - r_j by eq. (7) too, with s = 2 a / (2 - a) (E d^2)^2, E d^2 = V_j + W_j (d Gaussian).
s_D (`uncertainty.drift`) is the heart's slow drift, which the positions cannot tell from E
(the drift moves the whole heart, E with it): no innovation shows it, so it is a prior.

The model error grows over the horizon: a heart that is not the model's drifts away from what
the filter has learned of it, by a share the lag-one products (U, one step) cannot see.
F_ahead's misses of the positions it predicted show it (`AheadError`): a position y_k is
compared with the F_ahead written one horizon (L = h / dt steps) before, d_j = y_j - F_ahead_j,
whose mean square beyond the covariance's share is

    W_j = < d_j^2 - V_j >  (the exponential average over PREDICTIVE_TIME)                 (5)
        = var(F_ahead_j's error beyond V_j) + r_j,

r_j the tracker's noise. W_j - r_j, with r_j the noise the filter learns (ekf.learn_position_noise,
which holds the one-step model error too), is then the model error's growth over the horizon,
G_j in eq. (3). The F_ahead_predictive_std output is the spread of the tracker position one horizon
on about F_ahead, the quantity a recorded frame is compared with:

    var(y(t + h) - F_ahead_j) = V_j + max(0, W_j).                                       (6)

F_ahead_std is the true position's (eq. 3), without the tracker's noise. W is averaged over
about a heartbeat: the misses' level changes from beat to beat.

While converging the E output holds the first tracker position (estimator.Estimator): its
variance is then the filter's prior of that position's distance from E, init.position_std^2.

The phases (eq. 9-10): a cycle fraction psi = (phi + theta) / 2 pi, theta the angle of the
fundamental (s, c) on the phase axis, has

    var psi = (P_phi + p_clock + (c^2 P_ss - 2 s c P_sc + s^2 P_cc) / (s^2 + c^2)^2) / (2 pi)^2,   (4)

and while the beat clock gives the cardiac phase, its own (estimator_fmu.beat_clock); a
phase is never less known than one drawn at random (var psi <= 1/12, `phase_std`). The
rates: sqrt(P_w) / 2 pi, or the clock's beat's rate times its length's relative spread.
"""
from __future__ import annotations

import math
import operator
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from .layout import E_SLOT, EDOT_SLOT

if TYPE_CHECKING:
    from .aperiodic import AperiodicComponent

TWO_PI = 2.0 * math.pi
MODEL_ERROR_TIME = 5.0  # s: the averaging time of the innovations' lag-one products
PREDICTIVE_TIME = 1.0  # s: of F_ahead's squared misses, about a heartbeat (their level changes beat to beat)
UNIFORM_PHASE = TWO_PI * TWO_PI / 12.0  # rad2: the variance of a phase drawn at random over a turn
UNIFORM_STD = math.sqrt(1.0 / 12.0)  # the same as a standard deviation [fraction of a cycle]
PRODUCT_CLIP = 9.0      # a product counts up to 9 times the innovations' variance (3 sigma each)


class ModelError:
    """U_j of eq. (2)-(3): the exponential average (MODEL_ERROR_TIME) of the products of
    consecutive accepted position innovations, per axis, each clipped to PRODUCT_CLIP S_j so
    that an outlier or a slip moves it by a bounded amount; negative averages count as zero.
    A step without an accepted position breaks the pairs (`skip`). The beat clock's phase
    error, which the samples of a beat share, shows in it too: the filter takes it as white
    (it widens S), and U_j then holds it as the error it is."""

    def __init__(self) -> None:
        self.mean = [0.0, 0.0, 0.0]
        self.last: list[float] | None = None  # the last accepted innovation, while the next may pair with it
        self._weight = (0.0, 0.0)  # (dt, its averaging weight): computed once per step size
        self.sampling = 0.0  # a / (2 - a) of that weight: eq. (7)

    def pace(self, dt: float) -> None:
        """The averaging weight of a step of dt, and its sampling factor (eq. 7): computed when
        the step size changes, and at a loaded state's first step, whatever that step takes."""
        if dt != self._weight[0]:
            a = min(1.0, dt / MODEL_ERROR_TIME)
            self._weight = (dt, a)
            self.sampling = a / (2.0 - a)

    def add(self, nu: list[float], S: list[float], dt: float) -> None:
        """An accepted innovation nu (x, y, z) of variances S, `dt` after the last step."""
        step, a = self._weight
        if dt != step:  # where the caller has not paced this step
            self.pace(dt)
            a = self._weight[1]
        last, self.last = self.last, nu
        if last is None:
            return
        (n0, n1, n2), (l0, l1, l2), (s0, s1, s2) = nu, last, S
        m0, m1, m2 = n0 * l0, n1 * l1, n2 * l2
        s0, s1, s2 = PRODUCT_CLIP * s0, PRODUCT_CLIP * s1, PRODUCT_CLIP * s2
        m0 = s0 if m0 > s0 else (-s0 if m0 < -s0 else m0)
        m1 = s1 if m1 > s1 else (-s1 if m1 < -s1 else m1)
        m2 = s2 if m2 > s2 else (-s2 if m2 < -s2 else m2)
        u0, u1, u2 = self.mean
        self.mean = [u0 + a * (m0 - u0), u1 + a * (m1 - u1), u2 + a * (m2 - u2)]

    def skip(self) -> None:
        self.last = None

    def variances(self) -> list[float]:
        u0, u1, u2 = self.mean
        return [u0 if u0 > 0.0 else 0.0, u1 if u1 > 0.0 else 0.0, u2 if u2 > 0.0 else 0.0]


MAX_MISS = 1e12  # [mm2] beyond any squared miss of F_ahead: W beyond it is no learning


class AheadError:
    """W of eq. (5)-(6): the mean square of F_ahead's misses of the tracker positions it
    predicted, beyond its variance from the covariance alone.

    Each write keeps F_ahead and that variance, V (x, y, z), for `lag` + 1 steps (the horizon in
    steps, at least one); an accepted position y at t is then compared with the F_ahead written
    lag steps earlier, the one that predicted it, d = y - F_ahead, and W is the exponential
    average (PREDICTIVE_TIME) of d^2 - V per axis. A restarted filter's predictions start
    afresh (`clear`); negative averages count as zero where W is used. (A deque of tuples costs
    fewer instructions a step than a ring of floats written item by item.)"""

    def __init__(self) -> None:
        self.predictive = [0.0, 0.0, 0.0]  # W (x, y, z) [mm2]
        self.written: deque = deque(maxlen=2)  # (F_ahead x, y, z, V x, y, z) of the last lag + 1 writes
        self.lag = 1
        self.paced = (0.0, 0.0)  # (horizon, dt) of `lag` and `weight`
        self.weight = 0.0  # of a step in the average
        self.sampling = 0.0  # W's sampling variance per (E d^2)^2: eq. (7)

    def pace(self, horizon: float, dt: float) -> None:
        """The lag, in steps, of a horizon at this step size (at least one step), and a step's
        weight in the average: computed when either changes, as `ModelError.pace`."""
        if (horizon, dt) == self.paced:
            return
        self.paced = (horizon, dt)
        self.lag = max(1, round(horizon / dt)) if dt > 0.0 else 1
        self.written = deque(self.written, maxlen=self.lag + 1)
        self.weight = a = min(1.0, dt / PREDICTIVE_TIME)
        self.sampling = 2.0 * a / (2.0 - a)  # eq. (7), with var d^2 = 2 (E d^2)^2

    def write(self, entry: tuple[float, float, float, float, float, float]) -> None:
        self.written.append(entry)

    def rows(self) -> list[list[float]]:
        """The writes held, oldest first."""
        return [list(entry) for entry in self.written]

    def add(self, position: list[float], dt: float, horizon: float) -> None:
        """An accepted tracker position (x, y, z), `dt` after the last step; F_ahead's `horizon`."""
        self.pace(horizon, dt)  # where the caller has not paced this step
        written = self.written
        if len(written) <= self.lag:
            return
        a0, a1, a2, v0, v1, v2 = written[0]
        y0, y1, y2 = position
        d0, d1, d2 = y0 - a0, y1 - a1, y2 - a2
        a = self.weight
        w0, w1, w2 = self.predictive
        w0, w1, w2 = w0 + a * (d0 * d0 - v0 - w0), w1 + a * (d1 * d1 - v1 - w1), w2 + a * (d2 * d2 - v2 - w2)
        if abs(w0) + abs(w1) + abs(w2) < MAX_MISS:  # else a write no filter made (an overflow): not learned
            self.predictive = [w0, w1, w2]

    def clear(self) -> None:
        self.written.clear()


def shrunk(v0: float, v1: float, v2: float, s0: float, s1: float, s2: float) -> tuple[float, float, float]:
    """The positive-part James-Stein estimates (eq. 7) of three variances v (x, y, z) from
    averages whose sampling variances, were the true variance zero, are s: v - s / v where
    v^2 > s, else zero."""
    return (v0 - s0 / v0 if v0 > 0.0 and v0 * v0 > s0 else 0.0, v1 - s1 / v1 if v1 > 0.0 and v1 * v1 > s1 else 0.0,
            v2 - s2 / v2 if v2 > 0.0 and v2 * v2 > s2 else 0.0)


def projected(P: np.ndarray, H: np.ndarray) -> list[float]:
    """H P_j H^T of each axis block (3, n, n) for the row H (n,), in two numpy calls."""
    return np.vecdot(np.matvec(P, H), H).tolist()


def picks(layout, respiration_axis: int, cardiac_axis: int) -> operator.itemgetter:
    """Reads, from the axis blocks' [P; x^T] matrix M (3, n + 1, n) as its flat items
    (`AxisBlocks.flat`), P_j[E, E] (x, y, z), then for each cycle, respiration first, its
    fundamental's P_ss, P_sc, P_cc and (s, c) on its phase axis (eq. 1, 4), then E and Edot
    (x, y, z each) of the state: nineteen floats, every item of M that the outputs take."""
    n = layout.block_size
    s = layout.slices()
    entries = [(axis, E_SLOT, E_SLOT) for axis in (0, 1, 2)]
    for axis, (sine, cosine) in ((respiration_axis, (s["a"].start, s["b"].start)),
                                 (cardiac_axis, (s["c"].start, s["d"].start))):
        entries += [(axis, sine, sine), (axis, sine, cosine), (axis, cosine, cosine), (axis, n, sine), (axis, n, cosine)]
    entries += [(axis, n, slot) for slot in (E_SLOT, EDOT_SLOT) for axis in (0, 1, 2)]
    return operator.itemgetter(*((axis * (n + 1) + row) * n + column for axis, row, column in entries))


def phase_std(p_ss: float, p_sc: float, p_cc: float, sine: float, cosine: float, phase_variance: float) -> float:
    """The standard deviation [fraction of a cycle] of a cycle fraction (eq. 4): the fundamental's
    angle from its covariance plus the phase state's variance [rad2], at most a random phase's.
    A fundamental of no amplitude says nothing of the phase."""
    norm = sine * sine + cosine * cosine
    if norm <= 0.0:
        return UNIFORM_STD
    variance = (cosine * cosine * p_ss - 2.0 * sine * cosine * p_sc + sine * sine * p_cc) / (norm * norm) + phase_variance
    return math.sqrt(variance) / TWO_PI if variance < UNIFORM_PHASE else UNIFORM_STD


COASTED = tuple(f"{q}_std.{a}" for q in ("F", "F_ahead", "F_ahead_predictive", "E") for a in "xyz")  # `Coasting`'s


class Coasting:
    """The position deviations while the filter coasts (no valid tracker position), eq. (8).

    Without positions H P H^T still swings with the phase at which H is evaluated, while what
    is known of the heart only decays: each deviation q of COASTED is held at its variance at
    the first step coasted, t0, and grows by its covariance's growth since,

        var q(t) = var q(t0) + A_j(t) - A_j(t0),    A_j = P_j[E, E] + 1/2 sum_k P_j[k, k],   (8)

    A_j being H P_j H^T averaged over the phases (each harmonic slot k's sine or cosine squares
    to 1/2 on average, and the cross terms average out), and E's by P_j[E, E]'s own growth.
    The prediction adds the process noise to P at every step, so each deviation grows at every
    step. `start` holds the variances, A, P[E, E] and D's share at t0 while coasting (None otherwise)."""

    def __init__(self) -> None:
        self.start: list[float] | None = None

    def apply(self, outputs: dict, P: np.ndarray, coasting: bool, aperiodic: AperiodicComponent | None = None) -> None:
        """Replace COASTED in `outputs` by eq. (8) while `coasting`; P: the axis blocks (3, n, n);
        `aperiodic`: the blocks' aperiodic component (estimator_fmu.aperiodic), if any, whose
        phasor's slots hold it times its growth G: its share of A is (P_pp + P_qq) / (2 G^2)."""
        if not coasting:
            self.start = None
            return
        d = np.diagonal(P, axis1=1, axis2=2)
        E = d[:, E_SLOT].tolist()
        if aperiodic is None:
            A, D_share = (0.5 * (d.sum(axis=1) + d[:, E_SLOT] - d[:, EDOT_SLOT])).tolist(), [0.0, 0.0, 0.0]
        else:
            D, G = aperiodic.slot, aperiodic.growth
            A = (0.5 * (d[:, :D].sum(axis=1) + d[:, E_SLOT] - d[:, EDOT_SLOT])).tolist()
            D_share = (0.5 * d[:, D:D + 2].sum(axis=1) / (G * G)).tolist()
        if self.start is None:
            self.start = [outputs[name] ** 2 for name in COASTED] + A + E + D_share
            return
        # D's variance tends to its stationary one, from below or, where its driving variance was
        # learned down since, from above: it counts where it grows
        start = self.start
        grown = [a - a0 + (v - v0 if v > v0 else 0.0) for a, a0, v, v0 in zip(A, start[12:15], D_share, start[18:21])]
        grown = grown * 3 + [e - e0 for e, e0 in zip(E, start[15:18])]
        for i, name in enumerate(COASTED):
            outputs[name] = math.sqrt(start[i] + grown[i])


class WalkShare:
    """P_a of eq. (9): the share of P_j[E, E] that E's random walk (`process.position`) put there.

    E's variance is the sum of what the tracker's noise leaves of it and what the walk adds
    since. An update takes P[E, E] from P- to P+ = (1 - K) P- (E's own gain K), and the walk's
    share, as the Joseph form takes any share of the prior, by (1 - K)^2; each prediction adds
    the walk's variance q_E of a step. From P[E, E] of consecutive outputs, e_(k-1) = P-_k and
    e_k = P+_k + q_E,

        P_a,k = f_k^2 P_a,(k-1) + q_E,    f_k = min(1, (e_k - q_E) / e_(k-1)),                (9)

    (f = 1 without an update; a widening, the disturbance detector's, is no walk). Whether E
    walks at that rate, or stands still, no innovation within E's time constant (1 / K steps,
    about 14 s at the defaults) can tell: the walk counts at its expected share for a rate
    uniform between none and q_E, P_a / 2,

        var E_j = P_j[E, E] - P_a,j / 2 + s_D^2.

    `share` holds P_a and e of the last output (x, y, z each); a restarted filter's covariance
    starts afresh, and its share with it (`clear`)."""

    def __init__(self) -> None:
        self.share = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # P_a (x, y, z) [mm2], then e of the last output
        self._walk = (-1.0, 0.0)  # (dt, q_E): computed once per step size (the same on every axis)

    def step(self, e0: float, e1: float, e2: float, ekf) -> tuple[float, float, float]:
        """P_a after this output's P[E, E] (e0, e1, e2), of the filter `ekf` (eq. 9)."""
        dt, q = self._walk
        if dt != ekf._process_dt:  # the still step's process noise, cached by the filter per step size
            dt = ekf._process_dt  # negative before the filter's first prediction: no walk yet
            q = float(ekf.process_terms(dt, 0.0, False).axes[0, E_SLOT]) if dt > 0.0 else 0.0
            self._walk = (dt, q)
        a0, a1, a2, p0, p1, p2 = self.share
        d0, d1, d2 = e0 - q, e1 - q, e2 - q  # P+ (at least zero, so that d < p has p > 0)
        if d0 < p0:
            f = d0 / p0
            a0 *= f * f
        if d1 < p1:
            f = d1 / p1
            a1 *= f * f
        if d2 < p2:
            f = d2 / p2
            a2 *= f * f
        a0, a1, a2 = a0 + q, a1 + q, a2 + q
        if a0 > e0 or a1 > e1 or a2 > e2:  # a share is at most the whole (eq. 9 is a scalar's)
            a0, a1, a2 = min(a0, e0), min(a1, e1), min(a2, e2)
        self.share = [a0, a1, a2, e0, e1, e2]
        return a0, a1, a2

    def clear(self) -> None:
        self.share = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
