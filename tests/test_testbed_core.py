"""The test bed's cores: the physiological heartbeat, the ECG and ventilator devices, the
truth phases, the tracker the estimator does not know, bounded work per step."""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from closed_loop import fields

from plant_fmu.cycles import SYSTOLE_END, CycleClock
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant
from plant_fmu.presets import PORCINE
from plant_fmu.respiration import axis_offsets
from plant_fmu.template import TemplateHeartbeat, axis_shape, coordinate, phase_of, systole_share, twist, volume
from plant_fmu.tracker_noise import FieldBias, StudentStream

DT = 0.01
ANTERIOR = np.array([0.0, 0.0, 1.0])


def params(**values) -> PlantParameters:
    return PlantParameters(**fields(PlantParameters, values))


def record(p: PlantParameters, seconds: float, names: list[str], dt: float = DT) -> dict[str, np.ndarray]:
    plant = Plant(p)
    rows = [[float(plant.outputs[n]) for n in names]]
    for _ in range(int(round(seconds / dt))):
        plant.step(dt, False)
        rows.append([float(plant.outputs[n]) for n in names])
    return dict(zip(names, np.array(rows).T))


def wraps(phase: np.ndarray) -> np.ndarray:
    """Indices where a 0..1 phase starts a new cycle."""
    return np.nonzero(np.diff(phase) < -0.5)[0] + 1


# --- 1. the heartbeat ---------------------------------------------------------------------------

def one_beat(share: float = SYSTOLE_END, u: np.ndarray = ANTERIOR, samples: int = 4000) -> np.ndarray:
    beat = TemplateHeartbeat(10.0)
    theta = (np.arange(samples) + 0.5) / samples
    local = beat.locate(u)
    return np.array([beat.displacement(t, share, local) for t in theta])


def test_the_template_has_the_set_amplitude_and_content_beyond_the_fifth_harmonic():
    wave = one_beat()
    assert np.ptp(wave[:, 1]) == pytest.approx(10.0, rel=1e-3), "10 mm peak to peak on y at the reference point"
    spectrum = np.fft.rfft(wave, axis=0) / len(wave) * 2
    power = np.abs(spectrum) ** 2 / 2
    beyond = np.sqrt(power[6:].sum(axis=0))  # RMS of what five harmonics leave
    assert np.all(beyond > 0.02 * np.ptp(wave, axis=0)), f"RMS beyond the 5th harmonic {beyond} mm"
    assert np.all(power[6:].sum(axis=0) / power[1:].sum(axis=0) > 0.003)


def test_the_volume_contracts_in_systole_and_relaxes_in_diastole():
    x = np.linspace(0.0, 0.999, 2000)
    v = np.array([volume(a) for a in x])
    systole, diastole = x < SYSTOLE_END, x >= SYSTOLE_END
    assert np.all(np.diff(v[systole]) <= 0.0) and np.all(np.diff(v[diastole]) >= 0.0)
    assert v[0] == 1.0 and volume(SYSTOLE_END) == 0.0
    assert volume(0.7) == pytest.approx(0.75, abs=0.05), "rapid filling returns three quarters by mid-diastole"
    assert twist(SYSTOLE_END) == pytest.approx(1.0) and twist(0.6) == 0.0, "untwisting ends in early filling"


def test_the_template_is_continuous_across_beats_of_different_length():
    beat = TemplateHeartbeat(10.0)
    local = beat.locate(ANTERIOR)
    end = beat.displacement(1.0 - 1e-9, systole_share(1.3, 1.5, 0.15), local)
    start = beat.displacement(0.0, systole_share(1.8, 1.5, 0.15), local)
    np.testing.assert_allclose(end, start, atol=1e-6)


@pytest.mark.parametrize("set_rate", [1.16, 1.5])
def test_systole_changes_little_with_the_r_r_interval_and_diastole_absorbs_the_rest(set_rate):
    beats = 1.0 / np.array([0.8, 0.9, 1.0, 1.1, 1.2]) / set_rate  # R-R intervals around the set one
    systole = np.array([systole_share(1.0 / b, set_rate, 0.15) * b for b in beats])
    diastole = beats - systole
    assert systole[2] == pytest.approx(SYSTOLE_END / set_rate)
    slope_systole = np.polyfit(beats, systole, 1)[0]
    slope_diastole = np.polyfit(beats, diastole, 1)[0]
    assert slope_systole == pytest.approx(0.15) and slope_diastole == pytest.approx(0.85)


