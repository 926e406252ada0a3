"""The plant's settings, with the paper's phantom (section II-A) as defaults."""
from __future__ import annotations

from dataclasses import dataclass

from fmu_common.parameters import check_ranges, parameter

# Drive wires cannot extend the front foot further than this from the back foot.
MAX_EXTENSION = 20.0


@dataclass
class PlantParameters:
    seed: int = parameter("seed", 1, "", "Seed of every random generator of the plant (noise, variability, jitter)", low=0)

    respiration_frequency: float = parameter(
        "respiration.frequency", 0.25, "Hz", "Ventilation rate of the respiration slide", low=0.0, high=2.0, low_open=True)
    respiration_amplitude: float = parameter(
        "respiration.amplitude", 4.0, "mm", "Peak-to-peak travel of the respiration slide along y", low=0.0, high=50.0)
    respiration_ie_ratio: float = parameter(
        "respiration.ie_ratio", 1.0, "1", "Inspiration:expiration time ratio (1 = 1:1, 0.5 = 1:2)", low=0.1, high=10.0)
    respiration_variability: float = parameter(
        "respiration.variability", 0.0, "1", "Relative standard deviation of the rate from cycle to cycle", low=0.0, high=0.3)
    respiration_start_phase: float = parameter(
        "respiration.start_phase", 0.0, "1", "Fraction of the respiration cycle at the start time (0 = end-expiration)", low=0.0, high=1.0)

    cardiac_frequency: float = parameter(
        "cardiac.frequency", 1.16, "Hz", "Heart rate of the phantom", low=0.0, high=5.0, low_open=True)
    cardiac_amplitude: float = parameter(
        "cardiac.amplitude", 2.0, "mm", "Peak-to-peak cardiac motion along y at the anterior reference point", low=0.0, high=30.0)
    cardiac_variability: float = parameter(
        "cardiac.variability", 0.0, "1", "Relative standard deviation of the heart rate from beat to beat", low=0.0, high=0.3)
    cardiac_variability_correlation: float = parameter(
        "cardiac.variability_correlation", 0.0, "1", "Correlation of the heart-rate deviation from one beat to the next (0 = independent beats)", low=0.0, high=0.99)
    cardiac_start_phase: float = parameter(
        "cardiac.start_phase", 0.0, "1", "Cardiac phase at the start time (0 = end-diastole)", low=0.0, high=1.0)
    cardiac_template: bool = parameter(
        "cardiac.template", False, "", "The heartbeat is the physiological template (contraction in systole, relaxation in diastole, per-axis phase offsets varying over the surface); false: the phantom's five harmonics")
    cardiac_electromechanical_delay: float = parameter(
        "cardiac.electromechanical_delay", 0.06, "s", "Time from the ECG's R wave to the onset of contraction (end-diastole)", low=0.0, high=0.2)
    cardiac_systole_slope: float = parameter(
        "cardiac.systole_slope", 0.15, "1", "Share of a change of the R-R interval that systole takes (diastole takes the rest); systole is 0.42 of the beat at the set rate (physiological template only)", low=0.0, high=1.0)
    respiration_offsets: bool = parameter(
        "respiration.offsets", False, "", "Each axis's respiratory motion is offset in phase from end-expiration, varying over the surface; false: all axes in phase with the ventilator, as on the phantom's slide")

    respiration_travel_x: float = parameter(
        "respiration.travel.x", 0.0, "mm", "Respiratory travel of the heart along x from end-expiration to end-inspiration (signed)", low=-50.0, high=50.0)
    respiration_travel_z: float = parameter(
        "respiration.travel.z", 0.0, "mm", "Respiratory travel of the heart along z (anterior) from end-expiration to end-inspiration (signed)", low=-50.0, high=50.0)
    respiration_rotation: float = parameter(
        "respiration.rotation", 0.0, "deg", "Peak-to-peak respiratory rotation of the heart about x through its centre (inspiration turns the anterior surface caudally)", low=0.0, high=20.0)
    cardiac_rsa: float = parameter(
        "cardiac.rsa", 0.0, "1", "Respiratory sinus arrhythmia: relative heart-rate modulation, rate * (1 + rsa sin(2 pi psi_r))", low=0.0, high=0.3)
    cardiac_ectopic_probability: float = parameter(
        "cardiac.ectopic_probability", 0.0, "1", "Probability that a beat is premature (0.65 of its length), followed by a compensatory pause", low=0.0, high=0.5)
    drift_amplitude: float = parameter(
        "drift.amplitude", 0.0, "mm", "Standard deviation of the heart's slow non-periodic drift, per axis", low=0.0, high=50.0)
    drift_time_constant: float = parameter(
        "drift.time_constant", 20.0, "s", "Time constant of the drift (Ornstein-Uhlenbeck)", low=0.1, high=1e6)

    heart_center_x: float = parameter("heart.center.x", 10.0, "mm", "Centre of the heart ellipsoid, x", low=-1000.0, high=1000.0)
    heart_center_y: float = parameter("heart.center.y", -20.0, "mm", "Centre of the heart ellipsoid, y", low=-1000.0, high=1000.0)
    heart_center_z: float = parameter("heart.center.z", 80.0, "mm", "Centre of the heart ellipsoid, z", low=-1000.0, high=1000.0)
    heart_radius_x: float = parameter("heart.radius.x", 35.0, "mm", "Semi-axis of the heart ellipsoid along x", low=20.0, high=200.0)
    heart_radius_y: float = parameter("heart.radius.y", 45.0, "mm", "Semi-axis of the heart ellipsoid along y", low=20.0, high=200.0)
    heart_radius_z: float = parameter("heart.radius.z", 30.0, "mm", "Semi-axis of the heart ellipsoid along z", low=20.0, high=200.0)

    robot_azimuth: float = parameter(
        "robot.azimuth", 0.0, "deg", "Start location: azimuth about y from the anterior point toward +x", low=-180.0, high=180.0)
    robot_elevation: float = parameter(
        "robot.elevation", 0.0, "deg", "Start location: elevation from the anterior point toward +y", low=-80.0, high=80.0)
    robot_heading: float = parameter(
        "robot.heading", 30.0, "deg", "Start heading in the tangent plane, from the +x direction toward +y", low=-180.0, high=180.0)
    robot_step_length: float = parameter(
        "robot.step_length", 8.0, "mm", "Front-foot extension per step", low=0.0, high=1e6, low_open=True)
    robot_step_duration: float = parameter(
        "robot.step_duration", 0.5, "s", "Duration of the front-foot extension", low=0.01, high=10.0)
    robot_turn_angle: float = parameter(
        "robot.turn_angle", 0.0, "deg", "Heading change per step from unequal wire extension (positive = left)", low=-45.0, high=45.0)
    robot_wire_spacing: float = parameter(
        "robot.wire_spacing", 6.0, "mm", "Distance between the left and right drive wires", low=1.0, high=20.0)
    robot_release_time: float = parameter(
        "robot.release_time", 0.1, "s", "Time from the step command until the front suction lets go (step onset)", low=0.0, high=2.0)
    robot_attach_time: float = parameter(
        "robot.attach_time", 0.1, "s", "Time for a foot's suction to attach or release", low=0.0, high=2.0)
    robot_retract_duration: float = parameter(
        "robot.retract_duration", 0.5, "s", "Duration of the back-foot retraction", low=0.01, high=10.0)

    slip_time: float = parameter(
        "slip.time", -1.0, "s", "Start time of a scripted front-foot slip (negative = none)", low=-1e9, high=1e9)
    slip_distance: float = parameter(
        "slip.distance", 3.0, "mm", "Distance the front foot slides during the slip", low=0.0, high=MAX_EXTENSION)
    slip_duration: float = parameter(
        "slip.duration", 0.25, "s", "Duration of the slip", low=0.0, high=5.0, low_open=True)
    slip_direction: float = parameter(
        "slip.direction", 180.0, "deg", "Direction of the slip relative to the heading (180 = backward)", low=-360.0, high=360.0)
    slip_count: int = parameter("slip.count", 1, "", "Number of slips, from slip.time", low=0, high=10000)
    slip_interval: float = parameter("slip.interval", 5.0, "s", "Time between the starts of successive slips", low=0.0, high=1e9, low_open=True)

    operator_step_interval: float = parameter(
        "operator.step_interval", 0.0, "s", "Time from one step onset to the operator's next request (0 = no requests)", low=0.0, high=1e6)
    operator_start_time: float = parameter(
        "operator.start_time", 5.0, "s", "Time of the operator's first step request", low=0.0, high=1e9)
    operator_steps: int = parameter(
        "operator.steps", 0, "", "Number of step requests the operator makes (0 = no limit)", low=0, high=1000000)
    operator_direct: bool = parameter(
        "operator.direct", False, "", "Requests start steps by themselves, without a step command (for the plant alone); false: the robot moves only when step_command rises")
    operator_jitter: float = parameter(
        "operator.jitter", 0.0, "s", "Standard deviation of the request interval", low=0.0, high=100.0)

    tracker_position_noise_x: float = parameter(
        "tracker.position_noise.x", 1.4, "mm", "Standard deviation of the tracker's position noise along x", low=0.0, high=100.0)
    tracker_position_noise_y: float = parameter(
        "tracker.position_noise.y", 1.4, "mm", "Standard deviation of the tracker's position noise along y", low=0.0, high=100.0)
    tracker_position_noise_z: float = parameter(
        "tracker.position_noise.z", 1.4, "mm", "Standard deviation of the tracker's position noise along z", low=0.0, high=100.0)
    tracker_noise_dof: float = parameter(
        "tracker.noise_dof", 0.0, "1", "Degrees of freedom of a heavy-tailed (Student-t) position noise of the set standard deviation, above 2; 0 = Gaussian", low=0.0, high=1e6)
    tracker_field_bias: float = parameter(
        "tracker.field_bias", 0.0, "mm", "RMS per axis of a static position bias that varies slowly with the position (a distorted magnetic field)", low=0.0, high=50.0)
    tracker_field_bias_length: float = parameter(
        "tracker.field_bias_length", 50.0, "mm", "Length scale of the field bias: it changes by about its RMS over this distance", low=1.0, high=1e6)
    tracker_orientation_noise: float = parameter(
        "tracker.orientation_noise", 0.5, "deg", "Standard deviation of the tracker's orientation noise, per axis", low=0.0, high=45.0)

    ventilator_rate_noise: float = parameter(
        "ventilator.rate_noise", 0.002, "Hz", "Standard deviation of the ventilator's rate readout", low=0.0, high=1.0)
    ecg_rate_noise: float = parameter(
        "ecg.rate_noise", 0.01, "Hz", "Standard deviation of the ECG heart-rate readout's noise, drawn at each new R-R reading (at every sample for the oracle)", low=0.0, high=1.0)
    ecg_oracle: bool = parameter(
        "ecg.oracle", False, "", "The heart-rate readout is an oracle: the current beat's true rate at every sample, which no monitor has; false: 1 / the last completed R-R interval between detected R waves, as a monitor derives it")
    ecg_missed_r_wave_probability: float = parameter(
        "ecg.missed_r_wave_probability", 0.0, "1", "Probability that the ECG misses an R wave (no ecg.r_wave; the R-R readout then spans two beats)", low=0.0, high=1.0)
    ecg_extra_r_wave_probability: float = parameter(
        "ecg.extra_r_wave_probability", 0.0, "1", "Probability per beat of an extra, spurious R wave 30-70 % of the beat after the true one", low=0.0, high=1.0)
    ecg_r_wave_stop_time: float = parameter(
        "ecg.r_wave_stop_time", -1.0, "s", "Time the ECG's R-wave detection stops (negative = never): no more ecg.r_wave, ecg.r_wave_valid false", low=-1e9, high=1e9)
    ventilator_missed_inspiration_probability: float = parameter(
        "ventilator.missed_inspiration_probability", 0.0, "1", "Probability that the ventilator's inspiration event of a breath is missing", low=0.0, high=1.0)
    ventilator_extra_inspiration_probability: float = parameter(
        "ventilator.extra_inspiration_probability", 0.0, "1", "Probability per breath of an extra, spurious inspiration event 30-70 % of the cycle after the true one", low=0.0, high=1.0)
    ventilator_inspiration_stop_time: float = parameter(
        "ventilator.inspiration_stop_time", -1.0, "s", "Time the ventilator's inspiration events stop (negative = never): ventilator.inspiration_valid false", low=-1e9, high=1e9)

    # --- faults (plant_fmu.faults) ---------------------------------------------------------------
    dropout_time: float = parameter("dropout.time", -1.0, "s", "Start of a tracker dropout (negative = none)", low=-1e9, high=1e9)
    dropout_duration: float = parameter("dropout.duration", 2.0, "s", "Duration of the tracker dropout", low=0.0, high=1e6)
    dropout_probability: float = parameter(
        "dropout.probability", 0.0, "1", "Probability that a tracker sample is missing", low=0.0, high=1.0)
    outlier_probability: float = parameter(
        "outlier.probability", 0.0, "1", "Probability that a tracker position jumps", low=0.0, high=1.0)
    outlier_magnitude: float = parameter("outlier.magnitude", 10.0, "mm", "Size of an outlier jump", low=0.0, high=1000.0)
    distortion_time: float = parameter(
        "distortion.time", -1.0, "s", "Start of a magnetic distortion drift (negative = none)", low=-1e9, high=1e9)
    distortion_rate: float = parameter(
        "distortion.rate", 0.1, "mm/s", "Drift rate of the distortion, along (1, 1, 0)/sqrt(2)", low=-100.0, high=100.0)
    quaternion_glitch_probability: float = parameter(
        "quaternion.glitch_probability", 0.0, "1", "Probability that a quaternion sample is sign-flipped or non-unit",
        low=0.0, high=1.0)
    respiration_step_time: float = parameter(
        "respiration.step_time", -1.0, "s", "Time of a step change of the respiration rate (negative = none)", low=-1e9, high=1e9)
    respiration_step_factor: float = parameter(
        "respiration.step_factor", 1.2, "1", "Factor of the respiration-rate step", low=0.2, high=5.0)
    respiration_ramp_time: float = parameter(
        "respiration.ramp_time", -1.0, "s", "Start of a ramp of the respiration rate (negative = none)", low=-1e9, high=1e9)
    respiration_ramp_duration: float = parameter(
        "respiration.ramp_duration", 10.0, "s", "Duration of the respiration-rate ramp", low=0.0, high=1e6, low_open=True)
    respiration_ramp_factor: float = parameter(
        "respiration.ramp_factor", 1.2, "1", "Factor reached at the end of the respiration-rate ramp", low=0.2, high=5.0)
    cardiac_step_time: float = parameter(
        "cardiac.step_time", -1.0, "s", "Time of a step change of the heart rate (negative = none)", low=-1e9, high=1e9)
    cardiac_step_factor: float = parameter("cardiac.step_factor", 1.2, "1", "Factor of the heart-rate step", low=0.2, high=5.0)
    cardiac_ramp_time: float = parameter(
        "cardiac.ramp_time", -1.0, "s", "Start of a ramp of the heart rate (negative = none)", low=-1e9, high=1e9)
    cardiac_ramp_duration: float = parameter(
        "cardiac.ramp_duration", 10.0, "s", "Duration of the heart-rate ramp", low=0.0, high=1e6, low_open=True)
    cardiac_ramp_factor: float = parameter(
        "cardiac.ramp_factor", 1.2, "1", "Factor reached at the end of the heart-rate ramp", low=0.2, high=5.0)
    ventilator_stop_time: float = parameter(
        "ventilator.stop_time", -1.0, "s", "Time the ventilator's rate readout stops (negative = never)", low=-1e9, high=1e9)
    ecg_stop_time: float = parameter(
        "ecg.stop_time", -1.0, "s", "Time the ECG's heart-rate readout stops (negative = never)", low=-1e9, high=1e9)

    def validate(self) -> None:
        """Raise ValueError naming the parameter when a setting is out of range."""
        check_ranges(self)
        if 0.0 < self.tracker_noise_dof <= 2.0:
            raise ValueError(f"parameter 'tracker.noise_dof' = {self.tracker_noise_dof:g} gives no finite variance: "
                             "it must be above 2, or 0 for Gaussian noise")
        reach = min(MAX_EXTENSION, 0.5 * min(self.heart_radius_x, self.heart_radius_y, self.heart_radius_z))
        if self.robot_step_length > reach:
            raise ValueError(
                f"parameter 'robot.step_length' = {self.robot_step_length:g} mm leaves the heart surface: "
                f"the drive wires reach at most {reach:g} mm on this heart")
        half_turn_extension = 0.5 * self.robot_wire_spacing * abs(self.robot_turn_angle) * 3.141592653589793 / 180.0
        if half_turn_extension >= self.robot_step_length:
            raise ValueError(
                f"parameter 'robot.turn_angle' = {self.robot_turn_angle:g} deg needs a wire to retract during "
                f"the extension; it must be below {self.robot_step_length / (0.5 * self.robot_wire_spacing) * 57.29577951308232:.3g} deg")
