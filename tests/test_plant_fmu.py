"""The plant FMU run through fmpy: motion spectrum, sensor noise, gait, slip, phases,
parameter errors, model description and the fmpy command line."""
from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from plant_helpers import (
    DT,
    WXYZ,
    XYZ,
    cycle_spectrum,
    line,
    new_slave,
    peak,
    quaternion_conjugate,
    quaternion_product,
    rotate,
    rotation_vectors,
    run_with_operator,
    runs,
    set_parameters,
    simulate,
    vector,
    whole_cycles,
)

from fmu_common.parameters import declared
from plant_fmu.parameters import PlantParameters
from plant_fmu.robot import GaitPhase

EXTEND, RETRACT = GaitPhase.EXTEND, GaitPhase.RETRACT
STEP_START = {"operator.step_interval": 3.0, "operator.start_time": 2.0}


# --- shared simulations ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def default_run(plant_fmu):
    return simulate(plant_fmu, 60.0)


@pytest.fixture(scope="module")
def custom_run(plant_fmu):
    return simulate(plant_fmu, 60.0, {"respiration.frequency": 0.2, "respiration.amplitude": 6.0,
                                      "cardiac.frequency": 1.3, "seed": 3})


@pytest.fixture(scope="module")
def other_noise_run(plant_fmu):
    return simulate(plant_fmu, 30.0, {"tracker.position_noise.x": 0.7, "tracker.position_noise.y": 0.7, "tracker.position_noise.z": 0.7,
                                      "tracker.orientation_noise": 1.5})


@pytest.fixture(scope="module")
def stepping_run(plant_fmu):
    return run_with_operator(plant_fmu, 10.0, STEP_START)


@pytest.fixture(scope="module")
def short_step_run(plant_fmu):
    return run_with_operator(plant_fmu, 4.0, {**STEP_START, "robot.step_length": 5.0})


@pytest.fixture(scope="module")
def slip_run(plant_fmu):
    return simulate(plant_fmu, 10.0, {"slip.time": 6.0, "slip.distance": 3.0})


# --- 1. spectrum of the tracked motion ---------------------------------------------------------

def check_respiration_line(result, frequency, peak_to_peak):
    freqs, spectrum = cycle_spectrum(result["tracker.y"], DT, frequency)
    f, amplitude = peak(freqs, spectrum, (0.02, 50.0))
    assert f == pytest.approx(frequency), f"largest line of tracker.y at {f} Hz, not the respiration rate"
    # (A/2) cos(...) gives a single-sided line of A/2
    assert amplitude == pytest.approx(peak_to_peak / 2, abs=0.1), f"respiration line {amplitude:.3f} mm"


def check_cardiac_lines(result, frequency):
    freqs, spectrum = cycle_spectrum(result["tracker.y"], DT, frequency)
    f, _ = peak(freqs, spectrum, (0.8 * frequency, 1.3 * frequency))
    assert f == pytest.approx(frequency), f"cardiac peak at {f} Hz"
    harmonics = np.array([line(freqs, spectrum, h * frequency) for h in range(1, 6)])
    floor = np.median(spectrum[freqs > 8.0])  # tracker noise only up there
    carrying = int(np.sum(harmonics > 3.0 * floor))
    assert carrying >= 4, f"harmonics {np.round(harmonics, 3)} mm against a noise floor of {floor:.3f} mm"
    assert harmonics[1] >= 0.3 * harmonics[0], f"2nd harmonic {harmonics[1]:.3f} of 1st {harmonics[0]:.3f}"
    for h in range(1, 5):  # each harmonic is a local peak of the spectrum
        k = int(np.argmin(np.abs(freqs - h * frequency)))
        assert spectrum[k] == spectrum[k - 3:k + 4].max(), f"harmonic {h} is no peak"


def test_tracker_y_spectrum_has_the_respiration_line(default_run):
    check_respiration_line(default_run, 0.25, 4.0)


def test_tracker_y_spectrum_has_the_heart_rate_and_harmonics(default_run):
    check_cardiac_lines(default_run, 1.16)


