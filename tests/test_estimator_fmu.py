"""The estimator FMU through fmpy, scored against the plant's truth.

Closed loops run both built FMUs in the project's fmpy master; the standalone run
feeds the recorded tracker run to the estimator FMU with fmpy's own simulate.
"""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from closed_loop import closed_loop

from orchestration.analysis import metrics as m
from orchestration.runs.recording import DATA

RATES = {"100 Hz": 0.01, "68 Hz": 1.0 / 68.0}


# The estimator's requirements are asserted on the phantom read with the heart-rate oracle (the
# current beat's true rate at every sample); with the R-R readout, the default, some miss
# (docs/validation.md).
ORACLE = {"ecg.oracle": True}


def position_error(result, estimate="E.", truth="truth.E."):
    return m.distance(m.vectors(result, estimate), m.vectors(result, truth))


# --- convergence of E, whatever the respiration phase at the start (Fig. 3) ---------------------

CONVERGENCE_CASES = [(rate, seed, phase) for rate in RATES for seed, phase in
                     ((1, 0.0), (2, 0.25), (3, 0.5), (4, 0.75), (5, 0.125), (6, 0.625))]


@pytest.fixture(scope="module")
def convergence_runs(fmu_dir):
    return {case: closed_loop(4.0, {**ORACLE, "seed": case[1], "respiration.start_phase": case[2],
                                    "cardiac.start_phase": (0.37 * case[1]) % 1.0}, fmus=fmu_dir, dt=RATES[case[0]])
            for case in CONVERGENCE_CASES}


@pytest.mark.parametrize("case", CONVERGENCE_CASES, ids=lambda c: f"{c[0]}-seed{c[1]}-resp{c[2]}")
def test_E_converges_within_1mm_in_2s_and_half_a_mm_in_3s(convergence_runs, case):
    result = convergence_runs[case]
    error = position_error(result)
    assert m.settling_time(result.time, error, 1.0) <= 2.0
    assert m.settling_time(result.time, error, 0.5) <= 3.0
    # on the way, never more than 1 mm above the initial error
    assert error.max() <= error[0] + 1.0


# --- steady state, robot still (after 10 s) ------------------------------------------------------

@pytest.fixture(scope="module")
def stationary_runs(fmu_dir):
    return {(rate, seed): closed_loop(60.0, {**ORACLE, "seed": seed, "respiration.start_phase": (0.29 * seed) % 1.0,
                                             "cardiac.start_phase": (0.37 * seed) % 1.0}, fmus=fmu_dir, dt=RATES[rate])
            for rate in RATES for seed in (1, 2, 3)}


def after(result, start: float = 10.0) -> np.ndarray:
    return result.time > start


@pytest.mark.slow
@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("seed", (1, 2, 3))
def test_steady_state_rms_of_E_and_F(stationary_runs, rate, seed):
    result = stationary_runs[(rate, seed)]
    late = after(result)
    E = m.vectors(result, "E.") - m.vectors(result, "truth.E.")
    F = m.vectors(result, "F.") - m.vectors(result, "truth.F.")
    raw = m.vectors(result, "tracker.") - m.vectors(result, "truth.F.")
    assert m.rms(E[late]) <= 0.1
    assert m.rms(F[late]) <= 0.3
    assert m.rms(raw[late]) == pytest.approx(2.4, abs=0.1)  # the raw 3-D tracker noise it is judged against


@pytest.mark.slow
@pytest.mark.parametrize("rate", RATES)
def test_phase_errors_after_convergence_robot_still(stationary_runs, rate):
    resp, cardiac = [], []
    for seed in (1, 2, 3):
        result = stationary_runs[(rate, seed)]
        late = after(result)
        resp.append(np.mean(np.abs(m.respiration_phase_error(result["resp_phase"], result["truth.resp_phase"])[late])))
        cardiac.append(np.mean(np.abs(m.cardiac_phase_error(result["cardiac_phase"], result["truth.cardiac_phase"])[late])))
    assert max(resp) <= 0.01, resp
    # cardiac: the mean over noise realizations (a single run's error varies slowly: at 68 Hz
    # one seed in eight reaches about 2 %)
    assert np.mean(cardiac) <= 0.02, cardiac
    if rate == "100 Hz":
        assert max(cardiac) <= 0.02, cardiac