def test_beat_phase_and_template_coordinate_are_inverse_maps():
    for share in (0.3, 0.42, 0.55):
        for theta in np.linspace(0.0, 0.999, 37):
            assert phase_of(coordinate(theta, share), share) == pytest.approx(theta)
        assert coordinate(share, share) == pytest.approx(SYSTOLE_END)


def surface_points(count: int = 400) -> np.ndarray:
    """Normalized positions over the anterior half, +-60 deg azimuth and elevation."""
    rng = np.random.default_rng(3)
    azimuth, elevation = rng.uniform(-1.05, 1.05, count), rng.uniform(-1.05, 1.05, count)
    return np.column_stack([np.cos(elevation) * np.sin(azimuth), np.sin(elevation), np.cos(elevation) * np.cos(azimuth)])


def test_each_axis_has_its_own_offset_varying_smoothly_over_the_surface_up_to_0_15_cycle():
    beat = TemplateHeartbeat(10.0)
    points = surface_points()
    offsets = np.array([beat.locate(u)[1] for u in points])
    assert np.abs(offsets).max() >= 0.15, "up to at least 0.15 of a cycle"
    assert np.abs(np.array(beat.locate(ANTERIOR)[1])).max() >= 0.15, "at the anterior reference point too"
    assert np.all(np.ptp(offsets, axis=0) > 0.05), "every axis's offset varies over the surface"
    assert np.min(np.abs(offsets[:, 0] - offsets[:, 1])) > 0.0, "x and y are never in phase"
    # smooth: a neighbouring point 1 % of the radius away moves each offset by little
    for u in points[:50]:
        step = np.cross(u, [0.0, 1.0, 0.0])
        v = u + 0.01 * step / np.linalg.norm(step)
        v /= np.linalg.norm(v)
        assert np.abs(np.array(beat.locate(v)[1]) - beat.locate(u)[1]).max() < 0.003


def test_the_y_motion_is_the_template_delayed_by_its_offset():
    beat = TemplateHeartbeat(10.0)
    local = beat.locate(ANTERIOR)
    offset = local[1][1]
    for theta in np.linspace(0.0, 0.99, 23):
        y = beat.displacement((theta + offset) % 1.0, SYSTOLE_END, local)[1]
        assert y == pytest.approx(beat.scale * axis_shape(1, theta), abs=1e-9)
    assert beat.motion_phase(offset, SYSTOLE_END, local) == pytest.approx(0.0, abs=1e-12)


def test_respiration_offsets_differ_per_axis_and_vary_over_the_surface():
    offsets = np.array([axis_offsets(u) for u in surface_points()])
    assert np.all(np.ptp(offsets, axis=0) > 0.02) and np.abs(offsets).max() < 0.25
    assert len({round(v, 6) for v in axis_offsets(ANTERIOR)}) == 3


def test_the_plant_shows_the_offsets_between_the_ventilator_and_the_y_motion():
    p = params(**{"respiration.offsets": True, "cardiac.amplitude": 0.0, "tracker.position_noise.y": 0.0})
    run = record(p, 8.0, ["truth.resp_phase", "truth.motion_resp_phase", "truth.R.y"])
    expected = axis_offsets(ANTERIOR)[1]
    ventilator = np.nonzero(np.diff(np.sign(run["truth.resp_phase"])) > 0)[0] + 1  # end-expiration: -0 to +0
    motion = np.nonzero(np.diff(np.sign(run["truth.motion_resp_phase"])) > 0)[0] + 1
    lag = (motion[0] - ventilator[0]) * DT * 0.25
    assert lag == pytest.approx(expected, abs=DT * 0.25 + 1e-9)
    end_expiration = motion[1]  # the y motion itself is at its end-expiration extreme there
    assert run["truth.R.y"][end_expiration] == pytest.approx(run["truth.R.y"].max(), abs=2e-3)