def test_tracker_y_spectrum_follows_nondefault_settings(custom_run):
    check_respiration_line(custom_run, 0.2, 6.0)
    check_cardiac_lines(custom_run, 1.3)


def test_respiration_and_cardiac_truth_have_the_set_peak_to_peak(default_run, custom_run):
    for result, resp in ((default_run, 4.0), (custom_run, 6.0)):
        assert np.ptp(result["truth.R.y"]) == pytest.approx(resp, abs=1e-3)
        np.testing.assert_array_equal(result["truth.R.x"], 0.0)
        np.testing.assert_array_equal(result["truth.R.z"], 0.0)
        # the robot starts at the anterior reference point, where cardiac.amplitude is defined
        assert np.ptp(result["truth.C.y"]) == pytest.approx(2.0, abs=0.01)


def test_truth_f_is_e_plus_r_plus_c(default_run):
    total = vector(default_run, "truth.E.") + vector(default_run, "truth.R.") + vector(default_run, "truth.C.")
    np.testing.assert_allclose(vector(default_run, "truth.F."), total, atol=1e-9)


# --- 2. tracker noise --------------------------------------------------------------------------

def orientation_errors_deg(result) -> np.ndarray:
    """Per-axis rotation vector [deg] of the tracker's rotation relative to the truth (robot frame)."""
    relative = quaternion_product(quaternion_conjugate(vector(result, "truth.", WXYZ)),
                                  vector(result, "tracker.", WXYZ))
    return np.degrees(rotation_vectors(relative))


@pytest.mark.parametrize("run, sigma", [("default_run", 1.4), ("other_noise_run", 0.7)])
def test_tracker_position_noise_has_the_set_std_and_zero_mean(run, sigma, request):
    result = request.getfixturevalue(run)
    error = vector(result, "tracker.") - vector(result, "truth.F.")
    n = len(error)
    std, mean = error.std(axis=0), error.mean(axis=0)
    assert np.all(np.abs(std / sigma - 1.0) < 0.05), f"std per axis {std} mm, set {sigma} mm"
    assert np.all(np.abs(mean) < 4.0 * sigma / math.sqrt(n)), f"mean per axis {mean} mm"
    corr = np.corrcoef(error.T)[np.triu_indices(3, 1)]
    assert np.all(np.abs(corr) < 0.06), f"axes correlated: {corr}"


@pytest.mark.parametrize("run, sigma", [("default_run", 0.5), ("other_noise_run", 1.5)])
def test_tracker_orientation_noise_has_the_set_std_per_axis(run, sigma, request):
    result = request.getfixturevalue(run)
    errors = orientation_errors_deg(result)
    std, mean = errors.std(axis=0), errors.mean(axis=0)
    assert np.all(np.abs(std / sigma - 1.0) < 0.05), f"std per axis {std} deg, set {sigma} deg"
    assert np.all(np.abs(mean) < 4.0 * sigma / math.sqrt(len(errors))), f"mean per axis {mean} deg"


def test_tracker_quaternion_is_unit_with_nonnegative_w(default_run):
    q = vector(default_run, "tracker.", WXYZ)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert q[:, 0].min() >= 0.0


@pytest.fixture(scope="module")
def oracle_run(plant_fmu):
    return simulate(plant_fmu, 60.0, {"ecg.oracle": True})


def test_rate_readouts_are_noisy_true_rates(default_run, oracle_run):
    np.testing.assert_array_equal(default_run["truth.resp_rate"], 0.25)
    np.testing.assert_array_equal(oracle_run["truth.heart_rate"], 1.16)
    for run, name, rate, sigma in ((default_run, "resp_rate", 0.25, 0.002), (oracle_run, "heart_rate", 1.16, 0.01)):
        readout = run[name]
        assert readout.mean() == pytest.approx(rate, abs=4 * sigma / math.sqrt(len(readout))), name
        assert readout.std() == pytest.approx(sigma, rel=0.05), name