# --- stepping (Figs. 4-6) ------------------------------------------------------------------------

@pytest.fixture(scope="module", params=list(RATES))
def stepping_run(fmu_dir, request):
    return closed_loop(40.0, {**ORACLE, "operator.step_interval": 3.0, "operator.start_time": 5.0}, fmus=fmu_dir,
                       dt=RATES[request.param])


def test_E_follows_steps_without_lag(stepping_run):
    lags = m.step_lags(stepping_run.time, m.vectors(stepping_run, "E."), m.vectors(stepping_run, "truth.E."),
                       m.extending(stepping_run))
    assert len(lags) >= 8
    assert max(abs(lag) for lag in lags) <= 0.02, lags


def test_quaternion_stays_within_2_degrees_while_stepping(stepping_run):
    stepping = stepping_run["truth.stepping"] > 0.5
    angle = m.quaternion_angle(m.vectors(stepping_run, "q.", "wxyz"), m.vectors(stepping_run, "truth.q", "wxyz"))
    assert stepping.sum() > 500  # over 8 steps
    assert angle[stepping].max() <= 2.0


def test_phases_hold_while_the_robot_crawls_and_its_cardiac_motion_changes(stepping_run):
    late = after(stepping_run)
    # the cardiac motion the robot sees changes as it crawls
    C = m.vectors(stepping_run, "truth.C.")
    early_span, late_span = np.ptp(C[:400], axis=0), np.ptp(C[-400:], axis=0)
    assert np.max(np.abs(late_span / early_span - 1.0)) > 0.2
    resp = m.respiration_phase_error(stepping_run["resp_phase"], stepping_run["truth.resp_phase"])
    cardiac = m.cardiac_phase_error(stepping_run["cardiac_phase"], stepping_run["truth.cardiac_phase"])
    assert np.mean(np.abs(resp[late])) <= 0.01
    assert np.mean(np.abs(cardiac[late])) <= 0.02


# --- an unmodelled slip (the paper's disturbance at 15 s) --------------------------------------

@pytest.fixture(scope="module")
def slip_run(fmu_dir):
    return closed_loop(30.0, {**ORACLE, "operator.start_time": 10.0, "operator.step_interval": 8.0,
                              "slip.time": 15.0, "slip.distance": 3.0}, fmus=fmu_dir)


def test_E_recovers_within_1s_of_the_slip_and_the_filter_never_restarts(slip_run):
    error = position_error(slip_run)
    slipping = slip_run["truth.slipping"] > 0.5
    assert slipping.any() and (slip_run["drive.vL"][slipping] == 0).all()
    assert error[slipping].max() > 1.0  # the slip is felt
    assert m.recovery_time(slip_run.time, error, slipping, 1.0) <= 1.0
    status = slip_run.enumerations["status"]  # the FMU's items, by name
    assert status["RESTARTED"] not in set(slip_run["status"].astype(int)), "the filter restarted"
    assert status["DISTURBANCE"] in set(slip_run["status"][(slip_run.time >= 15.0) & (slip_run.time < 16.0)].astype(int))


def test_fourier_coefficients_reconverge_after_the_slip(slip_run):
    t = slip_run.time
    C = m.vectors(slip_run, "C.") - m.vectors(slip_run, "truth.C.")
    R = m.vectors(slip_run, "R.") - m.vectors(slip_run, "truth.R.")
    before = (t > 12.0) & (t < 15.0)
    settled = (t > 21.0) & (t < 30.0)  # after the second step, away from both events
    assert m.rms(C[settled]) <= 1.5 * m.rms(C[before]) + 0.05
    assert m.rms(R[settled]) <= 1.5 * m.rms(R[before]) + 0.05


# --- the FMU alone, driven by the recorded tracker run ------------------------------------------

