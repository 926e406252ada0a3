"""The Fourier-series EKF of the paper (section II-D) with HeartLander's motion model.

State (eq. 6): respiration and cardiac Fourier coefficients per axis, the robot's
location E on the stationary heart and its velocity Edot, the frequencies w_r, w_c and
the sensor quaternion q. The tracked position is (eq. 1-3)

    F = E + R + C,  R_j = sum_h a_jh sin(h phi_r) + b_jh cos(h phi_r),
                    C_j = sum_h c_jh sin(h phi_c) + d_jh cos(h phi_c),

with the accumulated phases phi = sum_i w(i) dt (eq. 2-3). Prediction (eq. 4, 5, 7):
Edot = U R(q) e_x with U = (vL + vR)/2 while the front foot is free, else 0;
E <- E + dt Edot; every other state is a random walk, except that while the front foot
moves, q turns by the orientation change per mm that the previous step showed (the
surface's curvature and the steering vary slowly along the path). Update (eq. 8): tracker position,
quaternion and the two measured rates.

Two choices keep the filter well conditioned and cheap, without changing its model:
* q enters the prediction of E as a known input, not through a Jacobian: a position
  residual therefore cannot rotate q (the coupled form lets it, and q drifts tens of
  degrees while the robot steps).
* F depends on w through the phases phi = sum w dt. Each cycle's phase is a state of its
  own, beside w (`blocks.FrequencyBlock`: phi <- phi + dt w), and the positions measure
  it through dF/dphi (the paper's Jacobian of F on w, by way of phi), in a dual filter
  (Wan and Nelson's dual EKF, as Richa et al.'s dual time-varying Fourier EKF): the
  phase update takes the coefficients as known, then the axis update takes the part
  of the innovation that the phase did not explain (`update_position`). With
  `rate_from_motion` off, w comes from the rate readouts alone (the original filter).
The covariance is then block-diagonal: one block per axis, one per cycle's (phi, w), one for q.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fmu_common.quaternion import conjugate, log_map, multiply

from .blocks import AxisBlocks, FrequencyBlock, QuaternionBlock
from .cycles import CARDIAC, CYCLES, Cycle
from .layout import E_SLOT, EDOT_SLOT, Layout, Regressor
from .parameters import PAPER_PRESET, EstimatorParameters

TWO_PI = 2.0 * math.pi
MIN_LEARNING_TRAVEL = 1.0  # mm: shorter motions teach nothing about the turn per mm
ZERO_ROTATION = [0.0, 0.0, 0.0]
NOISE_CLIP = 9.0       # a position innovation counts for the noise up to 3 standard deviations
NOISE_FLOOR, NOISE_CEILING = 0.01, 100.0  # mm2: the learned tracker variance stays within 0.1-10 mm
PHASE_DIFFUSION_TIME = 10.0  # s: time constant of the learned phase diffusion
MIN_PHASE_INFORMATION = 1e-6  # rad^-2: below this the positions say nothing of a cycle's phase
COEFFICIENT_GROUPS = {Cycle.RESPIRATION: ("a", "b"), Cycle.CARDIAC: ("c", "d")}  # layout slot groups
# Rate readouts outside this range [Hz] are no physiology (3 breaths to 300 beats a minute):
# they are skipped like a NaN, so that a finite but absurd reading cannot reach the filter.
RATE_LOW, RATE_HIGH = 0.02, 5.0


def _bounded(variance: float) -> float:
    """A learned tracker variance within NOISE_FLOOR..NOISE_CEILING."""
    return NOISE_FLOOR if variance < NOISE_FLOOR else (NOISE_CEILING if variance > NOISE_CEILING else variance)


class ProcessNoise(NamedTuple):
    """The process noise of one step (eq. 7's Q, by block)."""
    axes: np.ndarray          # (3, n) per-slot variances of the axis blocks [mm2, (mm/s)2]
    cardiac_gain: float       # relative variance of each axis's cardiac amplitude [1]
    frequencies: list[float]  # (2,) of w_r, w_c [rad2/s2]
    quaternion: float         # of each quaternion component [1]


class TurnModel:
    """The robot's orientation change per mm of front-foot travel (robot frame, rad/mm).

    While the front foot moves, q turns by this rate times the travel; when a motion ends,
    the rate is relearned from the orientation change it made (the surface's curvature and
    the wires' steering vary slowly along the path). It starts at zero; during the first
    motion it is taken from the orientation change so far.
    """

    def __init__(self) -> None:
        self.per_mm = [0.0, 0.0, 0.0]
        self.learned = False
        self._start: list[float] | None = None
        self._travel = 0.0

    def rotation(self, q: list[float], travel: float) -> list[float]:
        """The rotation vector to apply over a step with this travel [mm] (ZERO_ROTATION if none)."""
        if travel:
            if self._start is None:
                self._start, self._travel = list(q), 0.0
            elif not self.learned and abs(self._travel) > MIN_LEARNING_TRAVEL:
                self.per_mm = self._rate(q)  # the first motion teaches itself as it goes
            self._travel += travel
            return [k * travel for k in self.per_mm]
        if self._start is not None:
            if abs(self._travel) > MIN_LEARNING_TRAVEL:
                self.per_mm = self._rate(q)
                self.learned = True
            self._start = None
        return ZERO_ROTATION

    def _rate(self, q: list[float]) -> list[float]:
        change = log_map(multiply(conjugate(self._start), list(q)))
        return [c / self._travel for c in change]


class FourierEKF:
    """Initialize from the first measurement, then call update_* and predict each step.

    Parameters
    ----------
    params : EstimatorParameters
        The filter's settings (harmonics, process and measurement noise, start variances).
    position : numpy.ndarray
        The first tracker position (x, y, z) [mm]: E's start (section III-A).
    quaternion : numpy.ndarray
        The first tracker orientation (w, x, y, z).
    rates_hz : numpy.ndarray
        The start rates of respiration and heartbeat [Hz].
    """

    def __init__(self, params: EstimatorParameters, position: np.ndarray, quaternion: np.ndarray,
                 rates_hz: np.ndarray) -> None:
        respiration, cardiac = params.harmonics()
        self.params = params
        self.layout = Layout(respiration, cardiac)
        self.regressor = Regressor(self.layout)
        self.phi = [0.0, 0.0]  # accumulated phases phi_r, phi_c [rad]
        self.axes = AxisBlocks(*self._initial_axes(position))
        self._process_unit = self._process_groups(self.layout)
        self._process_dt = -1.0
        self._process: ProcessNoise | None = None
        s = self.layout.slices()
        # each cycle's (sine, cosine) coefficient slots
        self._coefficients = {cycle: (s[sine], s[cosine]) for cycle, (sine, cosine) in COEFFICIENT_GROUPS.items()}
        frequency_var = (TWO_PI * params.init_frequency_std) ** 2
        self.frequencies = FrequencyBlock([TWO_PI * float(f) for f in rates_hz], [frequency_var] * 2,
                                          params.disturbance_time_constant, params.disturbance_threshold)
        self.quaternion = QuaternionBlock([float(c) for c in quaternion], params.init_quaternion_std ** 2)
        self.turn = TurnModel()
        self.track_phase = params.rate_from_motion and params.noise_preset == 0
        self._regress()
        self._phase_noise = [] if self.track_phase else self._phase_diffusion()
        self._phase_process = [params.process_respiration_phase, params.process_cardiac_phase]
        self._dt = 0.0
        # the heart varies from beat to beat; a ventilator times its breaths
        self.frequencies.diffusion_time_constant = [0.0, PHASE_DIFFUSION_TIME if self.track_phase else 0.0]
        self.time_heart_by_motion(True)
        self.frequencies.lagging = [False, params.ecg_rr_interval]
        # Fixed parameters: the measurement variances of eq. (8), computed once.
        self.position_variance, self.quaternion_variance, self.rate_variances = self._measurement_variances()
        self.learn_noise = params.noise_learning and params.noise_preset == 0
        if self.learn_noise:
            self.position_variance = [self.position_variance] * 3  # per axis, learned
        self._noise_rate = 1.0 / params.noise_time_constant
        self._noise_samples = 0
        self.y, self.S, self.mahalanobis = [0.0] * 3, [1.0] * 3, 0.0  # of the last position innovation

    def _initial_axes(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """E at the first tracker position, coefficients zero (section III-A), with prior variances."""
        p, layout = self.params, self.layout
        n = layout.block_size
        x = np.zeros((3, n))
        x[:, E_SLOT] = position
        variance = np.zeros(n)
        variance[E_SLOT] = p.init_position_std ** 2
        h = layout.harmonic_numbers()
        s = layout.slices()
        for group in ("a", "b"):
            # a breath's motion is continuous, its slope is not (at the switch of inspiration and
            # expiration): its harmonics fall off as 1/h^2
            variance[s[group]] = (p.init_respiration_std / h[s[group]] ** 2) ** 2
        for group in ("c", "d"):
            variance[s[group]] = (p.init_cardiac_std / h[s[group]]) ** 2
        variance = variance * layout.mask()
        variance[:, EDOT_SLOT] = 0.0
        P = np.zeros((3, n, n))
        P[:, np.arange(n), np.arange(n)] = variance
        return x, P

    def _phase_diffusion(self) -> list[tuple[slice, slice, np.ndarray, float]]:
        """(sine slots, cosine slots, harmonic numbers, rad2/s) of each cycle with phase diffusion."""
        p, h = self.params, self.layout.harmonic_numbers()
        if p.noise_preset == 1:
            return []
        rates = {Cycle.RESPIRATION: p.process_respiration_phase, Cycle.CARDIAC: p.process_cardiac_phase}
        return [(sines, cosines, h[sines], rates[cycle]) for cycle, (sines, cosines) in self._coefficients.items()
                if rates[cycle] > 0.0 and sines.stop > sines.start]

    def _process_groups(self, layout: Layout) -> dict[str, np.ndarray]:
        """Per-slot masks of the process-noise groups."""
        s = layout.slices()
        mask = layout.mask()
        groups = {}
        for name, slots in (("position", [E_SLOT]), ("velocity", [EDOT_SLOT]),
                            ("respiration", list(range(s["a"].start, s["b"].stop))),
                            ("cardiac", list(range(s["c"].start, s["d"].stop)))):
            g = np.zeros_like(mask, dtype=float)
            g[:, slots] = 1.0
            groups[name] = g * mask
        return groups

    # --- prediction (eq. 4, 5, 7) ---------------------------------------------------------------
    def velocity(self, wire_speed: float, front_free: bool) -> np.ndarray | None:
        """Edot of eq. (5): U along the robot's x axis in the world frame while the front foot
        is free; None (zero) while it is attached."""
        if not front_free:
            return None
        fx, fy, fz = self.quaternion.forward_axis()
        return np.array((wire_speed * fx, wire_speed * fy, wire_speed * fz))

    def predict(self, dt: float, wire_speed: float, front_free: bool, cardiac_phase: float | None = None) -> None:
        """Advance by dt; `cardiac_phase` [rad]: the heart's phase at t + dt where it is known from
        outside (the ECG's beat clock), which the cardiac harmonics then run on."""
        velocity = self.velocity(wire_speed, front_free)
        noise = self.process_terms(dt, wire_speed, front_free)
        self.axes.predict(dt, velocity, noise.axes)
        if noise.cardiac_gain:
            self.axes.inflate_gain(self.layout.cardiac_slots, noise.cardiac_gain)
        for sines, cosines, harmonics, rate in self._phase_noise:
            self.axes.inflate_phase(sines, cosines, harmonics, rate * dt)
        if self.track_phase:
            # each cycle's phase diffusion [rad2/s]: the learned one, the set one its floor
            (q0, q1), (w0, w1) = self._phase_process, self.frequencies.phase_diffusion
            self.frequencies.predict(noise.frequencies, dt, (max(w0, q0) * dt, max(w1, q1) * dt))
            self._dt = dt
        else:
            self.frequencies.predict(noise.frequencies)
        rotation = self.turn.rotation(self.quaternion.q, wire_speed * dt if front_free else 0.0)
        if rotation is not ZERO_ROTATION:
            self.quaternion.rotate(rotation)
        self.quaternion.predict(noise.quaternion)
        (phi_r, phi_c), (w_r, w_c) = self.phi, self.frequencies.omega
        self.phi = [(phi_r + w_r * dt) % TWO_PI, (phi_c + w_c * dt) % TWO_PI]
        if cardiac_phase is not None:
            self.phi[1] = cardiac_phase
        self._regress()

    def _regress(self) -> None:
        """The regressor at the phases now (H) and one `prediction.horizon` on (`prediction.ahead`'s
        row) with its changes with the phases (`layout.Regressor.rows`), in one evaluation, and
        their products with the state in one more: the position predicted, F = H s (eq. 1), F
        ahead, dF/dphi of each cycle and R. H is one unmasked row for the three axes: the padded
        slots of the state and of its covariance are zero (layout), so H s, P H^T and H P H^T
        are each axis's masked row's. The rows are views of the regressor's work array, and
        `readout` holds the products as lists, both valid until the next prediction (no
        update changes s before the next prediction reads them)."""
        (phi_r, phi_c), (w_r, w_c) = self.phi, self.frequencies.omega
        horizon = self.params.prediction_horizon
        regressor = self.regressor
        rows = regressor.rows((phi_r, phi_c), (phi_r + w_r * horizon, phi_c + w_c * horizon))
        regressor.ahead[EDOT_SLOT] = horizon  # F_ahead = x . row: Edot's term, h Edot, in the same sum
        self.H = regressor.now
        # (ROWS, 3): one row of products per axis: F, F ahead, dF/dphi_r, dF/dphi_c, R, dF_ahead/dphi_c, each (x, y, z)
        self.readout = np.dot(rows, self.axes.xT).tolist()
        self.readout_at = (horizon, phi_r, phi_c, w_r, w_c)  # what `prediction.ahead` checks

    def process_terms(self, dt: float, wire_speed: float, front_free: bool,
                      turn: TurnModel | None = None) -> ProcessNoise:
        """Process noise of one step: per-slot variances of the axis blocks (3, n), the relative
        variance of each axis's cardiac amplitude, the frequencies' (2) and each quaternion component's.
        `turn`: whose learned state sets q's travel noise (default: this filter's)."""
        if dt != self._process_dt:
            self._process_dt = dt
            process, frequency, quaternion = self._process_noise(dt)
            self._process = ProcessNoise(process, 0.0, frequency, quaternion)  # a still step's
        still = self._process
        travel = abs(wire_speed) * dt if front_free else 0.0
        if not travel:
            return still
        process, frequency, quaternion = still.axes, still.frequencies, still.quaternion
        # Moving changes the local cardiac motion (above all its amplitude on each axis, the
        # paper's Discussion) and the orientation: more process noise.
        p = self.params
        learned = (turn or self.turn).learned
        turn_noise = p.process_quaternion_travel_learned if learned else p.process_quaternion_travel
        return ProcessNoise(process + p.process_cardiac_travel * travel * self._process_unit["cardiac"],
                            p.process_cardiac_gain_travel * travel, frequency, quaternion + turn_noise * travel)

    def _process_noise(self, dt: float) -> tuple[np.ndarray, list[float], float]:
        """Process variances of one step: axis blocks (3, n), frequencies (2,), quaternion."""
        p, g = self.params, self._process_unit
        if p.noise_preset == 1:
            pre = PAPER_PRESET
            process = (pre["position"] * g["position"] + pre["velocity"] * g["velocity"]
                       + pre["respiration"] * g["respiration"] + pre["cardiac"] * g["cardiac"])
            frequency = [pre["frequency"]] * 2
            quaternion = pre["quaternion"]
        else:
            process = (p.process_position * dt * g["position"] + p.process_velocity * g["velocity"]
                       + p.process_respiration * dt * g["respiration"] + p.process_cardiac * dt * g["cardiac"])
            frequency = [TWO_PI**2 * p.process_frequency * dt] * 2
            quaternion = p.process_quaternion * dt
        return process, frequency, quaternion

    # --- update (eq. 8) -------------------------------------------------------------------------
    def _measurement_variances(self) -> tuple[float, float, list[float]]:
        """Variances of a tracker position axis, a quaternion component and the two rates [rad2/s2]."""
        p = self.params
        if p.noise_preset == 1:
            pre = PAPER_PRESET
            return pre["measurement_position"], pre["measurement_quaternion"], [pre["measurement_frequency"]] * 2
        return (p.measurement_position, p.measurement_quaternion,
                [TWO_PI**2 * p.measurement_resp_rate, TWO_PI**2 * p.measurement_heart_rate])

    def learn_position_noise(self, nu: list[float], S: list[float], dt: float) -> None:
        """Covariance matching of the tracker's noise per axis (Mohamed and Schwarz 1999).

        For a scalar update the post-fit residual is eps = nu r / S and H P+ H^T = (S - r) r / S,
        so r = E[eps^2 + H P+ H^T] gives each sample's estimate r + (r / S)^2 (nu^2 - S): it
        learns nothing while the state is uncertain (S >> r) and is nu^2 once the state is
        known. The estimates are averaged exponentially (time constant `noise.time_constant`,
        a running mean over the first samples); nu^2 is clipped at NOISE_CLIP S, so that an
        outlier, a slip or motion the model does not explain moves r by a bounded amount.
        """
        self._noise_samples += 1
        a = dt * self._noise_rate
        if a * self._noise_samples < 1.0:
            a = 1.0 / self._noise_samples
        (r0, r1, r2), (s0, s1, s2), (n0, n1, n2) = self.position_variance, S, nu
        g0, g1, g2 = r0 / s0, r1 / s1, r2 / s2
        q0, q1, q2 = n0 * n0, n1 * n1, n2 * n2
        c0, c1, c2 = NOISE_CLIP * s0, NOISE_CLIP * s1, NOISE_CLIP * s2
        r0 += a * g0 * g0 * ((q0 if q0 < c0 else c0) - s0)
        r1 += a * g1 * g1 * ((q1 if q1 < c1 else c1) - s1)
        r2 += a * g2 * g2 * ((q2 if q2 < c2 else c2) - s2)
        self.position_variance = [_bounded(r0), _bounded(r1), _bounded(r2)]

    def position_innovation(self, z: Sequence[float], phase_variance: float = 0.0
                            ) -> tuple[list[float], list[float], np.ndarray]:
        """nu = z - H s, S = H P H^T + r per axis (three floats each) and [P H^T; H s] (eq. 8;
        `AxisBlocks.innovation`), which `update_position` takes; `z`: the tracker position
        (x, y, z) [mm]. `phase_variance` [rad2]: the cardiac phase's own uncertainty where an
        outside clock sets it, which reaches the position through dF/dphi_c. Keeps, as
        FilterPy's filters do, `y` and `S` and `mahalanobis`: here the squared distance
        y^T S^-1 y, which the gate compares with a chi-square level (`gated`)."""
        nu, S, MHt = self.axes.innovation(z, self.H, self.position_variance, self.readout[0])
        if phase_variance:
            (s0, s1, s2), (g0, g1, g2) = S, self.phase_gradient(CARDIAC)
            S = [s0 + phase_variance * (g0 * g0), s1 + phase_variance * (g1 * g1), s2 + phase_variance * (g2 * g2)]
        self.y, self.S = nu, S
        (n0, n1, n2), (s0, s1, s2) = nu, S
        self.mahalanobis = n0 * n0 / s0 + n1 * n1 / s1 + n2 * n2 / s2
        return nu, S, MHt

    def gated(self) -> bool:
        """Whether the last position innovation lies beyond the gate (`gate.position`, a
        chi-square level with 3 degrees of freedom): the sample is then not used."""
        return self.mahalanobis > self.params.gate_position

    def update_position(self, nu: list[float], S: list[float], MHt: np.ndarray) -> None:
        """The position update (eq. 8) with `position_innovation`'s nu, S and M H^T."""
        if self.track_phase:
            nu = self._update_phases(nu, S)
        self.axes.update(nu, S, MHt)

    def _update_phases(self, nu: list[float], S: list[float]) -> tuple[float, float, float]:
        """The phases of the cycles that the positions time, measured by the position
        innovations (dual filter, eq. 1-3).

        With g_j = dF_j/dphi (the coefficients taken as known), nu_j = g_j dphi + v_j,
        var v_j = S_j, so the phase error is measured as delta = sum_j g_j nu_j / S_j / I
        with variance 1 / I, I = sum_j g_j^2 / S_j (the information of the three axes).
        The cycles are taken in turn, each on the innovation the previous one left;
        returns what the phases leave to the coefficients and E (x, y, z).
        """
        frequencies = self.frequencies
        (n0, n1, n2), (s0, s1, s2) = nu, S
        phi, dt = self.phi, self._dt
        for i in CYCLES:
            if not frequencies.follows_motion(i):
                continue  # its readout times it
            a0, a1, a2 = self.phase_gradient(i)
            w0, w1, w2 = a0 / s0, a1 / s1, a2 / s2
            info = a0 * w0 + a1 * w1 + a2 * w2
            if info > MIN_PHASE_INFORMATION:
                shift = frequencies.measure_phase(i, (n0 * w0 + n1 * w1 + n2 * w2) / info, 1.0 / info, dt)
                phi[i] = (phi[i] + shift) % TWO_PI
                n0, n1, n2 = n0 - a0 * shift, n1 - a1 * shift, n2 - a2 * shift
        return n0, n1, n2

    def shift_cardiac_phase(self, delta: float) -> None:
        """Move the cardiac phase's zero by delta [rad] and keep the waveform: each harmonic's
        (c, d) turns by -h delta (the heartbeat is then a function of phi_c + delta; once, when
        an outside clock takes over the phase, `predict`'s cardiac_phase)."""
        sines, cosines = self._coefficients[Cycle.CARDIAC]
        h = self.layout.harmonic_numbers()[sines]
        cos, sin = np.cos(h * delta), np.sin(h * delta)
        n = self.layout.block_size
        T = np.eye(n)
        s, c = np.arange(n)[sines], np.arange(n)[cosines]
        T[s, s], T[s, c], T[c, s], T[c, c] = cos, sin, -sin, cos
        axes = self.axes
        axes.x[:] = axes.x @ T.T
        P = T @ axes.P @ T.T
        axes.P[:] = 0.5 * (P + P.transpose(0, 2, 1))  # exactly symmetric; in place: the diagonal view stays P's

    def phase_gradient(self, cycle: Cycle) -> list[float]:
        """dF_j/dphi (x, y, z) of one cycle at the phases of the last
        prediction (eq. 1-3): the Jacobian of eq. (1) on the phases, which the paper's dF/dw
        reaches through phi = sum w dt."""
        return self.readout[2 + cycle]

    def time_heart_by_motion(self, allowed: bool) -> None:
        """Whether the positions may time the heart (where `rate_from_motion` lets them): the one
        writer of `frequencies.tracking`. The heart only: a breath is too slow for its phase to be
        measured sample by sample (a stopped ventilator is stood in for by the rate search,
        StoppedReadouts)."""
        self.frequencies.tracking[CARDIAC] = allowed and self.track_phase

    def update_quaternion(self, z: list[float]) -> None:
        self.quaternion.update(z, self.quaternion_variance)

    def update_rates(self, rates_hz: list[float], valid: list[bool] = (True, True), dt: float = 0.01) -> list[bool]:
        """Update with the measured rates; a rate that is invalid or outside RATE_LOW..RATE_HIGH
        (NaN included) is skipped. Returns which were used."""
        f_r, f_c = rates_hz
        usable = [valid[0] and RATE_LOW <= f_r <= RATE_HIGH, valid[1] and RATE_LOW <= f_c <= RATE_HIGH]
        shifts = self.frequencies.update([TWO_PI * f_r, TWO_PI * f_c], self.rate_variances, usable,
                                         dt, learn=self.track_phase)
        if self.track_phase:
            (phi_r, phi_c), (shift_r, shift_c) = self.phi, shifts
            self.phi = [(phi_r + shift_r) % TWO_PI, (phi_c + shift_c) % TWO_PI]
        return usable

    def reopen(self, cycle: Cycle) -> None:
        """A cycle's coefficients back to their prior variances (section III-A), uncorrelated
        with the rest, their values kept: learned at a rate found wrong, they are relearned."""
        slots = self.layout.cardiac_slots if cycle == Cycle.CARDIAC else self.layout.respiration_slots
        prior = self._initial_axes(self.E)[1][:, slots, slots]
        P = self.axes.P  # in place: AxisBlocks keeps a view of its diagonal
        P[:, slots, :] = 0.0
        P[:, :, slots] = 0.0
        P[:, slots, slots] = prior

    # --- derived quantities ---------------------------------------------------------------------
    @property
    def E(self) -> np.ndarray:
        return self.axes.x[:, E_SLOT]

    @property
    def Edot(self) -> np.ndarray:
        return self.axes.x[:, EDOT_SLOT]

    def position_and_respiration(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, R) per axis at the phases of the last prediction: F = H s = E + R + C (eq. 1)."""
        return np.array(self.readout[0]), np.array(self.respiration())

    def respiration(self) -> list[float]:
        """R (x, y, z) at the phases of the last prediction (eq. 2)."""
        return self.readout[4]

    def harmonic_amplitudes(self, cycle: Cycle) -> np.ndarray:
        """(3, H) complex amplitudes b - i a (or d - i c) of a cycle's harmonics per axis: the
        displacement is sum_h Re(A_h e^(i h phi))."""
        sines, cosines = self._coefficients[cycle]
        x = self.axes.x
        return x[:, cosines] - 1j * x[:, sines]

    def fundamental(self, cycle: Cycle, axis: int, x: list[list[float]] | None = None) -> tuple[float, float]:
        """(sine, cosine) coefficients of a cycle's first harmonic on one axis; `x`: the axis
        blocks as lists, where the caller has them."""
        sines, cosines = self._coefficients[cycle]
        block = self.axes.x[axis].tolist() if x is None else x[axis]
        return block[sines.start], block[cosines.start]

    def state_vector(self) -> np.ndarray:
        """The full state of eq. (6), in the order documented in `layout`."""
        axes, slots, omega, q = self.layout.full_indices()
        return np.concatenate((self.axes.x[axes, slots], self.frequencies.omega, self.quaternion.q))

    def covariance(self) -> np.ndarray:
        """The full (block-diagonal) covariance of eq. (6)'s state."""
        return self.layout.embed(self.axes.P, self.frequencies.P, self.quaternion.p)