def test_the_heart_rate_is_read_from_the_last_completed_r_r_interval_by_default(default_run):
    r_waves = np.nonzero(default_run["ecg.r_wave"])[0]
    readout = default_run["heart_rate"]
    assert len(r_waves) == pytest.approx(60.0 * 1.16, abs=1.5)
    held = np.split(readout, r_waves)  # one reading per R-R interval, held until the next R wave
    assert all(np.ptp(part) == 0.0 for part in held), "the readout changes only at an R wave"
    readings = np.array([part[0] for part in held[2:]])  # each from a completed interval
    sigma = 0.01
    assert readings.mean() == pytest.approx(1.16, abs=4 * sigma / math.sqrt(len(readings)))
    assert readings.std() == pytest.approx(sigma, rel=0.35), "one noise draw per reading"


# --- 3. seeds ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def seeded_runs(plant_fmu):
    return [simulate(plant_fmu, 10.0, {"seed": seed}) for seed in (7, 7, 8)]


def test_same_seed_gives_identical_outputs(seeded_runs):
    first, again, _ = seeded_runs
    assert first.dtype.names == again.dtype.names
    differing = [n for n in first.dtype.names if not np.array_equal(first[n], again[n])]
    assert differing == [], f"outputs differ between two runs with one seed: {differing}"


def test_another_seed_changes_the_noise_but_not_the_truth(seeded_runs):
    first, _, other = seeded_runs
    noisy = ["tracker." + c for c in XYZ + WXYZ] + ["resp_rate", "heart_rate"]
    for name in noisy:
        assert np.mean(first[name] != other[name]) > 0.99, f"{name} is the same for seeds 7 and 8"
    for name in first.dtype.names:
        if name.startswith("truth.") or name == "time":
            np.testing.assert_array_equal(first[name], other[name], err_msg=name)
    np.testing.assert_array_equal(vector(first, "truth.E.")[0], vector(first, "truth.E.")[-1])


# --- 4. a step ---------------------------------------------------------------------------------

def step_spans(result) -> list[dict]:
    """Index ranges of each step's extension and retraction and the samples around the step."""
    gait = result["truth.gait_phase"]
    spans = []
    for (e0, e1), (r0, r1) in zip(runs(gait == EXTEND), runs(gait == RETRACT)):
        start = int(np.flatnonzero(result["truth.stepping"][:e0] == 0)[-1]) + 1
        spans.append(dict(start=start, extend=(e0, e1), retract=(r0, r1)))
    return spans


def check_step(result, step_length: float):
    spans = step_spans(result)
    assert spans, "no step happened"
    E = vector(result, "truth.E.")
    vmean = 0.5 * (result["drive.vL"] + result["drive.vR"])
    for n, span in enumerate(spans):
        (e0, e1), (r0, r1) = span["extend"], span["retract"]
        before, after = E[e0], E[e1]
        chord = after - before
        assert np.linalg.norm(chord) == pytest.approx(step_length, abs=0.1), f"step {n}: chord {chord}"
        q = vector(result, "truth.", WXYZ)[span["start"] - 1]
        x_axis, y_axis = rotate(q, np.array([1.0, 0.0, 0.0])), rotate(q, np.array([0.0, 1.0, 0.0]))
        assert chord @ x_axis > 0.99 * np.linalg.norm(chord), f"step {n} not along the heading {x_axis}"
        assert abs(chord @ y_axis) < 0.1, f"step {n}: {chord @ y_axis:.3f} mm sideways"
        # the velocity sampled at t holds over [t, t + DT)
        assert np.sum(vmean[e0:e1]) * DT == pytest.approx(step_length, abs=1e-9), f"step {n} extension"
        assert np.sum(vmean[r0:r1]) * DT == pytest.approx(-step_length, abs=1e-9), f"step {n} retraction"
        assert np.all(vmean[e1:r0] == 0.0) and np.all(vmean[span["start"]:e0] == 0.0)
        assert np.ptp(E[e1:r1 + 20], axis=0).max() == 0.0, f"step {n}: E moved after the extension"
        assert np.ptp(E[span["start"] - 20:e0 + 1], axis=0).max() == 0.0, f"step {n}: E moved before it"
    return spans


