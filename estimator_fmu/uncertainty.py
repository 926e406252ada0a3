"""What the estimator knows of its own error: the standard deviations of its outputs.

From the filter's covariance (block-diagonal, ekf), at the phases of the last prediction:

    var E_j       = P_j[E, E] + s_D^2                                               (1)
    var F_j       = H P_j H^T + g_rj^2 P_phi,r + g_cj^2 (P_phi,c + p_clock) + U_j    (2)
    var F_ahead_j = A P_j A^T + g_rj^2 P_phi,r(h) + g_cj^2 (P_phi,c(h) + p_clock) + U_j,
                    P_phi(h) = P_phi + 2 h P_phi,w + h^2 P_w                         (3)

with H and A the regressor rows now and one horizon h on (eq. 1-3; A's Edot slot holds h),
g = dF/dphi of each cycle (the rows the filter evaluates with every prediction), the phases'
variances and covariances with the frequencies (`blocks.FrequencyBlock`) and p_clock the
beat clock's phase variance while the ECG times the heart. g is taken at the phases now for
A too: over a horizon of a fraction of a beat it changes, and U_j covers what that misses.

U_j is the model error, learned online (`ModelError`): a heart that is not the filter's
model (content beyond the harmonics, per-axis offsets, beat-to-beat variability) leaves an
error in F that varies slowly against the tracker's white noise. Then consecutive position
innovations nu_k = e_k + v_k share it: E[nu_k nu_(k-1)] = E[e_k e_(k-1)] - K_F r, which is
zero under the model and, beyond it, the variance of the error the model does not know of.
s_D (`uncertainty.drift`) is the heart's slow drift, which the positions cannot tell from E
(the drift moves the whole heart, E with it): no innovation shows it, so it is a prior.

While converging the E output holds the first tracker position (estimator.Estimator): its
variance is then the filter's prior of that position's distance from E, init.position_std^2.

The phases (eq. 9-10): a cycle fraction psi = (phi + theta) / 2 pi, theta the angle of the
fundamental (s, c) on the phase axis, has

    var psi = (P_phi + p_clock + (c^2 P_ss - 2 s c P_sc + s^2 P_cc) / (s^2 + c^2)^2) / (2 pi)^2,   (4)

and while the beat clock gives the cardiac phase, its own (estimator_fmu.beat_clock); a
phase is never less known than one drawn at random (var psi <= 1/12, `cycle_std`). The
rates: sqrt(P_w) / 2 pi, or the clock's beat's rate times its length's relative spread.
"""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
MODEL_ERROR_TIME = 5.0  # s: the averaging time of the innovations' lag-one products
UNIFORM_PHASE = TWO_PI * TWO_PI / 12.0  # rad2: the variance of a phase drawn at random over a turn
PRODUCT_CLIP = 9.0      # a product counts up to 9 times the innovations' variance (3 sigma each)


class ModelError:
    """U_j of eq. (2)-(3): the exponential average (MODEL_ERROR_TIME) of the products of
    consecutive accepted position innovations, per axis, each clipped to PRODUCT_CLIP S_j so
    that an outlier or a slip moves it by a bounded amount; negative averages count as zero.
    A step without an accepted position breaks the pairs (`skip`)."""

    def __init__(self) -> None:
        self.mean = [0.0, 0.0, 0.0]
        self.last: list[float] | None = None  # the last accepted innovation, while the next may pair with it

    def add(self, nu: list[float], S: list[float], dt: float) -> None:
        last, self.last = self.last, nu
        if last is None:
            return
        a = dt / MODEL_ERROR_TIME
        if a > 1.0:
            a = 1.0
        mean = self.mean
        for j in (0, 1, 2):
            product, clip = nu[j] * last[j], PRODUCT_CLIP * S[j]
            product = clip if product > clip else (-clip if product < -clip else product)
            mean[j] += a * (product - mean[j])

    def skip(self) -> None:
        self.last = None

    def variances(self) -> list[float]:
        u0, u1, u2 = self.mean
        return [u0 if u0 > 0.0 else 0.0, u1 if u1 > 0.0 else 0.0, u2 if u2 > 0.0 else 0.0]


def fundamental_slots(layout, respiration_axis: int, cardiac_axis: int) -> tuple[np.ndarray, ...]:
    """(axis, row, column) index arrays of P that pick, in one call, each cycle's fundamental's
    P_ss, P_sc, P_cc on its phase axis (eq. 4): respiration's three, then the heartbeat's."""
    s = layout.slices()
    axes, rows, columns = [], [], []
    for axis, (sine, cosine) in ((respiration_axis, (s["a"].start, s["b"].start)),
                                 (cardiac_axis, (s["c"].start, s["d"].start))):
        for row, column in ((sine, sine), (sine, cosine), (cosine, cosine)):
            axes.append(axis)
            rows.append(row)
            columns.append(column)
    return np.array(axes), np.array(rows), np.array(columns)


def position_variances(P: np.ndarray, rows: np.ndarray) -> list[list[float]]:
    """r P_j r^T for each of `rows` (k, n) and each axis block P_j (3, n, n): (3, k) as lists,
    in two numpy calls (eq. 2-3's first terms)."""
    return np.vecdot(np.matmul(rows, P), rows).tolist()


def angle_variance(sine: float, cosine: float, p_ss: float, p_sc: float, p_cc: float) -> float:
    """var theta of the fundamental (sine, cosine) from its covariance (eq. 4) [rad2]; a
    fundamental of no amplitude says nothing of the phase: a full turn's uniform variance."""
    norm = sine * sine + cosine * cosine
    if norm <= 0.0:
        return UNIFORM_PHASE
    return (cosine * cosine * p_ss - 2.0 * sine * cosine * p_sc + sine * sine * p_cc) / (norm * norm)


def cycle_std(variance: float) -> float:
    """The standard deviation [fraction of a cycle] of a phase of this variance [rad2], at most
    a random phase's (eq. 4)."""
    return math.sqrt(variance if variance < UNIFORM_PHASE else UNIFORM_PHASE) / TWO_PI