def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    values = {"True": 1.0, "False": 0.0}
    data = np.array([[values.get(v, None) if v in values else float(v) for v in row] for row in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(rows[0])}


@pytest.mark.slow
def test_recorded_run_drives_the_estimator_alone_on_the_command_line(estimator_fmu, tmp_path):
    out = tmp_path / "estimate.csv"
    command = [str(Path(sys.executable).with_name("fmpy")), "simulate", str(estimator_fmu), "--input-file", str(DATA),
               "--stop-time", "20", "--output-interval", "0.01", "--output-file", str(out)]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    estimate, recorded = read_csv(out), read_csv(DATA)
    assert len(estimate["time"]) == len(recorded["time"]) == 2001
    error = m.distance(m.vectors(estimate, "E."), m.vectors(recorded, "truth.E."))
    assert m.settling_time(estimate["time"], error, 1.0) <= 2.0
    assert error[estimate["time"] > 3.0].max() <= 0.5
    lags = m.step_lags(estimate["time"], m.vectors(estimate, "E."), m.vectors(recorded, "truth.E."),
                       m.extending(recorded))  # a CSV without items: metrics.UNRECORDED_ITEMS
    assert len(lags) == 2 and max(map(abs, lags)) <= 0.02


def test_recorded_run_is_a_plant_run_of_the_current_interface(plant_fmu):
    recorded = read_csv(DATA)
    outputs = {v.name for v in fmpy.read_model_description(str(plant_fmu)).modelVariables if v.causality == "output"}
    assert set(recorded) - {"time"} <= outputs


def test_recorded_run_carries_every_estimator_input(estimator_fmu):
    # the ECG's and the ventilator's events too: the estimator alone runs as in the closed loop
    inputs = {v.name for v in fmpy.read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"}
    recorded = read_csv(DATA)
    assert inputs <= set(recorded)
    assert recorded["ecg.r_wave"].any() and recorded["ventilator.inspiration"].any()


# --- a well-formed FMU -------------------------------------------------------------------------

def test_fmpy_validate_finds_no_problems(estimator_fmu):
    assert fmpy.validation.validate_fmu(str(estimator_fmu)) == []


def test_every_variable_is_described_and_every_real_has_a_defined_unit(estimator_fmu):
    description = fmpy.read_model_description(str(estimator_fmu))
    units = {u.name for u in description.unitDefinitions}
    assert description.defaultExperiment is not None
    for v in description.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    names = {v.name for v in description.modelVariables}
    for name in ("E.x", "F.z", "R.y", "C.x", "Edot.z", "resp_phase", "cardiac_phase", "resp_rate_est",
                 "heart_rate_est", "step_permitted", "step_command", "status", "harmonics.cardiac.x",
                 "harmonics.respiration.z", "window.resp.lower", "window.cardiac.upper", "synchronize"):
        assert name in names, name


@pytest.mark.parametrize("name, value", [("window.cardiac.lower", 0.9), ("window.resp.lower", 0.5)])
def test_bad_parameters_discard_the_first_step_naming_the_parameter(estimator_fmu, name, value):
    """Values within their bounds that the parameters' own checks refuse (out of bounds, a
    value is refused at the set call: tests/test_parameter_bounds.py)."""
    messages = []
    result = fmpy.simulate_fmu(str(estimator_fmu), stop_time=0.1, output_interval=0.01, start_values={name: value},
                               debug_logging=True, logger=lambda *args: messages.append(str(args[-1])))
    assert len(result) <= 2, "fmpy ends the run at the discarded first step"
    assert any(name in message for message in messages), messages


def test_the_filter_starts_at_the_first_step_when_inputs_arrive_late(estimator_fmu):
    # a host that sets no input before initialization: the filter starts from the first doStep's inputs
    description = fmpy.read_model_description(str(estimator_fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    slave = fmpy.fmi2.FMU2Slave(guid=description.guid, unzipDirectory=fmpy.extract(str(estimator_fmu)),
                                modelIdentifier=description.coSimulation.modelIdentifier, instanceName="late")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.setReal([vr["tracker.x"], vr["tracker.y"], vr["tracker.qw"]], [5.0, -3.0, 1.0])
        for k in range(10):
            slave.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        assert slave.getReal([vr["E.x"], vr["E.y"]]) == pytest.approx([5.0, -3.0], abs=1e-6)
        slave.terminate()
    finally:
        slave.freeInstance()