def test_a_step_moves_e_by_the_step_length_along_the_heading(stepping_run):
    assert len(check_step(stepping_run, 8.0)) == 3


def test_a_step_of_another_length(short_step_run):
    assert len(check_step(short_step_run, 5.0)) == 1


def test_step_count_increments_once_per_step(stepping_run):
    count, stepping = stepping_run["truth.step_count"], stepping_run["truth.stepping"]
    steps = runs(stepping)
    assert len(steps) == 3 and count[0] == 0 and count[-1] == 3
    assert np.all(np.diff(count) >= 0) and np.all(np.diff(count) <= 1)
    for n, (begin, end) in enumerate(steps):
        assert count[begin] == n and count[end] == n + 1, f"step {n}"
        # the command goes in over the step from t[begin - 1]; the back foot is attached at t[end]
        assert (end - begin + 1) * DT == pytest.approx(0.1 + 0.5 + 0.1 + 0.1 + 0.5 + 0.1), "step duration"


def test_front_suction_is_released_during_the_extension(stepping_run):
    gait = stepping_run["truth.gait_phase"]
    extending = gait == EXTEND
    assert extending.any()
    assert not stepping_run["suction.front"][extending].any()
    assert stepping_run["suction.back"][extending].all()
    retracting = gait == RETRACT
    assert stepping_run["suction.front"][retracting].all() and not stepping_run["suction.back"][retracting].any()
    idle = gait == 0
    assert stepping_run["suction.front"][idle].all() and stepping_run["suction.back"][idle].all()


def test_a_foot_is_detached_from_its_release_until_its_attachment_completes(stepping_run):
    # suction.* is true only while the foot holds: false through its release, its motion
    # and its attachment, the same for both feet
    gait, front, back = (stepping_run[n] for n in ("truth.gait_phase", "suction.front", "suction.back"))
    detached = {"front during RELEASE_FRONT (1)": not front[gait == 1].any(),
                "front during ATTACH_FRONT (3)": not front[gait == 3].any(),
                "back during RELEASE_BACK (4)": not back[gait == 4].any(),
                "back during ATTACH_BACK (6)": not back[gait == 6].any(),
                "front otherwise": front[(gait == 0) | (gait >= 4)].all(),
                "back otherwise": back[gait <= 3].all()}
    assert all(detached.values()), f"suction conventions: {detached}"


def test_step_request_clears_when_the_step_starts(stepping_run):
    request, stepping, t = stepping_run["step_request"], stepping_run["truth.stepping"], stepping_run["time"]
    starts = [begin for begin, _ in runs(stepping)]
    assert t[runs(request)[0][0]] == pytest.approx(2.0), "first request at operator.start_time"
    for begin in starts:
        assert request[begin - 1] and not request[begin], f"step starting at {t[begin]:.2f} s"
    assert not np.any(request & stepping)


def test_next_request_comes_step_interval_after_the_step_onset(stepping_run):
    # operator.step_interval: "Time from one step onset to the operator's next request";
    # the onset is the start of the extension
    t = stepping_run["time"]
    onsets = [t[e0] for e0, _ in runs(stepping_run["truth.gait_phase"] == EXTEND)]
    requests = [t[begin] for begin, _ in runs(stepping_run["step_request"])]
    gaps = [r - o for o, r in zip(onsets, requests[1:])]
    assert gaps == pytest.approx([3.0] * len(gaps), abs=DT / 2), \
        f"onsets {np.round(onsets, 2)} s, requests {np.round(requests, 2)} s"