# --- 2. ECG and ventilator ----------------------------------------------------------------------

@pytest.mark.parametrize("delay", [0.04, 0.08])
def test_the_r_wave_comes_the_electromechanical_delay_before_end_diastole(delay):
    run = record(params(**{"cardiac.electromechanical_delay": delay}), 10.0,
                 ["ecg.r_wave", "truth.cardiac_phase", "truth.r_wave"], dt=0.001)
    r_waves = np.nonzero(run["ecg.r_wave"])[0]
    starts = wraps(run["truth.cardiac_phase"])
    assert len(r_waves) == len(starts) and np.array_equal(r_waves, np.nonzero(run["truth.r_wave"])[0])
    np.testing.assert_allclose((starts - r_waves) * 0.001, delay, atol=0.0011)


def test_the_r_wave_and_the_inspiration_are_true_in_the_step_that_holds_them():
    run = record(params(), 20.0, ["ecg.r_wave", "truth.cardiac_phase", "ventilator.inspiration", "truth.resp_phase",
                                  "ecg.r_wave_valid", "ventilator.inspiration_valid"])
    inspirations = np.nonzero(run["ventilator.inspiration"])[0]
    phase = run["truth.resp_phase"]
    starts = np.nonzero((phase[1:] >= 0.0) & (phase[:-1] < 0.0))[0] + 1  # end-expiration
    assert np.array_equal(inspirations, starts) and len(inspirations) >= 4
    phase_at_r = run["truth.cardiac_phase"][run["ecg.r_wave"] > 0]
    assert np.all((phase_at_r > 1.0 - 1.16 * 0.06 - 1e-9) & (phase_at_r <= 1.0 - 1.16 * 0.06 + 1.16 * DT))
    assert run["ecg.r_wave_valid"].all() and run["ventilator.inspiration_valid"].all()


@pytest.mark.slow
def test_the_r_r_readout_follows_beat_to_beat_variability_one_beat_late():
    run = record(params(**{"cardiac.variability": 0.1, "ecg.rate_noise": 0.0}), 60.0,
                 ["ecg.r_wave", "heart_rate", "truth.heart_rate", "truth.cardiac_phase"], dt=0.001)
    r_waves = np.nonzero(run["ecg.r_wave"])[0]
    intervals = np.diff(r_waves) * 0.001
    readings = run["heart_rate"][r_waves[1:]]
    np.testing.assert_allclose(readings, 1.0 / intervals, rtol=0.003)
    behind = np.abs(run["heart_rate"] / run["truth.heart_rate"] - 1.0)
    assert np.median(behind) > 0.02, "the readout is the last beat's rate, not the current one's"


def test_missed_r_waves_lengthen_the_r_r_readout():
    run = record(params(**{"ecg.missed_r_wave_probability": 0.3, "ecg.rate_noise": 0.0}), 60.0,
                 ["ecg.r_wave", "truth.r_wave", "heart_rate", "ecg.r_wave_valid"])
    detected, true = int(run["ecg.r_wave"].sum()), int(run["truth.r_wave"].sum())
    assert 0.55 * true < detected < 0.85 * true
    spans = 1.16 / run["heart_rate"][run["ecg.r_wave"] > 0][1:]  # beats per interval read
    np.testing.assert_allclose(spans, np.round(spans), atol=0.01)
    assert spans.max() >= 2.0, "a missed beat halves the rate read"
    assert run["ecg.r_wave_valid"].all(), "a missed R wave is silent"
    assert not np.any(run["ecg.r_wave"].astype(bool) & ~run["truth.r_wave"].astype(bool))


def test_an_extra_r_wave_splits_an_interval():
    run = record(params(**{"ecg.extra_r_wave_probability": 1.0, "ecg.rate_noise": 0.0}), 20.0,
                 ["ecg.r_wave", "truth.r_wave", "heart_rate"])
    assert run["ecg.r_wave"].sum() == pytest.approx(2 * run["truth.r_wave"].sum(), abs=1)
    assert run["heart_rate"].max() > 1.16 / 0.7 - 0.01 and run["heart_rate"][-1] != 1.16


