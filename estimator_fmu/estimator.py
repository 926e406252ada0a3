"""The estimator component: EKF, phases, synchronizer and status, stepped with named signals."""
from __future__ import annotations

import math
import operator

import numpy as np

from fmu_common.phase import respiration_phase
from fmu_common.state import StateSchema

from . import core_state
from .beat_clock import BeatClock, ClockReading
from .cycles import CARDIAC, CYCLES
from .direct import DirectPredictor
from .disturbance import DisturbanceDetector, TurnDetector
from .ekf import RATE_HIGH, RATE_LOW, TWO_PI, FourierEKF
from .interface import OUTPUT_NAMES
from .motion_rates import MotionRates
from .parameters import EstimatorParameters
from .phase import cycle_fraction, fundamental_peak
from .physiology import PhaseOffset
from .prediction import ahead
from .status import CONVERGED_STD, Status
from .synchronizer import Synchronizer, cardiac_arc, respiration_arc
from .uncertainty import AheadError, Coasting, ModelError, WalkShare, phase_std, picks, projected, shrunk

_FUNDAMENTALS = operator.itemgetter(6, 7, 11, 12)  # (s, c) of each cycle's fundamental in `picks`
NOISE_GATE = 2.0  # the noise is learned from positions within this many times the gate

# A tracker position whose |x| + |y| + |z| reaches this [mm] is no measurement: it is
# treated as missing, like a NaN (its square would overflow the filter's arithmetic).
POSITION_LIMIT = 1e6
# A drive-wire speed beyond this [mm/s] is no measurement (the robot crawls at a few mm/s): the
# step is taken as one without wire motion, as a NaN speed is.
DRIVE_SPEED_LIMIT = 1e4
DEFAULT_RATES = (0.25, 1.16)  # [Hz] a restart's rates when neither readout nor estimate is usable