def test_a_command_during_a_step_neither_restarts_nor_queues_a_step(plant_fmu):
    # requests every 0.2 s: the operator presses again and again while the robot is busy
    result = run_with_operator(plant_fmu, 6.0, {"operator.step_interval": 0.2, "operator.start_time": 1.0})
    gait, t = result["truth.gait_phase"], result["time"]
    pressed_mid_step = result["step_command"] & result["truth.stepping"]
    assert pressed_mid_step.sum() > 20
    steps = runs(result["truth.stepping"])
    assert len(steps) >= 3
    for begin, end in steps[:-1]:
        assert (end - begin + 1) * DT == pytest.approx(1.4), f"step at {t[begin]:.2f} s was disturbed"
        phases = gait[begin:end]
        order = [int(p) for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
        assert order == [1, 2, 3, 4, 5, 6], f"gait phases {order} in the step at {t[begin]:.2f} s"
    assert result["truth.step_count"][-1] == len(steps) - int(result["truth.stepping"][-1])


# --- 5. slip -----------------------------------------------------------------------------------

def test_slip_moves_e_backward_by_the_slip_distance_without_drive(slip_run):
    t, E = slip_run["time"], vector(slip_run, "truth.E.")
    before, after = np.searchsorted(t, 6.0 - 1e-9), np.searchsorted(t, 6.25 - 1e-9)
    assert np.ptp(E[:before + 1], axis=0).max() == 0.0 and np.ptp(E[after:], axis=0).max() == 0.0, \
        "E moves outside the slip"
    moved = E[after] - E[before]
    assert np.linalg.norm(moved) == pytest.approx(3.0, abs=0.1)
    heading = rotate(vector(slip_run, "truth.", WXYZ)[before], np.array([1.0, 0.0, 0.0]))
    assert moved @ heading < -0.99 * np.linalg.norm(moved), "slip.direction 180 is backward"
    np.testing.assert_array_equal(slip_run["drive.vL"], 0.0)
    np.testing.assert_array_equal(slip_run["drive.vR"], 0.0)
    assert not slip_run["truth.stepping"].any() and slip_run["truth.step_count"].max() == 0


def test_slipping_flag_is_true_only_during_the_slip(slip_run):
    t, slipping = slip_run["time"], slip_run["truth.slipping"]
    spans = runs(slipping)
    assert len(spans) == 1, f"slipping spans {[(t[a], t[b - 1]) for a, b in spans]}"
    (begin, end), = spans
    assert t[begin] == pytest.approx(6.0) and t[end] == pytest.approx(6.25)


# --- 6. phases ---------------------------------------------------------------------------------

def test_respiration_phase_covers_minus_one_to_one(default_run):
    phase = default_run["truth.resp_phase"]
    assert phase.min() == pytest.approx(-1.0, abs=1e-9) and 0.99 < phase.max() < 1.0
    assert np.all((phase >= -1.0) & (phase < 1.0))
    whole = whole_cycles(phase, DT, 0.25)
    assert np.mean(whole >= 0.0) == pytest.approx(0.5, abs=2 * DT / 4.0), "1:1 inspiration"


def test_respiration_phase_zero_is_end_expiration(default_run):
    phase, ry = default_run["truth.resp_phase"], default_run["truth.R.y"]
    assert np.all(ry[np.abs(phase) < 1e-9] == pytest.approx(2.0)), "R.y at phase 0 is its maximum"
    assert np.all(ry[np.abs(phase) > 0.995] < -1.999), "R.y at phase +-1 is its minimum"
    assert abs(phase[np.argmax(ry)]) < 1e-9 and abs(phase[np.argmin(ry)]) > 0.99
    inspiring = (phase > 0.01) & (phase < 0.99)
    assert np.all(np.diff(ry)[inspiring[:-1] & inspiring[1:]] < 0), "inspiration moves the heart inferior"


@pytest.fixture(scope="module")
def ie_half_run(plant_fmu):
    return simulate(plant_fmu, 30.0, {"respiration.ie_ratio": 0.5})


def test_inspiration_takes_a_third_of_the_cycle_at_ratio_half(ie_half_run):
    phase, t = ie_half_run["truth.resp_phase"], ie_half_run["time"]
    inspirations = runs(phase >= 0.0)
    durations = [(b - a) * DT for a, b in inspirations[:-1]]
    cycles = np.diff([t[a] for a, _ in inspirations])
    assert len(durations) >= 6
    assert durations == pytest.approx([4.0 / 3.0] * len(durations), abs=DT * 1.01)
    assert cycles == pytest.approx([4.0] * len(cycles), abs=1e-9)
    assert np.ptp(ie_half_run["truth.R.y"]) == pytest.approx(4.0, abs=1e-3)
    assert phase.min() >= -1.0 and phase.max() < 1.0


def test_cardiac_phase_covers_zero_to_one_and_wraps_at_the_heart_rate(default_run):
    phase, t = default_run["truth.cardiac_phase"], default_run["time"]
    assert phase.min() == 0.0 and 0.985 < phase.max() < 1.0
    wraps = np.flatnonzero(np.diff(phase) < 0) + 1
    assert len(wraps) == math.floor(60.0 * 1.16)
    period = (t[wraps[-1]] - t[wraps[0]]) / (len(wraps) - 1)
    assert period == pytest.approx(1 / 1.16, rel=1e-3)
    rising = np.diff(phase)[np.diff(phase) > 0]
    np.testing.assert_allclose(rising, 1.16 * DT, rtol=1e-6)


def test_cardiac_fundamental_peaks_at_phase_zero(default_run):
    phase, cy = default_run["truth.cardiac_phase"], default_run["truth.C.y"]
    basis = np.column_stack([np.cos(2 * np.pi * phase), np.sin(2 * np.pi * phase), np.ones_like(phase)]
                            + [f(2 * np.pi * h * phase) for h in range(2, 6) for f in (np.cos, np.sin)])
    (c, s, *_), *_ = np.linalg.lstsq(basis, cy, rcond=None)
    assert math.hypot(c, s) > 0.5, "C.y has a fundamental"
    assert abs(math.degrees(math.atan2(s, c))) < 1.0, f"fundamental of C.y peaks at {math.atan2(s, c)} rad"


def test_start_phases_set_the_initial_phases(plant_fmu):
    result = simulate(plant_fmu, 1.0, {"respiration.start_phase": 0.25, "cardiac.start_phase": 0.6})
    assert result["truth.resp_phase"][0] == pytest.approx(0.5)
    assert result["truth.R.y"][0] == pytest.approx(0.0, abs=1e-12)
    assert result["truth.cardiac_phase"][0] == pytest.approx(0.6)


# --- 7. bad parameters -------------------------------------------------------------------------

# Within their declared bounds, refused by the parameters' own checks at exitInitializationMode
# (out of bounds, a value is refused at the set call: tests/test_parameter_bounds.py).
BAD_PARAMETERS = [("robot.step_length", 30.0), ("tracker.noise_dof", 1.5)]
OUT_OF_BOUNDS = [("respiration.frequency", -0.25), ("tracker.position_noise.x", -0.5)]


def start_with(fmu: Path, values: dict, logger=None):
    """Instantiate and initialize with parameter values; returns the slave and the first
    doStep's error, if any."""
    slave = new_slave(fmu, "plant", logger=logger)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    set_parameters(slave, fmu, values)
    slave.exitInitializationMode()
    try:
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=DT)
    except FMICallException as error:
        return slave, error
    return slave, None