def test_stopped_event_outputs_are_flagged_and_silent():
    run = record(params(**{"ecg.r_wave_stop_time": 5.0, "ventilator.inspiration_stop_time": 6.0}), 20.0,
                 ["ecg.r_wave", "ecg.r_wave_valid", "ventilator.inspiration", "ventilator.inspiration_valid",
                  "ecg.valid", "heart_rate"])
    t = np.arange(len(run["ecg.r_wave"])) * DT
    assert run["ecg.r_wave_valid"][t < 4.99].all() and not run["ecg.r_wave_valid"][t >= 5.0].any()
    assert not run["ecg.r_wave"][t >= 5.0].any() and run["ecg.r_wave"][t < 5.0].sum() >= 5
    assert not run["ventilator.inspiration_valid"][t >= 6.0].any() and not run["ventilator.inspiration"][t >= 6.0].any()
    assert not run["ecg.valid"][t >= 5.0].any(), "the R-R readout depends on the R-wave detection"
    assert np.ptp(run["heart_rate"][t >= 5.0]) == 0.0


def test_faulty_ventilator_events():
    missed = record(params(**{"ventilator.missed_inspiration_probability": 1.0}), 20.0, ["ventilator.inspiration"])
    extra = record(params(**{"ventilator.extra_inspiration_probability": 1.0}), 19.0,
                   ["ventilator.inspiration", "truth.inspiration"])
    assert missed["ventilator.inspiration"].sum() == 0
    assert extra["ventilator.inspiration"].sum() == 2 * extra["truth.inspiration"].sum() >= 8


def test_the_oracle_reads_the_current_beat():
    run = record(params(**{"ecg.oracle": True, "ecg.rate_noise": 0.0, "cardiac.variability": 0.1}), 20.0,
                 ["heart_rate", "truth.heart_rate"])
    np.testing.assert_array_equal(run["heart_rate"][1:], run["truth.heart_rate"][1:])


# --- 3. truth phases ------------------------------------------------------------------------------

def test_the_motion_phase_is_the_beat_phase_on_the_phantom_and_offset_on_the_template():
    phantom = record(params(), 5.0, ["truth.cardiac_phase", "truth.motion_cardiac_phase"])
    np.testing.assert_array_equal(phantom["truth.cardiac_phase"], phantom["truth.motion_cardiac_phase"])
    template = record(params(**{"cardiac.template": True}), 5.0, ["truth.cardiac_phase", "truth.motion_cardiac_phase"])
    offset = TemplateHeartbeat(2.0).locate(ANTERIOR)[1][1]
    difference = (template["truth.cardiac_phase"] - template["truth.motion_cardiac_phase"]) % 1.0
    np.testing.assert_allclose(difference, phase_of(offset, SYSTOLE_END), atol=1e-9)


def test_the_porcine_preset_runs_the_template_with_systole_varying_per_beat():
    p = params(**PORCINE)
    assert p.cardiac_template and p.respiration_offsets and not p.ecg_oracle
    plant = Plant(p)
    shares = set()
    for _ in range(2000):
        plant.step(DT, False)
        shares.add(round(systole_share(plant.cardiac.cycle_frequency, 1.5, p.cardiac_systole_slope), 6))
    assert len(shares) > 20


# --- 4. the tracker -------------------------------------------------------------------------------

def test_per_axis_noise_heavy_tails_and_their_standard_deviation():
    noise = {"tracker.position_noise.x": 0.5, "tracker.position_noise.y": 1.5, "tracker.position_noise.z": 2.5}
    names = ["tracker.x", "tracker.y", "tracker.z", "truth.F.x", "truth.F.y", "truth.F.z"]
    gaussian = record(params(**noise), 100.0, names)
    heavy = record(params(**noise, **{"tracker.noise_dof": 3.0}), 100.0, names)
    for run, kurtosis in ((gaussian, (2.8, 3.2)), (heavy, (6.0, 1e9))):
        error = np.column_stack([run[f"tracker.{a}"] - run[f"truth.F.{a}"] for a in "xyz"])
        np.testing.assert_allclose(error.std(axis=0), [0.5, 1.5, 2.5], rtol=0.12)
        k = np.mean((error / error.std(axis=0)) ** 4, axis=0)
        assert np.all((k > kurtosis[0]) & (k < kurtosis[1])), k


