"""The three independent blocks of the EKF's covariance: axes, frequencies, quaternion.

Each block is a Kalman filter in its own right; together they are the EKF of eq. (4)-(8)
with a block-diagonal covariance (see `layout` for why the blocks decouple).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fmu_common.quaternion import exp_map, multiply

from .innovation import InnovationMonitor
from .layout import E_SLOT, EDOT_SLOT

VIEWS = ("x", "xT", "P", "_diagonal", "_edot_variance", "_MHt", "_b", "_last", "_g", "_g_column", "_g_row",
         "_root", "_root_flat", "flat")  # AxisBlocks' derived arrays


class AxisBlocks:
    """Batched filter over the per-axis blocks [E, Edot, a, b, c, d] of x, y and z.

    Prediction (eq. 5, 7): Edot <- u (the drive-wire velocity in the world frame),
    E <- E + dt u, the coefficients are random walks. Update (eq. 8): one scalar
    position measurement per axis, z_j = H_j s_j + v_j, with K = P H^T / S the optimal gain,
    for which the Joseph form (I - K H) P (I - K H)^T + r K K^T is P - K S K^T (`update`).

    Each axis keeps its covariance and its state in one (n + 1, n) matrix M = [P; x^T]:
    `P` and `x` are views of it. Then M H^T = [P H^T; H x] is one product, and the update
    of both is one rank-one change of M (`update`).

    Parameters
    ----------
    x : numpy.ndarray
        (3, n) the blocks' states [mm, mm/s, mm per coefficient].
    P : numpy.ndarray
        (3, n, n) their covariances.
    """

    def __init__(self, x: np.ndarray, P: np.ndarray) -> None:
        n = x.shape[1]
        self.M = np.empty((3, n + 1, n))  # [P; x^T] per axis; Edot's row and column of P zero
        self.M[:, :n], self.M[:, n] = P, x
        self.moving = bool(np.any(x[:, EDOT_SLOT]))
        self._views()

    def _views(self) -> None:
        """x, P and P's diagonal as writeable views of M, updated in place with it; and the
        update's work arrays with the views of them that `innovation` and `update` write into."""
        # work arrays and views made once: saves 36 k of 572 k instructions a step
        n = self.M.shape[2]
        self.P = self.M[:, :n]  # (3, n, n)
        self.flat = memoryview(self.M).cast("B").cast("d")  # M's items in order: a few read without numpy
        self.x = self.M[:, n]   # (3, n)
        self.xT = self.x.T      # (n, 3), for products of rows with the state
        self._diagonal = np.einsum("aii->ai", self.P)
        self._edot_variance = self._diagonal[:, EDOT_SLOT]
        self._MHt = np.zeros((3, n + 1))  # M H^T of the last innovation
        self._b, self._last = self._MHt[:, :n], self._MHt[:, n]
        self._g = np.zeros((3, n + 1))
        self._g_column, self._g_row = self._g[:, :, None], self._g[:, None, :n]
        self._root = np.ones((3, 1))  # sqrt(S) of the update
        self.projected = [0.0, 0.0, 0.0]  # H P H^T of the last innovation
        self._root_flat = self._root[:, 0]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for view in VIEWS:
            del state[view]  # views of M and work arrays: rebuilt on the restored M
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()

    def predict(self, dt: float, velocity: np.ndarray | None, process: np.ndarray) -> None:
        """Advance by dt with world-frame velocity (3,), None when still, and per-slot process variances (3, n).

        F = I except for Edot's row, which is reset from the input: Edot's row and column of
        F P F^T vanish, and its variance is its process noise alone. Edot has no regressor,
        so no update gives it a covariance with anything: its row and column stay zero apart
        from that diagonal, and the prediction only has to reset the diagonal.
        """
        if velocity is not None:
            self.x[:, E_SLOT] += dt * velocity
            self.x[:, EDOT_SLOT] = velocity
        elif self.moving:
            self.x[:, EDOT_SLOT] = 0.0
        self.moving = velocity is not None
        self._diagonal += process
        self._edot_variance[...] = process[:, EDOT_SLOT]

    def innovation(self, z: Sequence[float], H: np.ndarray, r: float | Sequence[float],
                   predicted: Sequence[float] | None = None) -> tuple[list[float], list[float], np.ndarray]:
        """Innovation nu, its variance S (each three floats, x, y, z) and M H^T = [P H^T; H x]
        (3, n + 1), with H the regressor rows (3, n), or (n,), one row for every axis; `z` (3)
        the measurement, `r` its variance, one for every axis or one per axis; `predicted`: H x
        (3), where the caller has it."""
        MHt = np.matvec(self.M, H, out=self._MHt)  # valid until the next innovation or update
        h0, h1, h2 = self.projected = np.vecdot(H, self._b).tolist()  # H P H^T, kept for the outputs' deviations
        r0, r1, r2 = (r, r, r) if isinstance(r, (int, float)) else r
        p0, p1, p2 = self._last.tolist() if predicted is None else predicted
        z0, z1, z2 = z
        return [z0 - p0, z1 - p1, z2 - p2], [h0 + r0, h1 + r1, h2 + r2], MHt

    def update(self, nu: Sequence[float], S: Sequence[float], MHt: np.ndarray) -> None:
        """The scalar update of each axis (eq. 8), in the form P - b b^T / S, with b = P H^T
        (`innovation`'s M H^T less its last item); `nu` and `S` three values each (x, y, z).

        With S = H P H^T + r and the gain K = b / S of that same S, the Joseph form
        (I - K H) P (I - K H)^T + r K K^T equals P - K b^T - b K^T + S K K^T = P - b b^T / S,
        and x moves by K nu = b nu / S. With g = [b; -nu] / sqrt(S), both are M - g g[:n]^T:
        one outer product; P's part is exactly symmetric in floating point (g_i g_j = g_j g_i).
        """
        if MHt is not self._MHt:
            raise ValueError("AxisBlocks.update takes the M H^T of its own last innovation")
        (n0, n1, n2), (s0, s1, s2) = nu, S
        self._last[...] = (-n0, -n1, -n2)  # M H^T becomes [b; -nu]: g is its quotient by sqrt(S)
        self._root_flat[...] = (math.sqrt(s0), math.sqrt(s1), math.sqrt(s2))
        np.divide(self._MHt, self._root, out=self._g)
        self.M -= self._g_column * self._g_row

    def inflate_gain(self, slots: slice, relative_variance: float) -> None:
        """Add relative_variance * s s^T over a group of slots of each axis: an uncertain
        change of that group's amplitude per axis that keeps its harmonics' phases."""
        s = self.x[:, slots]
        self.P[:, slots, slots] += relative_variance * (s[:, :, None] * s[:, None, :])

    def inflate_phase(self, sines: slice, cosines: slice, harmonics: np.ndarray, variance: float) -> None:
        """Add variance * J J^T over a cycle's coefficients of each axis, J the change of
        (sines, cosines) with the cycle's phase: c sin(h phi) + d cos(h phi) shifted by delta
        moves c by -h d delta and d by h c delta. An uncertain shift of the phase [rad2]
        that keeps the waveform; `sines` and `cosines` must be adjacent, in that order."""
        J = np.concatenate((-harmonics * self.x[:, cosines], harmonics * self.x[:, sines]), axis=1)
        group = slice(sines.start, cosines.stop)
        self.P[:, group, group] += variance * (J[:, :, None] * J[:, None, :])

    def inflate_position(self, variance: np.ndarray) -> None:
        """Add variance (3,) to E: lets the filter absorb unmodelled motion quickly."""
        self.P[:, E_SLOT, E_SLOT] += variance


