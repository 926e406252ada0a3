"""The estimator's motion model per axis, for a heart that is not periodic: a numpy prototype.

Per axis j (the robot still; E, the Fourier series and the phases as the EKF has them, eq. 1-3):

    z_j = E_j + R_j(phi_r) + C_j(phi_c) + D_j + v_j,        v_j ~ N(0, r_j)

    R_j = sum_h a_jh sin(h phi_r) + b_jh cos(h phi_r),   C_j = sum_h c_jh sin(h phi_c) + d_jh cos(h phi_c)

with the state of each axis block s_j = [E, a (Hr), b (Hr), c (Hc), d (Hc), D, D_prev] and one
(phi, w) pair per cycle. What is new beside the paper's model:

* D, an aperiodic component (a damped resonance, AR(2) in discrete time):
      D_k+1 = 2 rho cos(theta) D_k - rho^2 D_k-1 + u_k,   u_k ~ N(0, q_D,j),
      rho = exp(-beta dt), theta = 2 pi f_D dt, f_D = `resonance` x the cardiac fundamental,
  so the same beta and resonance hold at any sample step. q_D,j is learned online (`learn`:
  covariance matching on D's own corrections, Mohamed and Schwarz's Q = K C_nu K^T: the
  average of (K_D nu)^2 is D's driving variance per step).
* the coefficients' random walk, learned online the same way (`learn_coefficients`): the
  innovations' excess over their predicted variance, averaged, per cardiac regressor.
* the cardiac fundamental is the motion's (pitch.PitchTracker with its octave test), fused
  with the positions' phase measurement (the dual filter's dF/dphi, as the EKF has it) and
  with a heart-rate readout where there is one; the respiration's rate from the same tracker
  on its band.
* a gate on the squared Mahalanobis distance at the level where a uniform outlier (over
  `gate_outlier_range` mm) is likelier than the Gaussian inlier, so set by the tracker's scale,
  with S scaled by the accepted innovations' own average (an averaged NIS above its 3 degrees
  of freedom widens S), so that a real track's model error is not taken for an outlier.

E is a random walk of `process_position` only: D is zero-mean and stationary, so what the heart
does beyond the series goes to D and the coefficients, not to E.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .pitch import PitchTracker, _octave_apart

TWO_PI = 2.0 * math.pi
NOISE_FLOOR, NOISE_CEILING = 1e-4, 100.0  # mm2: the learned tracker variance (0.01-10 mm)
CLIP = 9.0  # an innovation counts for the learning up to 3 standard deviations
READOUT_TIME_CONSTANT = 5.0  # s: of a readout's learned variance
RATE_TIME_CONSTANT = 2.0  # s: heart_rate_est's average of the pitch


@dataclass
class Settings:
    harmonics_cardiac: int = 8
    harmonics_respiration: int = 2
    process_position: float = 1e-4      # mm2/s: E's random walk
    process_respiration: float = 1e-4   # mm2/s per coefficient
    process_cardiac: float = 1e-4       # mm2/s per coefficient: the floor of the learned one
    learn_coefficients: bool = False
    coefficient_time_constant: float = 5.0  # s
    aperiodic: bool = True
    damping: float = 5.6                # 1/s: beta of D
    resonance: float = 2.0              # f_D / the cardiac fundamental
    process_aperiodic: float = 0.25     # mm2/s: D's driving variance rate to start from (and without learning)
    learn: bool = True                  # learn q_D
    aperiodic_gain: float = 2.0         # of log q_D per unit lag-1 correlation and time constant
    aperiodic_time_constant: float = 5.0  # s
    slow: bool = False                  # a second, slow component (the respiration band)
    slow_frequency: float = 0.2         # Hz
    slow_damping: float = 1.0           # 1/s
    process_slow: float = 0.05          # mm2/s
    measurement_position: float = 0.04  # mm2: the start of the learned tracker variance
    noise_time_constant: float = 5.0    # s
    init_position_std: float = 10.0     # mm
    init_respiration_std: float = 2.5   # mm, harmonic h: / h^2
    init_cardiac_std: float = 1.5       # mm, harmonic h: / h
    cardiac_rate: float = 1.16          # Hz: the start rate
    respiration_rate: float = 0.25      # Hz
    process_frequency: float = 1e-4     # Hz2/s: the frequencies' random walk
    process_cardiac_phase: float = 0.05  # rad2/s: the heart's phase diffusion
    pitch: bool = True                  # rates from the motion
    respiration_pitch: bool = True      # the respiration's too (else its start rate, the coefficients following)
    pitch_change: float = 0.2           # a pitch this far off the filter's rate resets it
    pitch_precision: float = 0.01       # the floor of a pitch's relative standard deviation
    gate: float = 25.0                  # squared Mahalanobis distance (3 degrees of freedom: 1e-5 of Gaussian samples)
    gate_nis: bool = True               # S scaled by the averaged NIS / 3 where it exceeds 1
    nis_time_constant: float = 0.5      # s
    gate_outlier_range: float = 20.0    # mm: > 0, the gate is the likelihood ratio's level (_likelihood_gate); 0: `gate`
    gate_outlier_share: float = 0.05
    gate_min: float = 12.0
    gate_max: float = 36.0
    heart_min_rate: float = 1.0         # Hz: a motion pitch below this is reported as a beat pair (x 2)


class MotionFilter:
    """Step with `step(z, dt, heart_rate=None, resp_rate=None)`; then `ahead(L)` predicts the
    position L steps past the last sample, `E`, `heart_rate`, `rejected` describe the filter."""

    def __init__(self, settings: Settings, z0, dt: float) -> None:
        s = self.settings = settings
        self.dt = dt
        hr, hc = s.harmonics_respiration, s.harmonics_cardiac
        self.hr, self.hc = hr, hc
        self.a = slice(1, 1 + hr)
        self.b = slice(1 + hr, 1 + 2 * hr)
        self.c = slice(1 + 2 * hr, 1 + 2 * hr + hc)
        self.d = slice(1 + 2 * hr + hc, 1 + 2 * hr + 2 * hc)
        self.D = 1 + 2 * hr + 2 * hc
        self.B = self.D + 2  # the slow component's pair (respiration band)
        n = self.n = self.D + 4
        self.x = np.zeros((3, n))
        self.x[:, 0] = z0
        var = np.zeros(n)
        var[0] = s.init_position_std ** 2
        h_r, h_c = np.arange(1, hr + 1), np.arange(1, hc + 1)
        var[self.a] = var[self.b] = (s.init_respiration_std / h_r ** 2) ** 2
        var[self.c] = var[self.d] = (s.init_cardiac_std / h_c) ** 2
        self.prior = var.copy()
        self.qD = np.full(3, s.process_aperiodic * dt)
        if s.aperiodic:
            var[self.D] = var[self.D + 1] = self._stationary_D(s.process_aperiodic * dt, s.cardiac_rate)
        if s.slow:
            a1, a2 = self._slow_ar()
            var[self.B] = var[self.B + 1] = _stationary(s.process_slow * dt, a1, a2)
        self.P = np.tile(np.diag(var), (3, 1, 1))
        self.harm_r = np.r_[h_r, h_r].astype(float)
        self.harm_c = np.r_[h_c, h_c].astype(float)
        # cycles: phase and frequency (rad, rad/s), 2 x 2 covariance each
        self.phi = [0.0, 0.0]
        self.w = [TWO_PI * s.respiration_rate, TWO_PI * s.cardiac_rate]
        self.C = [np.diag([0.0, (TWO_PI * 0.02) ** 2]), np.diag([0.0, (TWO_PI * 0.02) ** 2])]
        self.r = np.full(3, s.measurement_position)
        self.qc = np.full(3, s.process_cardiac)  # learned coefficient random-walk rate [mm2/s]
        self.nis = 3.0
        self._last_e = np.zeros(3)
        self.samples = 0
        self.rejected = 0
        self.locked = False  # the pitch has confirmed the cardiac rate
        self.read = False  # a heart-rate readout has been fused
        self.beat_ratio = 1  # heart beats per period of the motion's fundamental (readout-given)
        self.readout_var = [0.0, 0.0]  # learned readout variances [rad2/s2]
        self._smoothed_pitch = 0.0  # Hz
        self.cardiac_pitch = PitchTracker(dt) if s.pitch else None
        self.resp_pitch = PitchTracker(dt, low=0.1, high=0.6, window=20.0, top=1.0, subharmonic=0.0,
                                       min_window=12.0, agree=6) if s.pitch and s.respiration_pitch else None
        self._regress()

    # --- the regressor ----------------------------------------------------------------------------
    def _row(self, phi_r: float, phi_c: float) -> np.ndarray:
        h = np.zeros(self.n)
        h[0] = 1.0
        ar, ac = self.harm_r[:self.hr] * phi_r, self.harm_c[:self.hc] * phi_c
        h[self.a], h[self.b] = np.sin(ar), np.cos(ar)
        h[self.c], h[self.d] = np.sin(ac), np.cos(ac)
        if self.settings.aperiodic:
            h[self.D] = 1.0
        if self.settings.slow:
            h[self.B] = 1.0
        return h

    def _regress(self) -> None:
        self.h = self._row(*self.phi)
        g = np.zeros(self.n)  # dh/dphi_c
        ac = self.harm_c[:self.hc] * self.phi[1]
        g[self.c], g[self.d] = self.harm_c[:self.hc] * np.cos(ac), -self.harm_c[:self.hc] * np.sin(ac)
        self.dh_c = g

    # --- the aperiodic component ------------------------------------------------------------------
    def _ar(self, rate_hz: float) -> tuple[float, float]:
        s = self.settings
        rho = math.exp(-s.damping * self.dt)
        theta = TWO_PI * s.resonance * rate_hz * self.dt
        return 2.0 * rho * math.cos(theta), -rho * rho

    def _stationary_D(self, q: float, rate_hz: float) -> float:
        return _stationary(q, *self._ar(rate_hz))

    def _slow_ar(self) -> tuple[float, float]:
        s = self.settings
        rho = math.exp(-s.slow_damping * self.dt)
        return 2.0 * rho * math.cos(TWO_PI * s.slow_frequency * self.dt), -rho * rho

    # --- one sample -------------------------------------------------------------------------------
    def step(self, z, dt: float, heart_rate: float | None = None, resp_rate: float | None = None) -> bool:
        """Update with the sample z (x, y, z) taken now, then advance by dt; returns whether it was used."""
        z = np.asarray(z, dtype=float)
        used = self._update(z, dt)
        self._rates(z, heart_rate, resp_rate)
        self._predict(dt)
        return used

    def _update(self, z: np.ndarray, dt: float) -> bool:
        s, h = self.settings, self.h
        b = self.P @ h                      # (3, n) P H^T
        nu = z - self.x @ h                 # (3,)
        g = self.x @ self.dh_c              # dF_j/dphi_c
        p_phi = self.C[1][0, 0]
        S = b @ h + self.r + g * g * p_phi
        d2 = float(np.sum(nu * nu / S))
        scale = max(1.0, self.nis / 3.0) if s.gate_nis else 1.0
        self.mahalanobis = d2 / scale
        a = min(1.0, dt / s.nis_time_constant)
        self.samples += 1
        beyond = self.mahalanobis > (self._likelihood_gate(S * scale) if s.gate_outlier_range else s.gate)
        if self.samples > 1.0 / a and beyond:  # after the first average, as the EKF's hold
            self.rejected += 1
            return False
        # the accepted samples' average, clipped at the gate: outliers do not open the gate
        self.nis += a * (min(d2, s.gate) - self.nis)
        self._learn_noise(nu, S, dt)
        if self.locked and p_phi >= 0.0:
            nu = self._update_phase(nu, S, g)
        S = b @ h + self.r
        K = b / S[:, None]
        if s.learn_coefficients:
            self._learn_coefficients(nu, S, dt)
        if s.aperiodic and s.learn:
            self._learn_aperiodic(nu / np.sqrt(S), dt)
        self.x += K * nu[:, None]
        self.P -= K[:, :, None] * b[:, None, :]
        return True

    def _likelihood_gate(self, S: np.ndarray) -> float:
        """The level of d2 beyond which an outlier (uniform over a ball of radius
        gate_outlier_range, prior probability gate_outlier_share) is likelier than the Gaussian
        inlier N(0, S): 2 ln((1 - e) / e * V / ((2 pi)^(3/2) sqrt(prod S))). It depends on the
        tracker's scale: a precise track tolerates more standard deviations than a coarse one."""
        s = self.settings
        e = s.gate_outlier_share
        volume = 4.0 / 3.0 * math.pi * s.gate_outlier_range ** 3
        level = 2.0 * math.log((1.0 - e) / e * volume / (TWO_PI ** 1.5 * math.sqrt(float(np.prod(S)))))
        return min(max(level, s.gate_min), s.gate_max)

    def _learn_noise(self, nu: np.ndarray, S: np.ndarray, dt: float) -> None:
        """Covariance matching of r (the EKF's learn_position_noise): r + (r / S)^2 (nu^2 - S)."""
        a = max(dt / self.settings.noise_time_constant, 1.0 / self.samples)
        g = self.r / S
        self.r = np.clip(self.r + a * g * g * (np.minimum(nu * nu, CLIP * S) - S), NOISE_FLOOR, NOISE_CEILING)

    def _learn_aperiodic(self, e: np.ndarray, dt: float) -> None:
        """q_D from the innovations' whiteness (Mehra's correlation test, as a learning rule): with
        q_D too small the normalized innovations e = nu / sqrt(S) stay correlated from one sample to
        the next (the model lags the motion), with q_D too large they alternate (the filter chases
        the noise). Their lag-1 product, averaged, drives log q_D toward zero correlation."""
        s = self.settings
        a = dt / s.aperiodic_time_constant
        product = np.clip(e * self._last_e, -CLIP, CLIP)
        self._last_e = e
        self.qD = np.clip(self.qD * np.exp(s.aperiodic_gain * a * product), 1e-6 * dt, 10.0 * dt)

    def _learn_coefficients(self, nu: np.ndarray, S: np.ndarray, dt: float) -> None:
        """The cardiac coefficients' random-walk rate from the innovations' excess: adding q dt
        to each of the 2 Hc coefficients adds Hc q dt to H P H^T (sin^2 + cos^2 = 1 per harmonic)."""
        s = self.settings
        a = max(dt / s.coefficient_time_constant, 1.0 / self.samples)
        excess = (np.minimum(nu * nu, CLIP * S) - S) / (self.hc * dt)
        self.qc = np.maximum(s.process_cardiac, self.qc + a * (excess - self.qc))

    def _update_phase(self, nu: np.ndarray, S: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The dual filter's phase measurement (the EKF's _update_phases): nu_j = g_j dphi + v_j."""
        wgt = g / S
        info = float(g @ wgt)
        if info < 1e-6:
            return nu
        delta, r = float(nu @ wgt) / info, 1.0 / info
        C = self.C[1]
        s = C[0, 0] + r
        k = C[:, 0] / s
        shift = k[0] * delta
        self.w[1] += k[1] * delta
        self.C[1] = C - np.outer(k, C[0])
        self.phi[1] = (self.phi[1] + shift) % TWO_PI
        return nu - g * shift

    # --- rates ------------------------------------------------------------------------------------
    def _rates(self, z: np.ndarray, heart_rate: float | None, resp_rate: float | None) -> None:
        s = self.settings
        if heart_rate is not None:
            ratio = self.beat_ratio
            fundamental = self._fundamental(heart_rate)
            if ratio != self.beat_ratio or not self.read:
                self._reset_rate(1, fundamental)  # the first readout, or the pitch has shown a beat pair
            self._readout(1, fundamental)
        if resp_rate is not None:
            self._readout(0, resp_rate)
        if not s.pitch:
            return
        if self.cardiac_pitch.add(z - self.x[:, 0]) and self.cardiac_pitch.estimate:
            f, precision = self.cardiac_pitch.estimate
            self._pitch(1, f, precision)
        if self.cardiac_pitch.estimate:  # heart_rate_est: the pitch averaged in log over RATE_TIME_CONSTANT
            f = self.cardiac_pitch.estimate[0]
            if not self._smoothed_pitch or _octave_apart(f, self._smoothed_pitch):
                self._smoothed_pitch = f
            else:
                a = self.dt / RATE_TIME_CONSTANT
                self._smoothed_pitch *= math.exp(a * math.log(f / self._smoothed_pitch))
        if self.resp_pitch and self.resp_pitch.add(z - self.x[:, 0]) and self.resp_pitch.estimate and resp_rate is None:
            f, precision = self.resp_pitch.estimate
            self._pitch(0, f, precision)

    def _fundamental(self, heart_rate: float) -> float:
        """The motion's fundamental a heart-rate readout stands for: the readout, or its half where
        the motion's pitch is a beat pair (within 20 % of half the readout); sets `beat_ratio`."""
        pitch = self.cardiac_pitch.estimate if self.cardiac_pitch else None
        self.beat_ratio = 2 if pitch and abs(2.0 * pitch[0] / heart_rate - 1.0) < 0.2 else 1
        return heart_rate / self.beat_ratio

    def _readout(self, cycle: int, f: float) -> None:
        """A rate readout fused with the motion: its variance learned by covariance matching
        (E[nu^2] = P_w + r), never below 1 % of the rate, so that a readout that the motion
        contradicts (a heart whose rate varies about a fixed readout) weighs what it deserves."""
        nu = TWO_PI * f - self.w[cycle]
        floor = (TWO_PI * 0.01 * f) ** 2
        a = self.dt / READOUT_TIME_CONSTANT
        self.readout_var[cycle] = max(floor, self.readout_var[cycle] + a * (nu * nu - self.C[cycle][1, 1] - self.readout_var[cycle]))
        self._measure_rate(cycle, f, math.sqrt(self.readout_var[cycle]) / TWO_PI)
        if cycle == 1:
            self.read = True

    def _pitch(self, cycle: int, f: float, precision: float) -> None:
        now = self.w[cycle] / TWO_PI
        if cycle == 1 and self.read and _octave_apart(f, now):
            return  # a readout has chosen the octave
        if abs(f / now - 1.0) > self.settings.pitch_change:
            self._reset_rate(cycle, f)
        else:
            self._measure_rate(cycle, f, max(precision, self.settings.pitch_precision) * f)
        if cycle == 1:
            self.locked = True

    def _reset_rate(self, cycle: int, f: float) -> None:
        """A rate far from the filter's: w set to it, the cycle's coefficients back to their prior
        variances (they were learned at a wrong rate), their values kept."""
        self.w[cycle] = TWO_PI * f
        self.C[cycle] = np.diag([0.0 if cycle == 0 else 0.5, (TWO_PI * 0.02 * f) ** 2])
        slots = np.r_[np.arange(self.n)[self.a], np.arange(self.n)[self.b]] if cycle == 0 else \
            np.r_[np.arange(self.n)[self.c], np.arange(self.n)[self.d]]
        self.P[:, slots, :] = 0.0
        self.P[:, :, slots] = 0.0
        self.P[:, slots, slots] = self.prior[slots]

    def _measure_rate(self, cycle: int, f: float, std: float) -> None:
        C = self.C[cycle]
        s = C[1, 1] + (TWO_PI * std) ** 2
        k = C[:, 1] / s
        nu = TWO_PI * f - self.w[cycle]
        self.phi[cycle] = (self.phi[cycle] + k[0] * nu) % TWO_PI
        self.w[cycle] += k[1] * nu
        self.C[cycle] = C - np.outer(k, C[1])

    # --- prediction -------------------------------------------------------------------------------
    def _predict(self, dt: float) -> None:
        s = self.settings
        for i in (0, 1):
            self.phi[i] = (self.phi[i] + self.w[i] * dt) % TWO_PI
            A = np.array([[1.0, dt], [0.0, 1.0]])
            Q = np.diag([s.process_cardiac_phase * dt if i == 1 else 0.0, (TWO_PI ** 2) * s.process_frequency * dt])
            self.C[i] = A @ self.C[i] @ A.T + Q
        q = np.zeros((3, self.n))
        q[:, 0] = s.process_position * dt
        q[:, self.a] = q[:, self.b] = s.process_respiration * dt
        q[:, self.c] = q[:, self.d] = (self.qc * dt)[:, None]
        if s.aperiodic:
            a1, a2 = self._ar(self.w[1] / TWO_PI)
            self._transition(self.D, a1, a2)
            q[:, self.D] = self.qD
        if s.slow:
            self._transition(self.B, *self._slow_ar())
            q[:, self.B] = s.process_slow * dt
        idx = np.arange(self.n)
        self.P[:, idx, idx] += q
        self._regress()

    def _transition(self, D: int, a1: float, a2: float) -> None:
        """An AR(2) pair's transition [[a1, a2], [1, 0]] on the state and the covariance."""
        T = np.array([[a1, a2], [1.0, 0.0]])
        self.x[:, D:D + 2] = self.x[:, D:D + 2] @ T.T
        P = self.P
        P[:, D:D + 2, :] = np.einsum("ij,ajk->aik", T, P[:, D:D + 2, :])
        P[:, :, D:D + 2] = np.einsum("aij,kj->aik", P[:, :, D:D + 2], T)

    # --- outputs ----------------------------------------------------------------------------------
    def ahead(self, lead: int) -> np.ndarray:
        """The position `lead` samples past the last one seen (lead 1: the next sample), from the
        state after the last prediction: the phases carried on at their rates, D by its AR(2)."""
        extra = (lead - 1) * self.dt
        h = self._row(self.phi[0] + self.w[0] * extra, self.phi[1] + self.w[1] * extra)
        x = self.x
        if lead > 1:
            x = x.copy()
            pairs = ([(self.D, self._ar(self.w[1] / TWO_PI))] if self.settings.aperiodic else []) + \
                ([(self.B, self._slow_ar())] if self.settings.slow else [])
            for D, (a1, a2) in pairs:
                d, dp = x[:, D].copy(), x[:, D + 1].copy()
                for _ in range(lead - 1):
                    d, dp = a1 * d + a2 * dp, d
                x[:, D] = d
        return x @ h

    @property
    def E(self) -> np.ndarray:
        return self.x[:, 0].copy()

    @property
    def pitch_rate(self) -> float:
        """The motion's cardiac fundamental [Hz]."""
        return self.w[1] / TWO_PI

    @property
    def heart_rate(self) -> float:
        """heart_rate_est [Hz]: the motion's fundamental times the beats per period (with a readout,
        the readout's choice; without, doubled where it lies below heart_min_rate: a beat pair)."""
        if self.read:
            return self.beat_ratio * self.pitch_rate
        # without a readout, the pitch tracker's own estimate: the phase-tracked w follows each
        # beat's timing and averages low on a varying heart (porcine: 2-7 % below the truth's mean)
        f = self._smoothed_pitch or self.pitch_rate
        return 2.0 * f if f < self.settings.heart_min_rate else f

    @property
    def resp_rate(self) -> float:
        return self.w[0] / TWO_PI


def _stationary(q: float, a1: float, a2: float) -> float:
    """The stationary variance of an AR(2) x_k = a1 x_k-1 + a2 x_k-2 + u, var u = q."""
    return q * (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1 * a1))
