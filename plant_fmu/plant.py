"""The physiological motion phantom with HeartLander on it, as one stepped model.

The tracked position is (section II-B, eq. 1-3 of the paper)

    F(t) = E(t) + R(t) + C(t) (+ D(t))

with E the front foot's location on the stationary heart, R the respiration slide's
displacement along y and C the cardiac motion of the surface at E. Beyond the phantom
(the porcine preset), R also holds travel along x and z and the displacement of E by
the heart's respiratory rotation, which turns C and the sensor too (plant_fmu.
respiration), and D is a slow drift of the whole heart (plant_fmu.drift). C is the
phantom's five harmonics (plant_fmu.heartbeat) or a physiological template (plant_fmu.
template), R's axes may each have their own phase (plant_fmu.respiration). The ECG and
the ventilator are devices (plant_fmu.monitors) driven by the cycles' events. Every
output is kept in `outputs`, under the names of the FMU interface.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.parameters import declared
from fmu_common.phase import respiration_phase
from fmu_common.quaternion import from_matrix, turn_about_x
from fmu_common.state import Field, StateSchema, nested, part, prefixed

from .cycles import CycleClock, respiration_displacement
from .drift import Drift
from .faults import TrackerFaults, rate_factor
from .heartbeat import Heartbeat
from .interface import OUTPUT_NAMES
from .joystick import Joystick
from .monitors import ECG, Ventilator
from .parameters import PlantParameters
from .respiration import RespiratoryMotion, axis_offsets, axis_phases, rotate_vector
from .robot import GaitPhase, Robot
from .sensors import Tracker
from .surface import Ellipsoid, cross, frame_matrix
from .template import TemplateHeartbeat, systole_share
from .tracker_noise import FieldBias, StudentStream

# Outputs are written by name, several per line from an unpacked sequence: in CPython 3.11 a
# store costs a fifth of what `dict.update(zip(names, values))` costs for three names.

STATE_VERSION = 1  # of Plant.state_schema: a change of its fields is a new version


def factor_range(p: PlantParameters, cycle: str) -> tuple[float, float]:
    """The range of a cycle's rate factor (plant_fmu.faults.rate_factor: a step times a ramp, the
    heart's with its sinus arrhythmia), from the ranges the parameters declare."""
    meta = {m["name"]: m for _, m in declared(p)}
    step, ramp = meta[f"{cycle}.step_factor"], meta[f"{cycle}.ramp_factor"]
    low, high = min(1.0, step["low"] * ramp["low"]), max(1.0, step["high"] * ramp["high"])
    if cycle == "cardiac":
        rsa = meta["cardiac.rsa"]["high"]
        low, high = low * (1.0 - rsa), high * (1.0 + rsa)
    return low, high


def slip_times(p: PlantParameters) -> tuple[float, ...]:
    """`slip.count` slips from `slip.time`, `slip.interval` apart (none for a negative time)."""
    if p.slip_time < 0.0:
        return ()
    return tuple(p.slip_time + k * p.slip_interval for k in range(p.slip_count))