def run_good_instance(fmu: Path) -> list[float]:
    slave, error = start_with(fmu, {})
    assert error is None, error
    try:
        for i in range(1, 10):
            slave.doStep(currentCommunicationPoint=i * DT, communicationStepSize=DT)
        table = {v.name: v.valueReference for v in fmpy.read_model_description(str(fmu)).modelVariables}
        values = slave.getReal([table["tracker.y"], table["truth.F.y"]])
        slave.terminate()
    finally:
        slave.freeInstance()
    return values


@pytest.mark.parametrize("name, value", BAD_PARAMETERS)
def test_bad_parameter_is_logged_naming_it_and_every_step_is_discarded(plant_fmu, name, value):
    # pythonfmu cannot return fmi2Error from initialization; an exception there would be
    # fmi2Fatal and crash the host on freeInstance, so the error surfaces as fmi2Discard
    messages = []
    slave, error = start_with(plant_fmu, {name: value}, logger=lambda status, text: messages.append((status, text)))
    try:
        assert error is not None, f"{name} = {value} was accepted"
        assert error.function == "fmi2DoStep" and error.status == 2, "fmi2Discard"
        assert any(name in text and status == 3 for status, text in messages), f"log: {messages}"
        with pytest.raises(FMICallException):
            slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=DT)
    finally:
        slave.freeInstance()
    # the host goes on: another instance with good parameters runs
    assert all(math.isfinite(v) for v in run_good_instance(plant_fmu))


