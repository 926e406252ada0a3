"""The estimator component: EKF, phases, synchronizer and status, stepped with named signals."""
from __future__ import annotations

import math

import numpy as np

from .disturbance import DisturbanceDetector
from .ekf import TWO_PI, FourierEKF
from .interface import OUTPUT_NAMES
from .parameters import EstimatorParameters
from .phase import cycle_fraction, fundamental_peak, respiration_phase
from .prediction import ahead, check_horizon
from .status import CONVERGED_STD, Status
from .stopped_readouts import StoppedReadouts
from .synchronizer import Synchronizer, cardiac_arc, respiration_arc

_VECTOR_OUTPUTS = OUTPUT_NAMES[:OUTPUT_NAMES.index("F_ahead.z") + 1]  # E, F, R, C, Edot, q, F_ahead


class Estimator:
    """Initialize with the inputs at the start time; `step(inputs, dt)` uses inputs at t
    and leaves `outputs` at t + dt (the filter's prediction given measurements up to t).

    While converging, E and respiration are barely separable (over the first second the
    filter's own standard deviation of E is about 2 mm), so the E output holds the first
    tracker position, moved by the drive wires, until the filter's standard deviation of
    E is below CONVERGED_STD on every axis; then it reports the filter's E. F, R and C are
    the filter's throughout.
    """

    def __init__(self, params: EstimatorParameters, inputs: dict) -> None:
        params.validate()
        self.params = params
        position, quaternion, rates = _measurements(inputs)
        self.ekf = FourierEKF(params, position, quaternion, rates)
        self.synchronizer = Synchronizer(
            respiration_arc(params.window_resp_lower, params.window_resp_upper, params.respiration_ie_ratio),
            cardiac_arc(params.window_cardiac_lower, params.window_cardiac_upper),
            params.onset_delay, params.window_margin, params.synchronize)
        self.detector = DisturbanceDetector(params.disturbance_time_constant, params.disturbance_threshold,
                                            params.disturbance_inflation)
        self._resp_offset = fundamental_peak(params.respiration_ie_ratio)
        self.stopped_readouts = StoppedReadouts(params.harmonics(), params.rate_search and params.noise_preset == 0)
        self.converged = False
        self.held_E = self.ekf.E.copy()  # the E reported while converging
        self.rejected_for = 0.0  # time since the last accepted position [s]
        self.status = Status.CONVERGING
        self.outputs: dict[str, float | bool | int] = dict.fromkeys(OUTPUT_NAMES, 0.0)
        self._write_outputs(False, False, self._fractions())

    def step(self, inputs: dict, dt: float) -> None:
        check_horizon(self.params.prediction_horizon)  # tunable: before any state changes
        position, quaternion, rates = _measurements(inputs)
        valid = bool(inputs.get("tracker.valid", True))
        position_ok = valid and math.isfinite(inputs["tracker.x"] + inputs["tracker.y"] + inputs["tracker.z"])
        quaternion_ok = valid and _usable_quaternion(quaternion)
        status = self._update_position(position, dt) if position_ok else Status.COASTING
        if status == Status.REJECTED and self.rejected_for >= self.params.gate_reinit_time:
            self._restart(position, quaternion, rates)
            status = Status.RESTARTED
        if quaternion_ok:
            self.ekf.update_quaternion(quaternion)
        read = self.ekf.update_rates(
            rates, [bool(inputs.get("ventilator.valid", True)), bool(inputs.get("ecg.valid", True))], dt)
        front_free = not inputs["suction.front"]
        if position_ok and self.converged and not (read[0] and read[1] and self.stopped_readouts.idle):
            self.stopped_readouts.step(self.ekf, self.outputs, position, read, dt, counts=not front_free)
        wire_speed = 0.5 * (inputs["drive.vL"] + inputs["drive.vR"])
        self.ekf.predict(dt, wire_speed, front_free)
        if front_free:
            if not self.converged:
                self.held_E += dt * self.ekf.Edot
            self.stopped_readouts.moved(dt * self.ekf.Edot)
            status = max(status, Status.STEPPING)
        fractions = self._fractions()
        omega = self.ekf.frequencies.omega
        permitted = self.synchronizer.permitted(*fractions, omega[0] / TWO_PI, omega[1] / TWO_PI)
        idle = bool(inputs["suction.front"]) and bool(inputs["suction.back"])
        command = self.synchronizer.command(bool(inputs["step_request"]), idle, permitted)
        self.status = status
        if not self._write_outputs(permitted, command, fractions):
            # A NaN or inf in the state or the covariance shows in the outputs within one step.
            self._restart(position, quaternion, rates)  # from these measurements where usable
            self.status = Status.RESTARTED
            self._write_outputs(False, False, self._fractions())

    def _update_position(self, position: np.ndarray, dt: float) -> Status:
        ekf = self.ekf
        nu, S, PHt = ekf.position_innovation(position)
        if self.params.noise_preset == 1:  # the paper's filter: no gate, no disturbance detection
            ekf.update_position(nu, S, PHt)
            self._check_convergence()
            return Status.TRACKING if self.converged else Status.CONVERGING
        nu_list, S_list = nu.tolist(), S.tolist()
        (n0, n1, n2), (s0, s1, s2) = nu_list, S_list
        distance = n0 * n0 / s0 + n1 * n1 / s1 + n2 * n2 / s2
        if distance > self.params.gate_position:
            self.rejected_for += dt
            # A rejected position still counts toward unmodelled motion, clipped to the gate: a
            # slip that the gate keeps out shows as a run of same-sided innovations.
            scale = math.sqrt(self.params.gate_position / distance)
            inflation = self.detector.check([n * scale for n in nu_list], S_list, dt)
            if inflation is not None:
                self._absorb(inflation)
            return Status.REJECTED
        self.rejected_for = 0.0
        ekf.update_position(nu, S, PHt)
        self._check_convergence()
        inflation = self.detector.check(nu_list, S_list, dt)
        if inflation is not None:
            self._absorb(inflation)
            return Status.DISTURBANCE
        return Status.TRACKING if self.converged else Status.CONVERGING

    def _absorb(self, inflation: np.ndarray) -> None:
        """Widen E's variance (and q's: moving over the curved surface turns the robot)."""
        ekf = self.ekf
        ekf.axes.inflate_position(inflation)
        displacement_sq = float(inflation.sum()) / self.params.disturbance_inflation if self.params.disturbance_inflation else 0.0
        ekf.quaternion.p += self.params.disturbance_quaternion * displacement_sq

    def _restart(self, position: np.ndarray, quaternion: list[float], rates: list[float]) -> None:
        """Start the filter afresh from measurements (kept state where a measurement is unusable)."""
        old = self.ekf
        if not all(map(math.isfinite, position)):
            position = old.E if np.all(np.isfinite(old.E)) else self.held_E
        if not _usable_quaternion(quaternion):
            quaternion = old.quaternion.q if all(map(math.isfinite, old.quaternion.q)) else [1.0, 0.0, 0.0, 0.0]
        rates = [r if math.isfinite(r) and r > 0.0 else (w / TWO_PI if math.isfinite(w) else default)
                 for r, w, default in zip(rates, old.frequencies.omega, (0.25, 1.16))]
        self.ekf = FourierEKF(self.params, np.asarray(position, dtype=float), quaternion, rates)
        self.converged, self.rejected_for = False, 0.0
        self.held_E = self.ekf.E.copy()

    def _check_convergence(self) -> None:
        if not self.converged:
            self.converged = float(self.ekf.axes.P[:, 0, 0].max()) < CONVERGED_STD**2

    def _fractions(self) -> tuple[float, float]:
        """Cycle fractions psi_r, psi_c from the fundamentals on the phase axes (eq. 9-10); psi_r
        counts from end-expiration, which the fundamental's peak precedes or follows with an
        unequal I:E ratio (phase.fundamental_peak)."""
        p, ekf = self.params, self.ekf
        resp = (cycle_fraction(ekf.phi[0], *ekf.fundamental("respiration", p.phase_axis_respiration))
                + self._resp_offset) % 1.0
        cardiac = cycle_fraction(ekf.phi[1], *ekf.fundamental("cardiac", p.phase_axis_cardiac))
        return resp, cardiac

    def _write_outputs(self, permitted: bool, command: bool, fractions: tuple[float, float]) -> bool:
        """Write every output; returns whether they are all finite."""
        out, ekf = self.outputs, self.ekf
        F, respiration = ekf.position_and_respiration()
        cardiac = F - ekf.E - respiration
        E = ekf.E if self.converged else self.held_E
        values = (E.tolist() + F.tolist() + respiration.tolist() + cardiac.tolist() + ekf.Edot.tolist()
                  + ekf.quaternion.q + ahead(ekf, self.params.prediction_horizon))
        out.update(zip(_VECTOR_OUTPUTS, values))
        # A NaN or inf in the state shows here; one in the covariance reaches the state in one update.
        finite = math.isfinite(sum(values) + fractions[0] + fractions[1])
        resp, cardiac_fraction = fractions
        out["resp_phase"] = respiration_phase(resp, self.params.respiration_ie_ratio)
        out["cardiac_phase"] = cardiac_fraction
        out["resp_rate_est"] = float(ekf.frequencies.omega[0] / TWO_PI)
        out["heart_rate_est"] = float(ekf.frequencies.omega[1] / TWO_PI)
        out["step_permitted"] = permitted
        out["step_command"] = command
        out["status"] = int(self.status)
        return finite


def _usable_quaternion(q: list[float]) -> bool:
    """Finite and not far from the unit sphere (q and -q alike; a scaled q is renormalized)."""
    if not all(map(math.isfinite, q)):
        return False
    return 0.25 < q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] < 4.0


def _measurements(inputs: dict) -> tuple[np.ndarray, list[float], list[float]]:
    position = np.array([inputs["tracker.x"], inputs["tracker.y"], inputs["tracker.z"]], dtype=float)
    quaternion = [float(inputs[n]) for n in ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")]
    rates = [float(inputs["resp_rate"]), float(inputs["heart_rate"])]
    return position, quaternion, rates
