"""The estimator's settings.

Process noise is given as a variance rate (per second), so that the filter behaves the
same at 100 Hz and at 68 Hz; `noise_preset = 1` instead applies the paper's values of
section III-A per filter step, as the paper did.
"""
from __future__ import annotations

from dataclasses import dataclass

from fmu_common.parameters import check_ranges, parameter

from .cycles import Cycle

AXES = ("x", "y", "z")


@dataclass
class EstimatorParameters:
    harmonics_cardiac_x: int = parameter("harmonics.cardiac.x", 5, "", "Cardiac harmonics Hc modelled on x", low=0, high=10)
    harmonics_cardiac_y: int = parameter("harmonics.cardiac.y", 5, "", "Cardiac harmonics Hc modelled on y", low=0, high=10)
    harmonics_cardiac_z: int = parameter("harmonics.cardiac.z", 5, "", "Cardiac harmonics Hc modelled on z", low=0, high=10)
    harmonics_respiration_x: int = parameter("harmonics.respiration.x", 0, "", "Respiration harmonics Hr modelled on x", low=0, high=10)
    harmonics_respiration_y: int = parameter("harmonics.respiration.y", 1, "", "Respiration harmonics Hr modelled on y", low=0, high=10)
    harmonics_respiration_z: int = parameter("harmonics.respiration.z", 0, "", "Respiration harmonics Hr modelled on z", low=0, high=10)

    noise_preset: int = parameter(
        "noise_preset", 0, "", "0: the variances below; 1: the paper's filter: its section III-A variances per step, no gate, no disturbance detection", low=0, high=1)
    process_position: float = parameter(
        "process.position", 1e-4, "mm2/s", "Random-walk rate of the robot position E", low=0.0, high=1e6)
    process_velocity: float = parameter(
        "process.velocity", 1e-6, "mm2/s2", "Variance of the robot velocity Edot about its drive-wire value", low=0.0, high=1e6)
    process_respiration: float = parameter(
        "process.respiration", 2e-5, "mm2/s", "Random-walk rate of each respiration coefficient a, b", low=0.0, high=1e6)
    process_cardiac: float = parameter(
        "process.cardiac", 2e-5, "mm2/s", "Random-walk rate of each cardiac coefficient c, d", low=0.0, high=1e6)
    process_cardiac_travel: float = parameter(
        "process.cardiac_travel", 1e-4, "mm", "Added variance of each cardiac coefficient per mm of front-foot travel [mm2/mm]", low=0.0, high=1e6)
    process_cardiac_gain_travel: float = parameter(
        "process.cardiac_gain_travel", 0.01, "1/mm", "Added relative variance of each axis's cardiac amplitude per mm of front-foot travel", low=0.0, high=1e6)
    process_respiration_phase: float = parameter(
        "process.respiration_phase", 0.0, "rad2/s", "Phase diffusion of the respiration cycle: variance rate of a shift of its phase that keeps the waveform (breath-to-breath variability)", low=0.0, high=1e3)
    process_cardiac_phase: float = parameter(
        "process.cardiac_phase", 0.0, "rad2/s", "Phase diffusion of the heartbeat: variance rate of a shift of its phase that keeps the waveform (beat-to-beat variability)", low=0.0, high=1e3)
    process_frequency: float = parameter(
        "process.frequency", 1e-8, "Hz2/s", "Random-walk rate of each cycle frequency", low=0.0, high=1e6)
    aperiodic: bool = parameter(
        "aperiodic", True, "", "Model the aperiodic component D of each axis, a damped resonance beside the Fourier series (estimator_fmu.aperiodic; not in the paper's filter, noise.preset = 1): F = E + R + C + D, and the C output includes D")
    aperiodic_damping: float = parameter(
        "aperiodic.damping", 5.6, "1/s", "Decay rate beta of the aperiodic component D's resonance", low=0.0, high=1e3, low_open=True)
    aperiodic_resonance: float = parameter(
        "aperiodic.resonance", 2.0, "1", "Frequency of D's resonance as a multiple of the cardiac fundamental", low=0.0, high=10.0)
    process_aperiodic: float = parameter(
        "process.aperiodic", 1.0, "mm2/s", "Driving variance rate q_D of the aperiodic component D (its variance about q_D / (4 aperiodic.damping)): the start of the learned one per axis (see aperiodic.learning_gain)", low=1e-6, high=10.0)
    aperiodic_learning_gain: float = parameter(
        "aperiodic.learning_gain", 2.0, "1", "Gain g of the learned log q_D per unit lag-one correlation of the normalized innovations and time constant; 0: q_D stays process.aperiodic", low=0.0, high=100.0)
    aperiodic_time_constant: float = parameter(
        "aperiodic.time_constant", 1.0, "s", "Time constant tau of the learned q_D", low=0.0, high=1e6, low_open=True)
    process_quaternion: float = parameter(
        "process.quaternion", 1e-6, "1/s", "Random-walk rate of each quaternion component, robot still", low=0.0, high=1e6)
    process_quaternion_travel: float = parameter(
        "process.quaternion_travel", 1e-4, "1/mm", "Added quaternion-component variance per mm of front-foot travel, before a step has taught the turn per mm", low=0.0, high=1e6)
    process_quaternion_travel_learned: float = parameter(
        "process.quaternion_travel_learned", 2e-5, "1/mm", "The same once the turn per mm is learned from a step", low=0.0, high=1e6)
    measurement_position: float = parameter(
        "measurement.position", 1.96, "mm2", "Variance of each tracker position axis (the start of the learned one, see noise.learning)", low=0.0, high=1e6, low_open=True)
    noise_learning: bool = parameter(
        "noise.learning", True, "", "Learn the tracker's position variance per axis from the innovations (covariance matching), starting from measurement.position; false: measurement.position throughout")
    noise_time_constant: float = parameter(
        "noise.time_constant", 5.0, "s", "Time constant of the learned tracker variance", low=0.0, high=1e6, low_open=True)
    measurement_quaternion: float = parameter(
        "measurement.quaternion", 2e-5, "1", "Variance of each tracker quaternion component", low=0.0, high=1.0, low_open=True)
    measurement_resp_rate: float = parameter(
        "measurement.resp_rate", 4e-6, "Hz2", "Variance of the ventilator's rate readout", low=0.0, high=1.0, low_open=True)
    measurement_heart_rate: float = parameter(
        "measurement.heart_rate", 1e-4, "Hz2", "Variance of the ECG's heart-rate readout", low=0.0, high=1.0, low_open=True)

    init_position_std: float = parameter(
        "init.position_std", 10.0, "mm", "Initial standard deviation of E (initialized to the first tracker position)", low=0.0, high=1e3, low_open=True)
    init_respiration_std: float = parameter(
        "init.respiration_std", 2.5, "mm", "Initial standard deviation of the first respiration harmonic's coefficients (zero mean); harmonic h gets 1/h^2 of it", low=0.0, high=1e3, low_open=True)
    init_cardiac_std: float = parameter(
        "init.cardiac_std", 1.5, "mm", "Initial standard deviation of the first cardiac harmonic's coefficients; harmonic h gets 1/h of it", low=0.0, high=1e3, low_open=True)
    init_frequency_std: float = parameter(
        "init.frequency_std", 0.02, "Hz", "Initial standard deviation of each cycle frequency", low=0.0, high=10.0, low_open=True)
    init_quaternion_std: float = parameter(
        "init.quaternion_std", 0.05, "1", "Initial standard deviation of each quaternion component", low=0.0, high=1.0, low_open=True)

    gate_position: float = parameter(
        "gate.position", 12.0, "1", "Innovation gate: a tracker position whose squared Mahalanobis distance exceeds this is rejected", low=0.0, high=1e9, low_open=True)
    gate_reinit_time: float = parameter(
        "gate.reinit_time", 0.25, "s", "After this long with every position rejected, the filter restarts from the measurements", low=0.0, high=1e6, low_open=True)
    gate_cold_start_time: float = parameter(
        "gate.cold_start_time", 10.0, "s", "After this long without a valid tracker position, the filter starts afresh from the next one, as at the first sample (status RESTARTED)", low=0.0, high=1e6, low_open=True)
    disturbance_threshold: float = parameter(
        "disturbance.threshold", 35.0, "1", "Statistic of the averaged innovation above which unmodelled motion (a slip) is declared", low=0.0, high=1e9, low_open=True)
    disturbance_time_constant: float = parameter(
        "disturbance.time_constant", 0.08, "s", "Time constant of the innovation average that detects unmodelled motion", low=0.0, high=10.0, low_open=True)
    disturbance_inflation: float = parameter(
        "disturbance.inflation", 2.0, "1", "Variance added to E on a detected disturbance, in units of the averaged innovation squared", low=0.0, high=1e3)
    disturbance_quaternion: float = parameter(
        "disturbance.quaternion", 1e-4, "1/mm2", "Quaternion-component variance added per mm2 of detected unmodelled displacement (the surface turns the robot)", low=0.0, high=1e3)

    window_resp_lower: float = parameter("window.resp.lower", -0.75, "1", "Lower edge of the respiration window (Shechter phase)", low=-1.0, high=1.0)
    window_resp_upper: float = parameter("window.resp.upper", 0.0, "1", "Upper edge of the respiration window (Shechter phase)", low=-1.0, high=1.0)
    window_cardiac_lower: float = parameter("window.cardiac.lower", 0.17, "1", "Lower edge of the cardiac window (Shechter phase)", low=0.0, high=1.0)
    window_cardiac_upper: float = parameter("window.cardiac.upper", 0.67, "1", "Upper edge of the cardiac window (Shechter phase)", low=0.0, high=1.0)
    synchronize: bool = parameter("synchronize", True, "", "Pass step requests only inside both phase windows (false: at once)")
    onset_delay: float = parameter(
        "synchronizer.onset_delay", 0.1, "s", "Delay from the step command to the step onset; the windows are judged at the predicted onset", low=0.0, high=5.0)
    window_margin: float = parameter(
        "synchronizer.margin", 0.03, "1", "Margin kept inside each window, as a fraction of its cycle", low=0.0, high=0.25)

    rate_from_motion: bool = parameter(
        "rate_from_motion", True, "", "Track each cycle's phase and frequency from the tracked positions (dF/dphi, a dual filter) as well as from the readouts; false: from the readouts alone")
    ecg_rr_interval: bool = parameter(
        "ecg.rr_interval", True, "", "The ECG readout is the rate of the last completed beat (an R-R interval, as a monitor derives it), a beat late: the positions time the heart, and the readout's variance is learned; false: the readout is the current beat's rate")
    beat_clock: bool = parameter(
        "ecg.beat_clock", True, "", "The cardiac phase is a clock reset at each R wave and run at the beat's predicted length (estimator_fmu.beat_clock), and the filter's heartbeat runs on it (not in the paper's filter, noise.preset = 1); false: the Fourier phase less the offset learned at the R waves")
    electromechanical_delay: float = parameter(
        "cardiac.electromechanical_delay", 0.06, "s", "Time from the ECG's R wave to end-diastole (the onset of contraction), the cardiac phase's zero", low=0.0, high=0.2)
    uncertainty_drift: float = parameter(
        "uncertainty.drift", 0.0, "mm", "Standard deviation of the heart's slow drift per axis, which the positions cannot tell from E: added to E_std (estimator_fmu.uncertainty)",
        low=0.0, high=50.0)
    prediction_horizon: float = parameter(
        "prediction.horizon", 0.15, "s", "How far ahead F_ahead predicts F (a follower's latency; beyond a couple of heartbeats the held coefficients say little); tunable: it changes no state of the filter (the direct predictor's samples start afresh)",
        low=0.0, high=2.0, tunable=True)
    prediction_direct: bool = parameter(
        "prediction.direct", True, "", "Blend F and F_ahead with each one's direct predictor, learned online from the model's forecast and the recent motion (estimator_fmu.direct; not in the paper's filter, noise.preset = 1); false: the model's forecasts")
    prediction_direct_lags: int = parameter(
        "prediction.direct_lags", 12, "", "Lags of each tracker axis in the direct predictor's regressors", low=1, high=24)
    prediction_direct_lag_spacing: float = parameter(
        "prediction.direct_lag_spacing", 0.04, "s", "Time between the direct predictor's lags (rounded to whole steps), and between its blends (held in between)", low=0.0, high=1.0, low_open=True)
    prediction_direct_fit_spacing: float = parameter(
        "prediction.direct_fit_spacing", 0.12, "s", "Time between the direct predictor's least-squares updates (rounded to whole steps)", low=0.0, high=10.0, low_open=True)
    prediction_direct_memory: float = parameter(
        "prediction.direct_memory", 60.0, "s", "Forgetting time constant of the direct predictor's least squares", low=0.0, high=1e6, low_open=True)
    prediction_direct_prior: float = parameter(
        "prediction.direct_prior", 1.0, "1", "Prior variance of each of the direct predictor's weights (the model forecast's starts at 1, the others at 0)", low=0.0, high=1e6, low_open=True)
    prediction_direct_blend_time: float = parameter(
        "prediction.direct_blend_time", 5.0, "s", "Averaging time of the squared misses that weigh the model's and the direct forecasts in the blend", low=0.0, high=1e6, low_open=True)

    rate_search: bool = parameter(
        "rate_search", True, "", "Search each cycle's rate in the tracked motion (a harmonic-sum pitch with an octave test, estimator_fmu.pitch) and fuse it with the readouts (estimator_fmu.motion_rates)")
    pitch_change: float = parameter(
        "pitch.change", 0.2, "1", "A motion pitch this far from the filter's rate (relative) resets the rate to it and the cycle's coefficients to their prior variances", low=0.01, high=1.0)
    pitch_precision: float = parameter(
        "pitch.precision", 0.01, "1", "Floor of a motion pitch's relative standard deviation as a measurement of the rate", low=1e-4, high=0.5)
    pitch_heart_min_rate: float = parameter(
        "pitch.heart_min_rate", 1.0, "Hz", "Without a heart-rate readout, a motion pitch below this is reported in heart_rate_est as a beat pair (twice the pitch)", low=0.0, high=5.0)

    phase_axis_respiration: int = parameter("phase_axis.respiration", 1, "", "Axis whose respiration fundamental gives the phase (0 x, 1 y, 2 z)", low=0, high=2)
    phase_axis_cardiac: int = parameter("phase_axis.cardiac", 1, "", "Axis whose cardiac fundamental gives the phase (0 x, 1 y, 2 z)", low=0, high=2)
    respiration_ie_ratio: float = parameter(
        "respiration.ie_ratio", 1.0, "1", "Inspiration:expiration time ratio used to map the respiration phase", low=0.1, high=10.0)

    def harmonics(self) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        """The harmonic counts per axis (x, y, z) of each cycle, by `Cycle`."""
        return ((self.harmonics_respiration_x, self.harmonics_respiration_y, self.harmonics_respiration_z),
                (self.harmonics_cardiac_x, self.harmonics_cardiac_y, self.harmonics_cardiac_z))

    def validate(self) -> None:
        """Raise ValueError naming the parameter when a setting is out of range or inconsistent."""
        check_ranges(self)
        respiration, cardiac = self.harmonics()
        if not any(respiration) and not any(cardiac):
            raise ValueError("parameters 'harmonics.*': at least one harmonic must be modelled")
        for name, lower, upper in (("window.resp", self.window_resp_lower, self.window_resp_upper),
                                   ("window.cardiac", self.window_cardiac_lower, self.window_cardiac_upper)):
            if lower > upper:
                raise ValueError(f"parameter '{name}.lower' = {lower:g} is above '{name}.upper' = {upper:g}")
        if self.prediction_direct_memory <= self.prediction_direct_fit_spacing:
            raise ValueError(f"parameter 'prediction.direct_memory' = {self.prediction_direct_memory:g} must exceed "
                             f"'prediction.direct_fit_spacing' = {self.prediction_direct_fit_spacing:g}")
        for cycle, counts, axis in ((Cycle.RESPIRATION, respiration, self.phase_axis_respiration),
                                    (Cycle.CARDIAC, cardiac, self.phase_axis_cardiac)):
            if counts[axis] < 1:
                raise ValueError(f"parameter 'phase_axis.{cycle.label}' = {axis} names an axis with no "
                                 f"{cycle.label} harmonic")


# The paper's section III-A variances, applied per filter step (noise_preset = 1).
PAPER_PRESET = dict(
    position=1e-6, velocity=1e-6, respiration=1e-6, cardiac=1e-6, frequency=1e-9, quaternion=1e-2,
    measurement_position=1e-2, measurement_quaternion=1e-2, measurement_frequency=1e-3,
)