FREE_AFTER_FAILURE = """
import gc, sys
from pathlib import Path
fmu, tests, name, value = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], float(sys.argv[4])
sys.path.insert(0, str(tests))
from test_plant_fmu import run_good_instance, start_with
slave, error = start_with(fmu, {name: value})
assert error is not None and error.status == 2, error
slave.freeInstance()
source = (tests / "test_plant_fmu.py").read_text()
for _ in range(50):  # the host goes on with its own work ...
    gc.collect()
    compile(source, "test_plant_fmu.py", "exec")
print(run_good_instance(fmu))  # ... and runs another instance
"""


@pytest.mark.slow
@pytest.mark.parametrize("name, value", BAD_PARAMETERS)
def test_host_survives_freeing_an_instance_with_a_bad_parameter(plant_fmu, name, value):
    tests = Path(__file__).parent
    done = subprocess.run([sys.executable, "-c", FREE_AFTER_FAILURE, str(plant_fmu), str(tests), name, str(value)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (f"the host died with exit code {done.returncode} after freeInstance of the failed "
                                  f"instance: {done.stderr[-1500:]}")
    assert done.stdout.strip().startswith("[")


def test_bad_parameter_stops_fmpy_simulate_at_the_start(plant_fmu):
    messages = []
    result = simulate(plant_fmu, 1.0, {"robot.step_length": 30.0}, debug_logging=True,
                      logger=lambda *args: messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1])))
    assert len(result) <= 2, "fmpy stops at the first discarded step"
    assert any("robot.step_length" in m for m in messages), messages
    assert len(simulate(plant_fmu, 0.1)) == 11, "the host can simulate again"


@pytest.mark.parametrize("name, value", OUT_OF_BOUNDS)
def test_a_parameter_out_of_bounds_is_refused_at_the_set_and_the_host_goes_on(plant_fmu, name, value):
    messages = []
    slave = new_slave(plant_fmu, "plant", logger=lambda status, text: messages.append((status, text)))
    try:
        slave.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException) as refused:
            set_parameters(slave, plant_fmu, {name: value})
        assert refused.value.function == "fmi2SetReal" and refused.value.status == 3, "fmi2Error"
        assert any(f"{name} = {value:g} is outside its range" in text and status == 3 for status, text in messages)
    finally:
        slave.freeInstance()
    assert all(math.isfinite(v) for v in run_good_instance(plant_fmu))


# --- 8. model description ----------------------------------------------------------------------

def fmpy_script() -> str:
    return str(Path(sys.executable).with_name("fmpy"))


def test_fmpy_validate_finds_no_problems(plant_fmu):
    done = subprocess.run([fmpy_script(), "validate", str(plant_fmu)], capture_output=True, text=True)
    assert done.returncode == 0, f"fmpy validate: {done.stdout}{done.stderr}"
    assert fmpy.validation.validate_fmu(str(plant_fmu)) == []


@pytest.fixture(scope="module")
def model_description(plant_fmu):
    return fmpy.read_model_description(str(plant_fmu), validate=False)


def test_every_variable_has_a_description(model_description):
    missing = [v.name for v in model_description.modelVariables if not (v.description or "").strip()]
    assert missing == []


def test_real_variables_have_defined_units(model_description):
    defined = {u.name for u in model_description.unitDefinitions}
    types = {t.name: t for t in model_description.typeDefinitions}
    for v in model_description.modelVariables:
        if v.type != "Real":
            continue
        assert v.unit in defined, f"{v.name}: unit {v.unit!r} not in UnitDefinitions {sorted(defined)}"
        if v.declaredType is not None:
            assert types[v.declaredType.name].unit == v.unit, v.name