DIFFUSION_WINDOW = 0.5  # s: the phase innovations are averaged over this to see a drift
DIFFUSION_SIGNIFICANCE = 2.0  # standard deviations of its average that a learned diffusion must exceed
MAX_DIFFUSION = 5.0     # rad2/s: a learned phase diffusion stays below this


class FrequencyBlock:
    """Each cycle's phase phi_i and frequency w_i [rad, rad/s]: a constant-rate model,

        phi <- phi + dt w,   w <- w + (random walk),   phi <- phi + (phase diffusion),

    measured by the rate readouts (eq. 8, H = [0 1]) and, through the positions, by the
    phase (H = [1 0]; `ekf.FourierEKF.update_position` forms that measurement from dF/dphi,
    the paper's Jacobian of F on w by way of phi = sum w dt). The two cycles are
    uncorrelated, so each is a 2 x 2 filter, kept as three floats per cycle (phase variance,
    cross-covariance, frequency variance).

    A rate readout that jumps (a step or a fast ramp) is caught as the slips are: its
    innovations' monitor (`innovation.InnovationMonitor`) beyond `threshold` widens that
    frequency's variance by the averaged innovation squared. The readout's own variance is learned by
    covariance matching (`readout_variance`): E[nu^2] = P_w + r for a readout of
    variance r, so r is the average of nu^2 - P_w, never below the nominal one. A readout
    that lags a beat (an R-R interval) or a heart that varies from beat to beat then
    weighs as little as it deserves against the phase the positions measure.

    Parameters
    ----------
    omega : list of float
        (w_r, w_c), the start frequencies [rad/s].
    variance : list of float
        Their start variances [rad2/s2].
    time_constant : float
        The rate monitors' averaging time [s].
    threshold : float
        Their statistic's level for a rate change [1].
    readout_time_constant : float
        The averaging time of a readout's learned variance [s].
    """

    def __init__(self, omega: list[float], variance: list[float], time_constant: float = 0.08,
                 threshold: float = 35.0, readout_time_constant: float = 2.0) -> None:
        self.omega = list(omega)
        self.P = list(variance)          # var(w)
        self.phase_variance = [0.0, 0.0]  # var(phi): phi starts where the coefficients put it
        self.cross = [0.0, 0.0]           # cov(phi, w)
        self.threshold = threshold
        self.readout_time_constant = readout_time_constant
        self.monitors = [InnovationMonitor(1, time_constant), InnovationMonitor(1, time_constant)]  # of the readouts
        self.readout_excess = [0.0, 0.0]  # averaged nu^2 - P_w - r_nominal [rad2/s2]
        self.phase_diffusion = [0.0, 0.0]  # learned phase diffusion [rad2/s] (learn_diffusion)
        self.diffusion_time_constant = [0.0, 0.0]  # s per cycle; 0: its phase diffusion is not learned
        self._phase_mean = [0.0, 0.0]  # averaged phase innovations [rad]
        self._noise_mean = [0.0, 0.0]  # averaged variance of one phase measurement [rad2]
        self._excess = [0.0, 0.0]  # averaged excess of the averaged innovations [rad2/s]
        self._excess_square = [0.0, 0.0]
        self.live = [False, False]  # the cycle's readout was used at the last update
        self.tracking = [False, False]  # the positions may time the cycle (FourierEKF.track_phase)
        self.lagging = [False, False]  # the readout reports the last cycle's rate, not the current one's
        self.motion_measured = [False, False]  # a pitch of the motion has measured the rate (motion_rates)
        # a readout's variance per step as its disagreement with the motion's pitch shows it (motion_rates)
        self.motion_disagreement = [0.0, 0.0]

    def predict(self, process: list[float], dt: float = 0.0, phase_process: list[float] = (0.0, 0.0)) -> None:
        """P <- A P A^T + Q with A = [[1, dt], [0, 1]]: phi moves by dt w (done by the caller)."""
        P, cross = self.P, self.cross
        for i in (0, 1):
            pww = P[i]
            if self.follows_motion(i):
                ppw = cross[i]
                self.phase_variance[i] += dt * (2.0 * ppw + dt * pww) + phase_process[i]
                cross[i] = ppw + dt * pww
            P[i] = pww + process[i]

    def follows_motion(self, i: int) -> bool:
        """Whether the positions time cycle i: its readout is stopped, or it lags (an R-R
        interval, `lagging`). Otherwise the readout times it, and the phase is the
        coefficients' alone, as in the original filter (P's phase row and column zero)."""
        return self.tracking[i] and (not self.live[i] or self.lagging[i])

    def measure(self, i: int, z: float, r: float) -> float:
        """A scalar update of frequency i with a measurement z [rad/s] of variance r (H = [0 1]);
        returns the correction of the phase [rad] that it implies. For a 2 x 2 P the update
        P - K S K^T is written out; it stays symmetric positive-definite by construction."""
        ppw, pww, omega = self.cross[i], self.P[i], self.omega[i]
        s = pww + r
        k_phi, k_w = ppw / s, pww / s
        nu = z - omega
        self.omega[i] = omega + k_w * nu
        if ppw:
            self.phase_variance[i] -= ppw * k_phi
            self.cross[i] = ppw * r / s
        self.P[i] = (1.0 - k_w) ** 2 * pww + k_w * k_w * r  # Joseph form: the textbook filter's
        return k_phi * nu

    def measure_phase(self, i: int, delta: float, r: float, dt: float = 0.0) -> float:
        """Update with a measured phase error delta [rad] of variance r (H = [1 0]), as
        `measure`; returns the phase correction [rad] (the caller's phi moves by it)."""
        ppp, ppw = self.phase_variance[i], self.cross[i]
        if dt and self.diffusion_time_constant[i]:
            self._learn_diffusion(i, delta, r, ppp, dt)
        s = ppp + r
        k_phi, k_w = ppp / s, ppw / s
        self.omega[i] += k_w * delta
        self.phase_variance[i], self.cross[i] = ppp * r / s, ppw * r / s
        self.P[i] -= ppw * k_w
        return k_phi * delta

    def _learn_diffusion(self, i: int, delta: float, r: float, ppp: float, dt: float) -> None:
        """Phase diffusion from the phase innovations (innovation-based covariance matching).

        The innovations averaged over DIFFUSION_WINDOW, m, have variance ppp + r a / (2 - a)
        under the model (a = dt / DIFFUSION_WINDOW). What m^2 shows beyond that is phase error
        the model did not expect, built up over about the window: that excess per window
        length is a diffusion rate [rad2/s], averaged over `diffusion_time_constant`.
        """
        a = dt / DIFFUSION_WINDOW
        b = dt / self.diffusion_time_constant[i]
        m, noise, mean, square = self._phase_mean[i], self._noise_mean[i], self._excess[i], self._excess_square[i]
        m = self._phase_mean[i] = m + a * (delta - m)
        noise = self._noise_mean[i] = noise + a * (r - noise)
        excess = (m * m - ppp - noise * a / (2.0 - a)) / DIFFUSION_WINDOW
        if excess > MAX_DIFFUSION:
            excess = MAX_DIFFUSION
        mean = self._excess[i] = mean + b * (excess - mean)  # unbiased: negative kept
        square = self._excess_square[i] = square + b * (excess * excess - square)
        # only what stands out of the average's own scatter: a steady heart learns none
        spread_sq = (square - mean * mean) * b / (2.0 - b)
        learned = mean - DIFFUSION_SIGNIFICANCE * math.sqrt(spread_sq) if spread_sq > 0.0 else mean
        self.phase_diffusion[i] = learned if learned > 0.0 else 0.0

    def reset(self, i: int, omega: float, variance: float) -> None:
        """Set frequency i afresh (a rate change found by other means than its readout)."""
        self.omega[i], self.P[i] = omega, variance
        self.monitors[i].reset()
        self.cross[i] = 0.0

    def readout_variance(self, i: int, nominal: float) -> float:
        return nominal + max(0.0, self.readout_excess[i])

    def update(self, z: list[float], r: list[float], usable: list[bool] = (True, True), dt: float = 0.01,
               learn: bool = False) -> list[float]:
        """Update with the readouts; returns each cycle's phase correction [rad]. `learn`:
        learn the readouts' variances (else the nominal `r` is used)."""
        b = min(dt / self.readout_time_constant, 1.0)
        corrections = [0.0, 0.0]
        omega, P = self.omega, self.P
        for i in (0, 1):
            if not usable[i]:
                continue
            zi, ri, pww = z[i], r[i], P[i]
            nu = zi - omega[i]
            # only where the positions or the pitch measure the rate too: alone, a readout is all there is
            if learn and (self.follows_motion(i) or self.motion_measured[i]):
                excess = self.readout_excess[i]
                clipped = min(25.0 * (pww + ri + excess), nu * nu)
                self.readout_excess[i] = excess + b * (clipped - pww - ri - excess)
                ri = self.readout_variance(i, ri)
                disagreement = self.motion_disagreement[i]
                if disagreement > ri:
                    ri = disagreement
            monitor = self.monitors[i]
            if monitor.add([nu], [pww + ri], dt) > self.threshold:
                P[i] = pww + monitor.mean[0] ** 2  # the rate changed
                monitor.reset()
            corrections[i] = self.measure(i, zi, ri)
        self.live = [bool(usable[0]), bool(usable[1])]
        return corrections