class Estimator:
    """Initialize with the inputs at the start time; `step(inputs, dt)` uses inputs at t
    and leaves `outputs` at t + dt (the filter's prediction given measurements up to t).

    While converging, E and respiration are barely separable (over the first second the
    filter's own standard deviation of E is about 2 mm), so the E output holds the first
    tracker position, moved by the drive wires, until the filter's standard deviation of
    E is below CONVERGED_STD on every axis; then it reports the filter's E. F, R and C are
    the filter's throughout.

    Parameters
    ----------
    params : EstimatorParameters
        Every parameter, by the FMU's names (`estimator_fmu.parameters`); validated first.
    inputs : dict
        The inputs at the start time, by the FMU's input names (`estimator_fmu.interface`):
        a valid tracker sample (finite position [mm], usable quaternion) is required.

    Raises
    ------
    ValueError
        When the tracker sample cannot start the filter.
    """

    def __init__(self, params: EstimatorParameters, inputs: dict) -> None:
        params.validate()
        if not can_start(inputs):
            raise ValueError("the filter starts only from a valid tracker sample: finite position, usable quaternion")
        self.params = params
        position, quaternion, readouts = _measurements(inputs)
        self.ekf = self._new_filter(position, quaternion, _usable_rates(readouts, DEFAULT_RATES))
        self.synchronizer = Synchronizer(
            respiration_arc(params.window_resp_lower, params.window_resp_upper, params.respiration_ie_ratio),
            cardiac_arc(params.window_cardiac_lower, params.window_cardiac_upper),
            params.onset_delay, params.window_margin, params.synchronize)
        self.detector = DisturbanceDetector(params.disturbance_time_constant, params.disturbance_threshold,
                                            params.disturbance_inflation)
        self.turn_detector = TurnDetector(params.disturbance_time_constant)
        self._resp_offset = fundamental_peak(params.respiration_ie_ratio)
        self.offsets = [PhaseOffset(cycle) for cycle in CYCLES]  # physiology: by Cycle
        self.beat = BeatClock(params.electromechanical_delay)
        self.phase_variance = 0.0  # of the beat clock's phase at the filter's next update [rad2]
        self.clock_rate_std = 0.0  # [Hz] of the clock's beat's rate, while the clock is live
        self.clock_variance_ahead = 0.0  # [rad2] of the clock's phase one prediction.horizon on
        self.model_error = ModelError()  # U of the outputs' variances (estimator_fmu.uncertainty)
        self.ahead_error = AheadError()  # W of F_ahead's variances (estimator_fmu.uncertainty)
        self.coasting = Coasting()  # the position deviations while coasting (estimator_fmu.uncertainty)
        self.walk_share = WalkShare()  # of E's variance (estimator_fmu.uncertainty)
        self.direct = _direct_predictor(params)  # F and F_ahead blended with a direct fit, or None
        self._taken: list[float] | None = None  # this step's position, where the direct predictor takes it
        self._picks = picks(self.ekf.layout, params.phase_axis_respiration, params.phase_axis_cardiac)
        self._drift_variance = params.uncertainty_drift * params.uncertainty_drift  # [mm2] E's, beside its covariance
        self._projected: list[float] | None = None  # H P H^T of this step's position innovation, if any
        self.clock_runs = False  # the beat clock gives the filter's cardiac phase
        self.motion_rates = MotionRates(params)  # the rates found in the motion, fused with the readouts
        self.converged = False
        self.held_E = self.ekf.E.copy()  # the E reported while converging
        self.rejected_for = 0.0  # time since the last accepted position [s]
        self.unseen_for = 0.0  # time since the last valid position [s]
        self.status = Status.CONVERGING
        self.outputs: dict[str, float | bool | int] = dict.fromkeys(OUTPUT_NAMES, 0.0)
        self._write_outputs(False, False, self._fractions())

    def step(self, inputs: dict, dt: float) -> None:
        """One step; an arithmetic failure (an overflow in the state) restarts the filter from
        these measurements, as a non-finite state does: no input leaves it failing for good."""
        try:
            self._step(inputs, dt)
        except (ArithmeticError, np.linalg.LinAlgError):
            self._restart(*_measurements(inputs))
            self.status = Status.RESTARTED
            self._write_outputs(False, False, self._fractions())

    def state_schema(self) -> StateSchema:
        """The fields of `state()`, their shapes from the parameters (estimator_fmu.core_state)."""
        return core_state.schema(self)

    def state(self) -> dict[str, object]:
        """The true state by public dotted names, copies: what the filter has learned, no caches."""
        return core_state.state(self)

    def load_state(self, values: dict[str, object]) -> None:
        """Take a state of `state()`'s fields, from a core with these parameters; caches are
        recomputed, and the core then steps on as the one the state was taken from."""
        core_state.load(self, values)

    def _step(self, inputs: dict, dt: float) -> None:
        self._projected, self._taken = None, None
        self._pace(dt)
        position, quaternion, readouts = _measurements(inputs)
        valid = bool(inputs.get("tracker.valid", True))
        position_ok = valid and _usable_position(position)
        quaternion_ok = valid and _usable_quaternion(quaternion)
        status = self._take_position(position, quaternion, readouts, dt) if position_ok else self._coast(dt)
        if quaternion_ok:
            if self.params.noise_preset == 0:  # the paper's filter detects no disturbance
                block = self.ekf.quaternion
                block.p += self.turn_detector.check(block.q, quaternion, block.p + self.ekf.quaternion_variance, dt)
            self.ekf.update_quaternion(quaternion)
        ecg_valid = bool(inputs.get("ecg.valid", True))
        read = self.ekf.update_rates(self._fundamentals(readouts, ecg_valid),
                                     [bool(inputs.get("ventilator.valid", True)), ecg_valid], dt)
        front_free = not inputs["suction.front"]
        if position_ok:
            out = self.outputs  # R as predicted for now
            self.motion_rates.step(self.ekf, position, (out["R.x"], out["R.y"], out["R.z"]), read, dt)
        wire_speed = _wire_speed(inputs)
        clock = self._beat_clock(inputs, dt)  # while it is live, None otherwise
        self.ekf.predict(dt, wire_speed, front_free, None if clock is None else TWO_PI * clock.phase)
        if front_free:
            if not self.converged:
                self.held_E += dt * self.ekf.Edot
            self.motion_rates.moved((dt * self.ekf.Edot).tolist())
            for offset in self.offsets:
                offset.moved = True
            status = max(status, Status.STEPPING)
        picked = self._picks(self.ekf.axes.flat)  # the few items of P and x that the outputs take
        fourier = self._fractions(picked)
        omega_r, omega_c = self.ekf.frequencies.omega
        resp_rate, heart_rate = omega_r / TWO_PI, omega_c / TWO_PI
        fractions = self._physiological(inputs, fourier, (resp_rate, heart_rate), dt,
                                        None if clock is None else clock.phase)
        # the windows are judged on the physiological phases, advanced at the current cycle's rate
        if clock is not None:
            heart_rate, spread = clock.rate, clock.spread
        else:
            spread = 0.0
        permitted = self.synchronizer.permitted(*fractions, resp_rate, heart_rate, spread)
        idle = bool(inputs["suction.front"]) and bool(inputs["suction.back"])
        command = self.synchronizer.command(bool(inputs["step_request"]), idle, permitted)
        self.status = status
        if not self._write_outputs(permitted, command, fractions, picked, clock is not None, dt):
            # A NaN or inf in the state or the covariance shows in the outputs within one step.
            self._restart(position, quaternion, readouts)  # from these measurements where usable
            self.status = Status.RESTARTED
            self._write_outputs(False, False, self._fractions())

    def _pace(self, dt: float) -> None:
        """The uncertainty averages' weights for this step size and horizon, before anything this
        step writes: what a loaded state lacks until then (its caches), whether or not the step
        accepts a position."""
        self.ahead_error.pace(self.params.prediction_horizon, dt)
        self.model_error.pace(dt)

    def _take_position(self, position: list[float], quaternion: list[float], readouts: list[float],
                       dt: float) -> Status:
        """A valid tracker position: the update, or a restart from it after gate.reinit_time of
        rejected positions or gate.cold_start_time without any."""
        if self.unseen_for >= self.params.gate_cold_start_time:
            self._cold_start(position, quaternion, readouts)
            return Status.RESTARTED
        self.unseen_for = 0.0
        status = self._update_position(position, dt)
        if status == Status.REJECTED and self.rejected_for >= self.params.gate_reinit_time:
            self._restart(position, quaternion, readouts)
            status = Status.RESTARTED
        return status

    def _coast(self, dt: float) -> Status:
        """No valid tracker position: the filter runs on its model."""
        self.unseen_for += dt
        self.model_error.skip()
        return Status.COASTING

    def _physiological(self, inputs: dict, fourier: tuple[float, float], rates: tuple[float, float],
                       dt: float, beat_phase: float | None) -> tuple[float, float]:
        """The cycle fractions tied to the ventilator's inspiration and the ECG's R wave: the
        cardiac one is the beat clock's while it is live (estimator_fmu.beat_clock), else
        each is the Fourier one less its offset where that is learned (estimator_fmu.physiology),
        else the Fourier one. `fourier` and `beat_phase` (the clock's, None while it is not live)
        are for t + dt, the events seen at t: the edge is taken one step further back."""
        resp, cardiac = self.offsets
        (resp_fourier, cardiac_fourier), (resp_rate, heart_rate) = fourier, rates
        delay = self.params.electromechanical_delay
        r_wave, r_wave_valid = bool(inputs.get("ecg.r_wave", False)), bool(inputs.get("ecg.r_wave_valid", False))
        resp.step(bool(inputs.get("ventilator.inspiration", False)), bool(inputs.get("ventilator.inspiration_valid", False)),
                  (resp_fourier - dt * resp_rate) % 1.0, 0.0, resp_rate, dt)
        cardiac.step(r_wave, r_wave_valid, (cardiac_fourier - dt * heart_rate) % 1.0, (-delay * heart_rate) % 1.0,
                     heart_rate, dt)
        heart = beat_phase if beat_phase is not None else cardiac.apply(cardiac_fourier, heart_rate)
        return resp.apply(resp_fourier, resp_rate), heart

    def _beat_clock(self, inputs: dict, dt: float) -> ClockReading | None:
        """Step the beat clock with the R wave seen at t; while it is live (the filter's heartbeat
        then runs on it: the positions do not time the heart), its reading at t + dt, else None."""
        beat = self.beat
        readout = float(inputs["heart_rate"]) if inputs.get("ecg.valid", True) else 0.0
        beat.step(bool(inputs.get("ecg.r_wave", False)), bool(inputs.get("ecg.r_wave_valid", False)), dt, dt,
                  readout if RATE_LOW <= readout <= RATE_HIGH else 0.0)
        live = self._clock_live()
        # until convergence the waveform is not yet known: its phase says little of the heart's
        self.ekf.time_heart_by_motion(self.converged and not live)
        if not live:
            self.phase_variance, self.clock_runs = 0.0, False
            return None
        clock = beat.reading(lag=dt)
        if not self.clock_runs:  # the clock takes over the heartbeat's phase: keep the waveform learned so far
            ekf = self.ekf
            ekf.shift_cardiac_phase(TWO_PI * clock.phase - (ekf.phi[CARDIAC] + dt * ekf.frequencies.omega[CARDIAC]))
            self.clock_runs = True
        self.phase_variance = (TWO_PI * clock.phase * clock.spread) ** 2
        self.clock_rate_std = clock.rate * clock.spread
        # one horizon on, the beat is further from its R wave: its phase as much less known
        ahead = TWO_PI * (clock.phase + self.params.prediction_horizon * clock.rate) * clock.spread
        self.clock_variance_ahead = ahead * ahead
        return clock

    def _clock_live(self) -> bool:
        """Whether the beat clock gives the cardiac phase (not in the paper's filter, noise.preset 1),
        which it can where the motion's period is one beat."""
        return (self.beat.live and self.params.beat_clock and self.params.noise_preset == 0
                and self.motion_rates.beat_ratio == 1)

    def _fundamentals(self, readouts: list[float], ecg_valid: bool) -> list[float]:
        """The readouts as the cycles' fundamentals: a heart-rate readout stands for the motion's
        fundamental (estimator_fmu.motion_rates), which may be half of it."""
        heart_rate = readouts[1]
        if self.motion_rates.enabled and ecg_valid and RATE_LOW <= heart_rate <= RATE_HIGH:
            return [readouts[0], self.motion_rates.fundamental(self.ekf, heart_rate)]
        return readouts

    def _update_position(self, position: list[float], dt: float) -> Status:
        ekf = self.ekf
        # the heartbeat's phase may be uncertain (the beat clock's spread): so is the position it predicts
        nu, S, MHt = ekf.position_innovation(position, self.phase_variance)
        self._projected = ekf.axes.projected
        if self.params.noise_preset == 1:  # the paper's filter: no gate, no disturbance detection
            ekf.update_position(nu, S, MHt)
            self.model_error.add(nu, S, dt)
            self.ahead_error.add(position, dt, self.params.prediction_horizon)
            self._check_convergence()
            return Status.TRACKING if self.converged else Status.CONVERGING
        if ekf.learn_noise and ekf.mahalanobis <= NOISE_GATE * self.params.gate_position:
            # beyond the gate, but not far: the noise may be larger than learned so far; far
            # beyond it, an outlier or a slip says nothing of the noise
            ekf.learn_position_noise(nu, S, dt)
        if ekf.gated():
            if ekf.mahalanobis <= NOISE_GATE * self.params.gate_position:
                self._taken = position  # near the gate: motion the model misfits, which the direct fit may follow
            self.rejected_for += dt
            self.model_error.skip()
            # A rejected position still counts toward unmodelled motion, clipped to the gate: a
            # slip that the gate keeps out shows as a run of same-sided innovations.
            scale = math.sqrt(self.params.gate_position / ekf.mahalanobis)
            inflation = self.detector.check([n * scale for n in nu], S, dt)
            if inflation is not None and self.converged:
                self._absorb(inflation)
            return Status.REJECTED
        self.rejected_for = 0.0
        self._taken = position
        ekf.update_position(nu, S, MHt)
        self.model_error.add(nu, S, dt)
        self.ahead_error.add(position, dt, self.params.prediction_horizon)
        self._check_convergence()
        inflation = self.detector.check(nu, S, dt)
        # while converging, unmodelled motion is the waveform not yet learned (or a beat that the
        # clock has not yet seen the like of), not a slip: E's variance is still wide anyway
        if inflation is not None and self.converged:
            self._absorb(inflation)
            return Status.DISTURBANCE
        return Status.TRACKING if self.converged else Status.CONVERGING

    def _absorb(self, inflation: np.ndarray) -> None:
        """Widen E's variance (and q's: moving over the curved surface turns the robot)."""
        ekf = self.ekf
        ekf.axes.inflate_position(inflation)
        if ekf.aperiodic is not None:  # unmodelled motion is E's: the aperiodic component takes none of it
            ekf.aperiodic.yield_to_position(ekf.axes)
        if self._projected is not None:  # E's inflation is H P H^T's too (H_E = 1)
            i0, i1, i2 = inflation.tolist()
            v0, v1, v2 = self._projected
            self._projected = [v0 + i0, v1 + i1, v2 + i2]
        displacement_sq = float(inflation.sum()) / self.params.disturbance_inflation if self.params.disturbance_inflation else 0.0
        ekf.quaternion.p += self.params.disturbance_quaternion * displacement_sq

    def _new_filter(self, position: list[float] | np.ndarray, quaternion: list[float],
                    rates: list[float]) -> FourierEKF:
        """A filter started from measurements (section III-A); the positions time its heart only
        once E has converged (`_beat_clock`)."""
        ekf = FourierEKF(self.params, np.asarray(position, dtype=float), quaternion, rates)
        ekf.time_heart_by_motion(False)
        return ekf

    def _restart(self, position: list[float] | np.ndarray, quaternion: list[float], readouts: list[float]) -> None:
        """Start the filter afresh from measurements (kept state where a measurement is unusable)."""
        old = self.ekf
        if not _usable_position(position):
            usable_E = float(np.abs(old.E).sum()) < POSITION_LIMIT
            position = old.E if usable_E else self.held_E
            if not float(np.abs(position).sum()) < POSITION_LIMIT:
                position = np.zeros(3)
        if not _usable_quaternion(quaternion):
            quaternion = old.quaternion.q if _usable_quaternion(old.quaternion.q) else [1.0, 0.0, 0.0, 0.0]
        estimates = _usable_rates([w / TWO_PI for w in old.frequencies.omega], DEFAULT_RATES)
        readouts = [readouts[0], readouts[1] / self.motion_rates.beat_ratio]  # the fundamentals
        self.ekf = self._new_filter(position, quaternion, _usable_rates(readouts, estimates))
        if old.aperiodic is not None:  # the aperiodic motion's level learned is the heart's: kept
            self.ekf.aperiodic.rate = list(old.aperiodic.rate)
        self.ekf.frequencies.motion_measured = list(old.frequencies.motion_measured)
        self.ekf.frequencies.motion_disagreement = list(old.frequencies.motion_disagreement)
        self.offsets = [PhaseOffset(cycle) for cycle in CYCLES]  # the new filter's phases start afresh
        # the beat clock is the ECG's alone: the filter's restart leaves it running, and it takes
        # over the new filter's phase
        self.clock_runs = False
        self.model_error.skip()  # the model error learned is the heart's: kept
        self.ahead_error.clear()  # the old filter's predictions are not the new one's
        self.walk_share.clear()  # the new filter's covariance starts afresh
        if self.direct is not None:
            self.direct.clear()
        self._projected = None  # the new filter's covariance: evaluated at the next outputs
        self.converged, self.rejected_for, self.unseen_for = False, 0.0, 0.0
        self.held_E = self.ekf.E.copy()

    def _cold_start(self, position: list[float], quaternion: list[float], readouts: list[float]) -> None:
        """After gate.cold_start_time without a position the model has drifted beyond resuming:
        everything the positions taught starts afresh, as at the first sample (the beat clock,
        the ECG's own, and a pending step request are kept)."""
        p = self.params
        self._restart(position, quaternion, readouts)
        self.detector = DisturbanceDetector(p.disturbance_time_constant, p.disturbance_threshold,
                                            p.disturbance_inflation)
        self.turn_detector = TurnDetector(p.disturbance_time_constant)
        self.motion_rates = MotionRates(p)
        self.model_error = ModelError()
        self.ahead_error = AheadError()

    def _check_convergence(self) -> None:
        if not self.converged:
            self.converged = float(self.ekf.axes.P[:, 0, 0].max()) < CONVERGED_STD**2

    def _fractions(self, picked: tuple[float, ...] | None = None) -> tuple[float, float]:
        """Cycle fractions psi_r, psi_c from the fundamentals on the phase axes (eq. 9-10); psi_r
        counts from end-expiration, which the fundamental's peak precedes or follows with an
        unequal I:E ratio (phase.fundamental_peak). `picked`: `_picks` of the filter now, where
        the caller has it."""
        s_r, c_r, s_c, c_c = _FUNDAMENTALS(self._picks(self.ekf.axes.flat) if picked is None else picked)
        phi_r, phi_c = self.ekf.phi
        return (cycle_fraction(phi_r, s_r, c_r) + self._resp_offset) % 1.0, cycle_fraction(phi_c, s_c, c_c)

    def _write_outputs(self, permitted: bool, command: bool, fractions: tuple[float, float],
                       picked: tuple[float, ...] | None = None, clock_live: bool | None = None,
                       dt: float = 0.0) -> bool:
        """Write every output by name; returns whether they are all finite. `picked`: `_picks` of
        the filter now, where the caller has it; `clock_live`: `_clock_live()`, where the caller has
        it; `dt`: the step's (F and F_ahead are then the direct predictor's blend), 0 without a step."""
        out, ekf, p = self.outputs, self.ekf, self.params
        if picked is None:
            picked = self._picks(ekf.axes.flat)
        F0, F1, F2 = ekf.readout[0]
        R0, R1, R2 = ekf.respiration()
        E0, E1, E2, V0, V1, V2 = picked[13:]
        C0, C1, C2 = F0 - E0 - R0, F1 - E1 - R1, F2 - E2 - R2
        if not self.converged:
            E0, E1, E2 = self.held_E.tolist()
        qw, qx, qy, qz = ekf.quaternion.q
        A0, A1, A2 = ahead(ekf, p.prediction_horizon)
        if self.direct is not None and dt > 0.0 and self.direct.configure(dt, p.prediction_horizon):
            self.direct.noise = ekf.position_variance
            F0, F1, F2, A0, A1, A2 = self.direct.forecast(self._taken, [F0, F1, F2, A0, A1, A2], picked[13:16])
        out["E.x"], out["E.y"], out["E.z"] = E0, E1, E2
        out["F.x"], out["F.y"], out["F.z"] = F0, F1, F2
        out["R.x"], out["R.y"], out["R.z"] = R0, R1, R2
        out["C.x"], out["C.y"], out["C.z"] = C0, C1, C2
        out["Edot.x"], out["Edot.y"], out["Edot.z"] = V0, V1, V2
        out["q.w"], out["q.x"], out["q.y"], out["q.z"] = qw, qx, qy, qz
        out["F_ahead.x"], out["F_ahead.y"], out["F_ahead.z"] = A0, A1, A2
        resp, cardiac = fractions
        omega_r, omega_c = ekf.frequencies.omega
        # A NaN or inf in the state shows here; one in the covariance reaches the state in one update.
        finite = math.isfinite(E0 + E1 + E2 + F0 + F1 + F2 + R0 + R1 + R2 + C0 + C1 + C2 + V0 + V1 + V2
                               + qw + qx + qy + qz + A0 + A1 + A2 + resp + cardiac + omega_r + omega_c)
        out["resp_phase"] = respiration_phase(resp, p.respiration_ie_ratio)
        out["cardiac_phase"] = cardiac
        out["resp_rate_est"] = resp_rate = omega_r / TWO_PI
        live = self._clock_live() if clock_live is None else clock_live
        out["heart_rate_est"] = heart_rate = self._heart_rate(live, omega_c)
        out["step_permitted"] = permitted
        out["step_command"] = command
        out["status"] = int(self.status)
        resp_offset, cardiac_offset = self.offsets
        out["resp_phase_from_ventilator"] = resp_offset.physiological(resp_rate)
        out["cardiac_phase_from_ecg"] = live or cardiac_offset.physiological(heart_rate)
        self._write_deviations(live, picked, A0, A1, A2)
        return finite

    def _heart_rate(self, live: bool, omega_c: float) -> float:
        """heart_rate_est [Hz]. While the beat clock times the heart: with a readout a beat late
        (ecg.rr_interval), the rate of the clock's beat (the filter's follows the readout, the last
        beat's); with the readout stopped, that of the clock's predicted beat (the motion's pitch
        sees a change of the rate only once its window has; the beat's own rate, 1 / the time
        since its R wave once that outlasts the prediction, jitters with the R waves' sampling).
        Else the readout's or the motion's (`MotionRates.heart_rate`)."""
        read = self.ekf.frequencies.live[CARDIAC]
        if live and self.params.ecg_rr_interval:
            return self.beat.rate()
        if live and not read:
            return 1.0 / self.beat.predicted
        return self.motion_rates.heart_rate(omega_c / TWO_PI, read)

    def _write_deviations(self, live: bool, picked: tuple[float, ...], A0: float, A1: float, A2: float) -> None:
        """The outputs' standard deviations (estimator_fmu.uncertainty, eq. 1-4 there). H P H^T is
        this step's position innovation's (before its update, which takes it down by the gain's
        share, K h = h^2 / S, a few per cent: the deviation errs wide), carried over the
        prediction; without an innovation this step, evaluated. Respiration's phase is its
        coefficients' (the positions time the heart alone, `FourierEKF.time_heart_by_motion`),
        and its frequency's variance over the horizon (g_r^2 h^2 P_w,r, below 1e-4 mm2) is left out."""
        out, ekf, p, sqrt = self.outputs, self.ekf, self.params, math.sqrt
        frequencies, h, clock = ekf.frequencies, p.prediction_horizon, self.phase_variance
        P0, P1, P2 = self._projected or projected(ekf.axes.P, ekf.H)
        # the heart's phase variance now and one horizon on: the beat clock's while it runs
        wr, wc = frequencies.P
        if self.clock_runs:
            vc, vc_h = clock, self.clock_variance_ahead
        elif frequencies.follows_motion(1):
            vc, cc = frequencies.phase_variance[1], frequencies.cross[1]
            vc_h = vc + h * (2.0 * cc + h * wc)
        else:
            vc, vc_h = 0.0, h * h * wc
        (c0, c1, c2), (a0, a1, a2) = ekf.readout[3], ekf.readout[5]  # dF/dphi_c now and at F_ahead's phase
        c0, c1, c2, a0, a1, a2 = c0 * c0, c1 * c1, c2 * c2, a0 * a0, a1 * a1, a2 * a2
        r = ekf.position_variance
        r0, r1, r2 = r if ekf.learn_noise else (r, r, r)
        # the model errors (eq. 2-3), shrunk by their sampling noise (eq. 7)
        k = self.model_error.sampling
        S0, S1, S2 = P0 + r0 + c0 * vc, P1 + r1 + c1 * vc, P2 + r2 + c2 * vc
        u0, u1, u2 = self.model_error.mean
        u0, u1, u2 = shrunk(u0, u1, u2, k * S0 * S0, k * S1 * S1, k * S2 * S2)
        out["F_std.x"], out["F_std.y"], out["F_std.z"] = sqrt(S0 - r0 + u0), sqrt(S1 - r1 + u1), sqrt(S2 - r2 + u2)
        # F_ahead's: the model error grown over the horizon, W - r (eq. 3, 5, 7), and the frame's (eq. 6)
        V0, V1, V2 = P0 + a0 * vc_h, P1 + a1 * vc_h, P2 + a2 * vc_h
        if self.direct is not None:  # F_ahead is the blend: the covariance's share scales by its error
            _, _, _, k0, k1, k2 = self.direct.variance_scales
            V0, V1, V2 = V0 * k0, V1 * k1, V2 * k2
        self.ahead_error.write((A0, A1, A2, V0, V1, V2))
        w0, w1, w2 = self.ahead_error.predictive
        k = self.ahead_error.sampling
        d0, d1, d2 = V0 + w0, V1 + w1, V2 + w2  # E d^2
        g0, g1, g2 = shrunk(w0 - r0, w1 - r1, w2 - r2, k * d0 * d0, k * d1 * d1, k * d2 * d2)
        out["F_ahead_std.x"], out["F_ahead_std.y"], out["F_ahead_std.z"] = (
            sqrt(V0 + u0 + g0), sqrt(V1 + u1 + g1), sqrt(V2 + u2 + g2))
        out["F_ahead_predictive_std.x"], out["F_ahead_predictive_std.y"], out["F_ahead_predictive_std.z"] = (
            sqrt(V0 + (w0 if w0 > 0.0 else 0.0)), sqrt(V1 + (w1 if w1 > 0.0 else 0.0)), sqrt(V2 + (w2 if w2 > 0.0 else 0.0)))
        if self.direct is not None:  # F is the blend: its deviation scales by the blend's error
            k0, k1, k2 = self.direct.scales[:3]
            out["F_std.x"], out["F_std.y"], out["F_std.z"] = out["F_std.x"] * k0, out["F_std.y"] * k1, out["F_std.z"] * k2
        e0, e1, e2, ss_r, sc_r, cc_r, s_r, c_r, ss_c, sc_c, cc_c, s_c, c_c = picked[:13]
        a0, a1, a2 = self.walk_share.step(e0, e1, e2, ekf)  # the walk's share of P[E, E] (eq. 9)
        if self.converged:
            drift = self._drift_variance
            out["E_std.x"], out["E_std.y"], out["E_std.z"] = (
                sqrt(e0 - 0.5 * a0 + drift), sqrt(e1 - 0.5 * a1 + drift), sqrt(e2 - 0.5 * a2 + drift))
        else:  # E holds the first position: the prior of its distance from E
            out["E_std.x"] = out["E_std.y"] = out["E_std.z"] = p.init_position_std
        # the phases: the fundamentals' angles on the phase axes (eq. 4); the beat clock's own
        out["resp_phase_std"] = phase_std(ss_r, sc_r, cc_r, s_r, c_r, 0.0)
        out["cardiac_phase_std"] = sqrt(clock) / TWO_PI if self.clock_runs else phase_std(ss_c, sc_c, cc_c, s_c, c_c, vc)
        out["resp_rate_std"] = sqrt(wr) / TWO_PI
        out["heart_rate_std"] = (self.clock_rate_std if live and (p.ecg_rr_interval or not frequencies.live[1]) else
                                 self.motion_rates.heart_rate_std(sqrt(wc) / TWO_PI, frequencies.live[1]))
        if self.unseen_for > 0.0 or self.coasting.start is not None:
            self.coasting.apply(out, ekf.axes.P, self.unseen_for > 0.0, ekf.aperiodic)