def test_a_noise_dof_of_two_or_less_is_refused():
    with pytest.raises(ValueError, match="'tracker.noise_dof'"):
        params(**{"tracker.noise_dof": 2.0}).validate()


def test_student_stream_has_unit_variance():
    draws = np.array([StudentStream(np.random.default_rng(1), 5.0).draw() for _ in range(3)])
    stream = StudentStream(np.random.default_rng(2), 5.0)
    samples = np.array([stream.draw() for _ in range(60000)])
    assert samples.std() == pytest.approx(1.0, rel=0.03) and draws.shape == (3, 3)


def test_the_field_bias_is_static_smooth_and_of_the_set_rms():
    field = FieldBias(1.0, 50.0, np.random.default_rng(4))
    points = np.random.default_rng(5).uniform(-500.0, 500.0, (5000, 3))
    bias = np.array([field.at(list(p)) for p in points])
    np.testing.assert_allclose(np.sqrt(np.mean(bias ** 2, axis=0)), 1.0, rtol=0.1)
    assert field.at([1.0, 2.0, 3.0]) == field.at([1.0, 2.0, 3.0])
    near = np.array([field.at(list(p + [0.5, 0.0, 0.0])) for p in points[:200]])
    assert np.abs(near - bias[:200]).max() < 0.5 * 1.0 * math.sqrt(2.0 / 3.0) * 3 / 50.0 * 1.01 + 1e-12


def test_the_plant_reports_the_field_bias_as_distortion():
    run = record(params(**{"tracker.field_bias": 2.0, "tracker.position_noise.x": 0.0,
                           "tracker.position_noise.y": 0.0, "tracker.position_noise.z": 0.0}), 5.0,
                 ["tracker.x", "truth.F.x", "truth.distortion.x"])
    np.testing.assert_allclose(run["tracker.x"] - run["truth.F.x"], run["truth.distortion.x"], atol=1e-12)
    assert np.ptp(run["truth.distortion.x"]) > 0.0, "the bias moves with the beating heart"


# --- 5. the safe default, bounded work --------------------------------------------------------------

def test_requests_alone_move_nothing_by_default():
    run = record(params(**{"operator.step_interval": 2.0, "operator.start_time": 1.0}), 10.0,
                 ["step_request", "truth.step_count", "truth.gait_phase"])
    assert run["step_request"].any() and run["truth.step_count"].max() == 0 and run["truth.gait_phase"].max() == 0
    direct = record(params(**{"operator.step_interval": 2.0, "operator.start_time": 1.0, "operator.direct": True}),
                    10.0, ["truth.step_count"])
    assert direct["truth.step_count"][-1] >= 3


def test_a_clock_advances_any_step_in_bounded_work():
    clock = CycleClock(1.16, 0.0, np.random.default_rng(0), event_lead=0.06)
    clock.advance(1e6)
    assert clock.cycles == pytest.approx(1.16e6, abs=2) and 0.0 <= clock.fraction < 1.0
    for dt in (1e9, 1e16, 1e300):
        clock.advance(dt)
        assert 0.0 <= clock.fraction <= 1.0 and math.isfinite(clock.frequency)
    varying = CycleClock(1.5, 0.1, np.random.default_rng(1), ectopic_probability=0.1, event_lead=0.06)
    varying.advance(3600.0)
    assert varying.cycles == pytest.approx(5400, rel=0.05), "an hour at 90 /min, beat by beat"


def test_a_plant_step_of_a_billion_seconds_returns():
    def too_long(*_):
        raise TimeoutError("the step did not return")

    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(20)
    try:
        plant = Plant(params(**PORCINE))
        for dt in (1e9, 1e12, 1e300):
            plant.step(dt, False)
        plant.step(DT, False)
        assert all(math.isfinite(v) for v in (plant.outputs["tracker.x"], plant.outputs["truth.cardiac_phase"]))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