class QuaternionBlock:
    """q = (w, x, y, z): a random walk measured directly, H = I (eq. 8).

    With H = I, R = r I and an isotropic start, the covariance stays p I: the block is a
    scalar-gain filter. The measurement is first taken to the hemisphere of the state
    (q and -q are the same rotation), and the state is renormalized after each update.

    Parameters
    ----------
    q : list of float
        The start orientation (w, x, y, z), normalized here.
    variance : float
        p, each component's start variance [1].
    """

    def __init__(self, q: list[float], variance: float) -> None:
        norm = math.sqrt(sum(c * c for c in q))
        self.q = [c / norm for c in q]
        self.p = variance

    def predict(self, process: float) -> None:
        self.p += process

    def rotate(self, rotation: list[float]) -> None:
        """q <- q * exp(rotation / 2): a known rotation in the robot frame. Right-multiplying
        by a unit quaternion is an orthogonal map of R^4, so P = p I is unchanged."""
        self.q = multiply(self.q, exp_map(rotation))

    def update(self, z: list[float], r: float) -> None:
        qw, qx, qy, qz = self.q
        zw, zx, zy, zz = z
        norm = math.sqrt(zw * zw + zx * zx + zy * zy + zz * zz)  # a measurement off the unit sphere is renormalized
        zw, zx, zy, zz = zw / norm, zx / norm, zy / norm, zz / norm
        if zw * qw + zx * qx + zy * qy + zz * qz < 0.0:  # -z: the same rotation, on q's side
            zw, zx, zy, zz = -zw, -zx, -zy, -zz
        p = self.p
        k = p / (p + r)
        w, x, y, z_ = qw + k * (zw - qw), qx + k * (zx - qx), qy + k * (zy - qy), qz + k * (zz - qz)
        norm = math.sqrt(w * w + x * x + y * y + z_ * z_)
        self.q = [w / norm, x / norm, y / norm, z_ / norm]
        self.p = (1.0 - k) ** 2 * p + k * k * r

    def forward_axis(self) -> tuple[float, float, float]:
        """The robot's x axis in the world frame: the first column of R(q) (eq. 5)."""
        w, x, y, z = self.q
        return 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)