def _direct_predictor(params: EstimatorParameters) -> DirectPredictor | None:
    """The direct predictor of F and F_ahead (estimator_fmu.direct), where it is on: never in the
    paper's filter (noise.preset 1)."""
    if not params.prediction_direct or params.noise_preset == 1:
        return None
    p = params
    return DirectPredictor(p.prediction_direct_lags, p.prediction_direct_lag_spacing, p.prediction_direct_fit_spacing,
                           p.prediction_direct_memory, p.prediction_direct_prior, p.prediction_direct_blend_time)


def can_start(inputs: dict) -> bool:
    """Whether the inputs hold a tracker sample to start the filter from: marked valid, a
    finite position within POSITION_LIMIT and a usable quaternion."""
    position = [float(inputs[n]) for n in ("tracker.x", "tracker.y", "tracker.z")]
    quaternion = [float(inputs[n]) for n in ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")]
    return bool(inputs.get("tracker.valid", True)) and _usable_position(position) and _usable_quaternion(quaternion)


def _usable_position(position: list[float]) -> bool:
    """Finite and within POSITION_LIMIT (one chained sum: NaN and inf fail the comparison)."""
    return abs(position[0]) + abs(position[1]) + abs(position[2]) < POSITION_LIMIT


def _usable_rates(rates: list[float], fallback: list[float] | tuple[float, float]) -> list[float]:
    """Each rate where it is physiological (RATE_LOW..RATE_HIGH Hz), else the fallback's."""
    return [float(r) if RATE_LOW <= r <= RATE_HIGH else float(f) for r, f in zip(rates, fallback)]


def _usable_quaternion(q: list[float]) -> bool:
    """Finite and not far from the unit sphere (q and -q alike; a scaled q is renormalized):
    a NaN or inf component makes the squared norm NaN or inf, which fails the comparison."""
    return 0.25 < q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] < 4.0


def _wire_speed(inputs: dict) -> float:
    """U = (vL + vR) / 2 (eq. 5); 0 where either speed is no measurement (beyond DRIVE_SPEED_LIMIT,
    NaN included)."""
    left, right = inputs["drive.vL"], inputs["drive.vR"]
    if not (-DRIVE_SPEED_LIMIT <= left <= DRIVE_SPEED_LIMIT and -DRIVE_SPEED_LIMIT <= right <= DRIVE_SPEED_LIMIT):
        return 0.0
    return 0.5 * (left + right)


def _measurements(inputs: dict) -> tuple[list[float], list[float], list[float]]:
    position = [float(inputs["tracker.x"]), float(inputs["tracker.y"]), float(inputs["tracker.z"])]
    quaternion = [float(inputs["tracker.qw"]), float(inputs["tracker.qx"]), float(inputs["tracker.qy"]),
                  float(inputs["tracker.qz"])]
    rates = [float(inputs["resp_rate"]), float(inputs["heart_rate"])]
    return position, quaternion, rates