def test_default_experiment_exists(model_description):
    experiment = model_description.defaultExperiment
    assert experiment is not None
    assert float(experiment.startTime) == 0.0 and float(experiment.stopTime) > 0.0
    assert float(experiment.stepSize) > 0.0


def test_parameters_match_the_core_declarations(model_description):
    table = {v.name: v for v in model_description.modelVariables}
    defaults = PlantParameters()
    for field, meta in declared(defaults):
        v = table.get(meta["name"])
        assert v is not None and v.causality == "parameter", meta["name"]
        default = getattr(defaults, field.name)
        if v.type == "Boolean":
            assert v.start.lower() == str(default).lower(), meta["name"]
        else:
            assert float(v.start) == pytest.approx(float(default)), meta["name"]
        if v.type == "Real":
            assert v.unit == (meta["unit"] or "1"), meta["name"]
    outputs = {v.name for v in model_description.modelVariables if v.causality == "output"}
    assert {"tracker.y", "truth.E.x", "truth.resp_phase", "step_request"} <= outputs
    assert table["step_command"].causality == "input" and table["step_command"].type == "Boolean"


# --- 9. the fmpy command line ------------------------------------------------------------------

def read_output_csv(path: Path) -> dict[str, np.ndarray]:
    """fmpy's CSV (Booleans written as True/False, which fmpy.util.read_csv cannot read back)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    convert = {"True": 1.0, "False": 0.0}
    data = np.array([[convert[s] if s in convert else float(s) for s in row] for row in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def fmpy_simulate(fmu: Path, out: Path, *extra: str) -> dict[str, np.ndarray]:
    command = [fmpy_script(), "simulate", str(fmu), "--stop-time", "30", "--output-interval", "0.01",
               "--output-file", str(out), *extra]
    done = subprocess.run(command, capture_output=True, text=True, cwd=out.parent)
    assert done.returncode == 0, f"{' '.join(command)}: {done.stderr[-2000:]}"
    return read_output_csv(out)


def test_cli_simulate_with_defaults_keeps_the_robot_still(plant_fmu, tmp_path):
    result = fmpy_simulate(plant_fmu, tmp_path / "out.csv")
    assert len(result["time"]) == 3001 and result["time"][-1] == pytest.approx(30.0)
    for axis in XYZ:
        assert np.ptp(result["truth.E." + axis]) == 0.0, f"truth.E.{axis} moves"
    assert result["truth.step_count"].max() == 0
    assert np.ptp(result["tracker.y"]) > 4.0, "the heart still moves"


def test_cli_simulate_with_a_step_interval_crawls(plant_fmu, tmp_path):
    result = fmpy_simulate(plant_fmu, tmp_path / "out.csv", "--start-values", "operator.step_interval", "3",
                           "operator.direct", "true")
    moved = np.linalg.norm(vector(result, "truth.E.")[-1] - vector(result, "truth.E.")[0])
    assert result["truth.step_count"][-1] > 0 and moved > 5.0, (
        f"{result['truth.step_count'][-1]:.0f} steps, E moved {moved:.2f} mm; step_request was pending "
        f"{result['step_request'].mean():.0%} of the time")


def test_cli_simulate_with_a_step_command_input_crawls(plant_fmu, tmp_path):
    t = np.round(np.arange(0.0, 30.0 + DT / 2, DT), 2)
    command = ((t % 3.0) >= 2.0) & ((t % 3.0) < 2.2)  # press the button for 0.2 s every 3 s from t = 2 s
    inputs = tmp_path / "in.csv"
    np.savetxt(inputs, np.column_stack([t, command]), delimiter=",", header="time,step_command",
               comments="", fmt=["%.2f", "%d"])
    result = fmpy_simulate(plant_fmu, tmp_path / "out.csv", "--input-file", str(inputs))
    assert result["truth.step_count"][-1] == 9
    moved = np.linalg.norm(vector(result, "truth.E.")[-1] - vector(result, "truth.E.")[0])
    assert moved > 20.0, f"E moved {moved:.2f} mm in 9 steps"