class Plant:
    """Advance with `step(dt, step_command)`; read `outputs` (values at the current time).

    Parameters
    ----------
    params : PlantParameters
        Every parameter, by the FMU's names (`plant_fmu.parameters`); validated first.
    start_time : float
        The time of the first outputs [s].
    """

    def __init__(self, params: PlantParameters, start_time: float = 0.0) -> None:
        params.validate()
        self.params = params
        self.time = start_time
        # one stream per source of randomness; the first eight are those of the phantom alone
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(params.seed).spawn(12)]
        self.respiration = CycleClock(params.respiration_frequency, params.respiration_variability,
                                      streams[0], params.respiration_start_phase)
        self.cardiac = CycleClock(params.cardiac_frequency, params.cardiac_variability,
                                  streams[1], params.cardiac_start_phase, params.cardiac_ectopic_probability,
                                  params.cardiac_variability_correlation, params.cardiac_electromechanical_delay)
        self.heartbeat = (TemplateHeartbeat if params.cardiac_template else Heartbeat)(params.cardiac_amplitude)
        center = [params.heart_center_x, params.heart_center_y, params.heart_center_z]
        self.surface = Ellipsoid(np.array(center), np.array([params.heart_radius_x, params.heart_radius_y,
                                                             params.heart_radius_z]))
        self.motion = RespiratoryMotion(params.respiration_amplitude, params.respiration_travel_x,
                                        params.respiration_travel_z, params.respiration_rotation, center)
        self.drift = Drift(params.drift_amplitude, params.drift_time_constant, streams[7]) \
            if params.drift_amplitude > 0.0 else None
        self._moving_heart = self.drift is not None or not self.motion.planar
        self.robot = self._make_robot(params)
        self.joystick = Joystick(params.operator_step_interval, params.operator_start_time,
                                 params.operator_jitter, streams[2], params.operator_steps)
        self.tracker = Tracker(
            (params.tracker_position_noise_x, params.tracker_position_noise_y, params.tracker_position_noise_z),
            params.tracker_orientation_noise, streams[3],
            StudentStream(streams[10], params.tracker_noise_dof) if params.tracker_noise_dof > 0.0 else None,
            FieldBias(params.tracker_field_bias, params.tracker_field_bias_length, streams[11])
            if params.tracker_field_bias > 0.0 else None)
        self.ventilator = Ventilator(params, streams[9], streams[4], self.time, self.respiration.frequency)
        self.ecg = ECG(params, streams[8], streams[5], self.time, self.cardiac.frequency)
        self.faults = TrackerFaults(params, streams[6])
        self._rates_change = max(params.respiration_step_time, params.respiration_ramp_time,
                                 params.cardiac_step_time, params.cardiac_ramp_time) >= 0.0 or params.cardiac_rsa > 0.0
        self.last_command = False
        self.outputs: dict[str, float | bool | int] = dict.fromkeys(OUTPUT_NAMES, 0.0)
        self._pose_moves = -1
        self.joystick.update(self.time)
        self._sample()

    def _make_robot(self, p: PlantParameters) -> Robot:
        azimuth, elevation = math.radians(p.robot_azimuth), math.radians(p.robot_elevation)
        location = self.surface.point(azimuth, elevation)
        normal = self.surface.normal(location)
        # Heading angle measured in the tangent plane from the projected +x toward +y.
        east = np.array([math.cos(azimuth), 0.0, -math.sin(azimuth)])
        north = cross(normal, east)
        heading = math.radians(p.robot_heading)
        durations = {
            GaitPhase.RELEASE_FRONT: p.robot_release_time,
            GaitPhase.EXTEND: p.robot_step_duration,
            GaitPhase.ATTACH_FRONT: p.robot_attach_time,
            GaitPhase.RELEASE_BACK: p.robot_attach_time,
            GaitPhase.RETRACT: p.robot_retract_duration,
            GaitPhase.ATTACH_BACK: p.robot_attach_time,
        }
        return Robot(self.surface, location, math.cos(heading) * east + math.sin(heading) * north,
                     p.robot_step_length, math.radians(p.robot_turn_angle), p.robot_wire_spacing,
                     durations, (slip_times(p), p.slip_distance, p.slip_duration, p.slip_direction))

    def step(self, dt: float, step_command: bool) -> None:
        """Advance from the current time by dt with the step command held over the interval.

        A rising edge of the command starts a step if none is under way; with
        `operator.direct` a pending request starts one, too (no synchronizer in the loop).
        """
        edge = step_command and not self.last_command
        direct = self.params.operator_direct and self.joystick.pending
        if (edge or direct) and self.robot.command():
            self.joystick.served(self.time + self.params.robot_release_time)  # the interval runs from the onset
        self.last_command = step_command
        self.robot.advance(self.time, dt)
        respiration, cardiac = self.respiration, self.cardiac
        respiration.advance(dt)
        cardiac.advance(dt)
        if self.drift is not None:
            self.drift.advance(dt)
        start, self.time = self.time, self.time + dt
        if self._rates_change:
            self._change_rates(self.params)
        self.ventilator.update(start, dt, respiration.events, respiration.frequency)
        self.ecg.update(start, dt, cardiac.events, cardiac.frequency)
        self.joystick.update(self.time)
        self._sample()

    def _change_rates(self, p: PlantParameters) -> None:
        self.respiration.set_factor(rate_factor(self.time, p.respiration_step_time, p.respiration_step_factor,
                                                p.respiration_ramp_time, p.respiration_ramp_duration,
                                                p.respiration_ramp_factor))
        sinus_arrhythmia = 1.0 + p.cardiac_rsa * math.sin(2.0 * math.pi * self.respiration.fraction)
        self.cardiac.set_factor(sinus_arrhythmia * rate_factor(
            self.time, p.cardiac_step_time, p.cardiac_step_factor, p.cardiac_ramp_time, p.cardiac_ramp_duration,
            p.cardiac_ramp_factor))

    def _sample(self) -> None:
        """Compute every output at the current time."""
        p, out, robot = self.params, self.outputs, self.robot
        fraction = self.respiration.fraction
        theta_r = respiration_phase(fraction, p.respiration_ie_ratio)
        theta_c = self.cardiac.fraction
        if self._pose_moves != robot.moves:  # the pose changes only while the front foot moves
            self._pose_moves = robot.moves
            self._pose = robot.location.tolist()
            self._quaternion = from_matrix(frame_matrix(robot.heading, robot.normal)).tolist()
            u = self.surface.normalized(robot.location)
            self._local = self.heartbeat.locate(u)
            self._resp_offsets = axis_offsets(u) if p.respiration_offsets else None
            out["truth.E.x"], out["truth.E.y"], out["truth.E.z"] = self._pose
            out["truth.qw"], out["truth.qx"], out["truth.qy"], out["truth.qz"] = self._quaternion
        share = systole_share(self.cardiac.cycle_frequency, p.cardiac_frequency, p.cardiac_systole_slope) \
            if p.cardiac_template else 0.0
        cardiac = self.heartbeat.displacement(theta_c, share, self._local)
        thetas = (theta_r, theta_r, theta_r) if self._resp_offsets is None else \
            axis_phases(fraction, self._resp_offsets, p.respiration_ie_ratio)
        E = self._pose
        if self._moving_heart:
            position, respiration, cardiac, quaternion = self._moved_heart(theta_r, thetas, E, cardiac)
        else:
            resp_y = respiration_displacement(thetas[1], p.respiration_amplitude)
            position = [E[0] + cardiac[0], E[1] + resp_y + cardiac[1], E[2] + cardiac[2]]
            respiration, quaternion = (0.0, resp_y, 0.0), self._quaternion
        tracker = self.tracker
        measured_position, measured_q = tracker.measure(position, quaternion)
        valid = True
        if self.faults.active:  # else apply() passes the sample through: the call is spared
            measured_position, measured_q, valid = self.faults.apply(self.time, measured_position, measured_q)
        out["tracker.x"], out["tracker.y"], out["tracker.z"] = measured_position
        out["tracker.qw"], out["tracker.qx"], out["tracker.qy"], out["tracker.qz"] = measured_q
        out["tracker.valid"] = valid
        out["truth.dropout"], out["truth.outlier"], out["truth.q_glitch"] = (
            self.faults.dropout, self.faults.outlier, self.faults.glitch)
        distortion, bias = self.faults.distortion, tracker.bias
        out["truth.distortion.x"], out["truth.distortion.y"], out["truth.distortion.z"] = (
            distortion[0] + bias[0], distortion[1] + bias[1], distortion[2] + bias[2])
        out["truth.F.x"], out["truth.F.y"], out["truth.F.z"] = position
        out["truth.C.x"], out["truth.C.y"], out["truth.C.z"] = cardiac
        out["truth.R.x"], out["truth.R.y"], out["truth.R.z"] = respiration
        ventilator, ecg = self.ventilator, self.ecg
        out["resp_rate"], out["heart_rate"] = ventilator.resp_rate, ecg.heart_rate
        out["ventilator.valid"], out["ecg.valid"] = ventilator.readout.valid, ecg.valid
        out["ecg.r_wave"], out["ecg.r_wave_valid"] = ecg.r_wave, ecg.detector.valid
        out["ventilator.inspiration"], out["ventilator.inspiration_valid"] = (
            ventilator.inspiration, ventilator.detector.valid)
        out["truth.r_wave"], out["truth.inspiration"] = bool(self.cardiac.events), bool(self.respiration.events)
        out["drive.vL"], out["drive.vR"] = robot.wire_velocities()
        out["suction.front"] = robot.front_attached
        out["suction.back"] = robot.back_attached
        out["step_request"] = self.joystick.pending
        out["truth.resp_phase"] = theta_r
        out["truth.cardiac_phase"] = theta_c
        out["truth.motion_resp_phase"] = thetas[1]
        out["truth.motion_cardiac_phase"] = self.heartbeat.motion_phase(theta_c, share, self._local)
        out["truth.resp_rate"] = self.respiration.frequency
        out["truth.heart_rate"] = self.cardiac.frequency
        out["truth.stepping"] = not robot.idle
        out["truth.slipping"] = robot.slipping
        out["truth.step_count"] = robot.step_count
        out["truth.gait_phase"] = int(robot.phase)
        out["truth.ectopic"] = self.cardiac.ectopic

    # --- state (fmu_common.state) ---------------------------------------------------------------
    # The true state: the time, the cycles' phases and rates, the gait and the front foot's place,
    # the drift, the operator's requests, the devices' held readings and scheduled events, every
    # random stream. The rest is built from the parameters (the heart, the field bias, the slips)
    # or recomputed (the pose's caches, at the next step, which writes E and q as they were); the
    # outputs are the FMU's to save.
    def _parts(self) -> dict[str, object]:
        parts = {"robot.": self.robot, "joystick.": self.joystick, "tracker.": self.tracker,
                 "ventilator.": self.ventilator, "ecg.": self.ecg, "faults.": self.faults}
        if self.drift is not None:
            parts["drift."] = self.drift
        return parts

    def state_schema(self) -> StateSchema:
        """The fields of `state`, with the bounds the parameters give (the cycles' rates)."""
        p = self.params
        fields = [Field("time", "float"), Field("last_command", "bool"),
                  *prefixed("respiration.", self.respiration.state_fields(factor_range(p, "respiration"))),
                  *prefixed("cardiac.", self.cardiac.state_fields(factor_range(p, "cardiac")))]
        for prefix, owner in self._parts().items():
            fields += prefixed(prefix, owner.state_fields())
        return StateSchema("Plant", STATE_VERSION, tuple(fields))

    def state(self) -> dict[str, object]:
        values = {"time": self.time, "last_command": self.last_command,
                  **nested("respiration.", self.respiration.state()), **nested("cardiac.", self.cardiac.state())}
        for prefix, owner in self._parts().items():
            values.update(nested(prefix, owner.state()))
        return values

    def load_state(self, values: dict[str, object]) -> None:
        """Set the true state (values that passed `state_schema().check`) on a plant built from the
        same parameters; the caches follow. StateError for a front foot off the surface."""
        self.time, self.last_command = values["time"], values["last_command"]
        self.respiration.load_state(part("respiration.", values))
        self.cardiac.load_state(part("cardiac.", values))
        for prefix, owner in self._parts().items():
            owner.load_state(part(prefix, values))
        self._pose_moves = -1  # the pose's caches follow at the next step

    def _moved_heart(self, theta_r: float, thetas: list[float], E: list[float], cardiac: list[float]):
        """F, R, C and the sensor's q on a heart that translates on three axes, turns and drifts."""
        motion = self.motion
        translation = motion.translation(thetas)
        alpha = motion.angle(theta_r)
        quaternion = self._quaternion
        if alpha != 0.0:
            turned = motion.rotate(E, alpha)
            translation = [t + a - e for t, a, e in zip(translation, turned, E)]
            cardiac = rotate_vector(cardiac, alpha)
            quaternion = turn_about_x(quaternion, alpha)
            out = self.outputs
            out["truth.qw"], out["truth.qx"], out["truth.qy"], out["truth.qz"] = quaternion
        drift = self.drift.value if self.drift is not None else (0.0, 0.0, 0.0)
        self.outputs["truth.drift.x"], self.outputs["truth.drift.y"], self.outputs["truth.drift.z"] = drift
        position = [e + r + c + d for e, r, c, d in zip(E, translation, cardiac, drift)]
        return position, translation, cardiac, quaternion
