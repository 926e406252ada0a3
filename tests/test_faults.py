"""Faults injected by the plant and what the estimator does about them, through the FMUs."""
from __future__ import annotations

import numpy as np
import pytest
from closed_loop import closed_loop

from orchestration.analysis import metrics as m

# The faults on the phantom read with the heart-rate oracle: a rate step is seen at once there,
# one R-R interval late with the default readout.
ORACLE = {"ecg.oracle": True}


# The estimator told that its readout is the oracle's current-beat rate, not an R-R interval: its
# heart_rate_est is then the filter's, which follows the readout (with an R-R interval it is the
# beat clock's, which follows a step of the rate over several beats)
ORACLE_READOUT = {"ecg.rr_interval": False}


def status(result, name: str) -> int:
    """The value of the estimator's status item `name`, as the run's record names it (from its FMU)."""
    return result.enumerations["status"][name]


def outputs_are_finite(result) -> bool:
    return bool(np.isfinite(result.data).all())


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_2s_dropout_while_still_keeps_E_within_half_a_mm_and_the_phases_within_3_percent(fmu_dir, seed):
    result = closed_loop(20.0, {**ORACLE, "seed": seed, "dropout.time": 10.0, "dropout.duration": 2.0}, fmus=fmu_dir)
    dropout = result["truth.dropout"] > 0.5
    assert dropout.sum() == 200 and not result["tracker.valid"][dropout].any()
    after = result.time >= 5.0  # converged before the dropout
    error = m.distance(m.vectors(result, "E."), m.vectors(result, "truth.E."))
    assert error[after].max() <= 0.5
    window = (result.time >= 10.01) & (result.time <= 12.0)
    assert (result["status"][window] == status(result, "COASTING")).all()  # the status says so
    resp = m.respiration_phase_error(result["resp_phase"], result["truth.resp_phase"])
    cardiac = m.cardiac_phase_error(result["cardiac_phase"], result["truth.cardiac_phase"])
    assert np.abs(resp[window]).max() <= 0.03 and np.abs(cardiac[window]).max() <= 0.03
    assert outputs_are_finite(result)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_outlier_bursts_are_gated_and_cost_little_accuracy(fmu_dir, seed):
    clean = closed_loop(40.0, {**ORACLE, "seed": seed}, fmus=fmu_dir)
    dirty = closed_loop(40.0, {**ORACLE, "seed": seed, "outlier.probability": 0.05, "outlier.magnitude": 10.0}, fmus=fmu_dir)
    late = dirty.time > 10.0

    def E_rms(result):
        return m.rms((m.vectors(result, "E.") - m.vectors(result, "truth.E."))[late])
    assert E_rms(dirty) <= 1.5 * E_rms(clean)
    outliers = dirty["truth.outlier"] > 0.5
    assert outliers.sum() > 150
    # a sample at t is judged in the step to t + h: its status is the next row's
    assert (dirty["status"][1:][outliers[:-1]] == status(dirty, "REJECTED")).all(), "an outlier passed the gate unflagged"


def test_quaternion_glitches_do_not_turn_the_estimate(fmu_dir):
    plant = {"quaternion.glitch_probability": 0.05, "operator.step_interval": 3.0, "operator.start_time": 5.0}
    result = closed_loop(30.0, {**ORACLE, **plant}, fmus=fmu_dir)
    glitches = result["truth.q_glitch"] > 0.5
    assert glitches.sum() > 50
    measured = m.vectors(result, "tracker.q", "wxyz")
    norms = np.linalg.norm(measured, axis=1)
    assert (np.abs(norms[glitches] - 1.0) > 0.1).any() and (measured[glitches][:, 0] < 0).any()
    angle = m.quaternion_angle(m.vectors(result, "q.", "wxyz"), m.vectors(result, "truth.q", "wxyz"))
    assert angle[result.time > 1.0].max() <= 2.0
    assert np.allclose(np.linalg.norm(m.vectors(result, "q.", "wxyz"), axis=1), 1.0)


@pytest.mark.slow
def test_stopped_readouts_hold_their_value_and_the_rates_are_kept(fmu_dir):
    result = closed_loop(20.0, {**ORACLE, "ecg.stop_time": 5.0, "ventilator.stop_time": 5.0}, fmus=fmu_dir)
    stopped = result.time >= 5.0
    assert not result["ecg.valid"][stopped].any() and result["ecg.valid"][~stopped].all()
    assert np.ptp(result["heart_rate"][stopped]) == 0.0 and np.ptp(result["resp_rate"][stopped]) == 0.0
    assert result["heart_rate_est"][-1] == pytest.approx(1.16, rel=0.005)
    assert result["resp_rate_est"][-1] == pytest.approx(0.25, rel=0.005)
    assert outputs_are_finite(result)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_20_percent_heart_rate_step_with_the_ecg_stopped_is_followed_within_2_percent_in_5_s(fmu_dir, seed):
    plant = {"seed": seed, "ecg.stop_time": 10.0, "cardiac.step_time": 15.0, "cardiac.step_factor": 1.2}
    result = closed_loop(30.0, {**ORACLE, **plant}, ORACLE_READOUT, fmus=fmu_dir)
    assert not result["ecg.valid"][result.time >= 10.0].any()
    error = result["heart_rate_est"] / result["truth.heart_rate"] - 1.0
    assert np.abs(error[(result.time > 10.0) & (result.time < 15.0)]).max() <= 0.005  # no change: none found
    assert np.abs(error[result.time >= 20.0]).max() <= 0.02
    phase = m.cardiac_phase_error(result["cardiac_phase"], result["truth.cardiac_phase"])
    assert np.abs(phase[result.time >= 25.0]).mean() <= 0.03  # the phase is locked on again
    assert outputs_are_finite(result)


@pytest.mark.slow
def test_a_respiration_rate_step_with_the_ventilator_stopped_is_followed(fmu_dir):
    plant = {"ventilator.stop_time": 10.0, "respiration.step_time": 20.0, "respiration.step_factor": 1.2}
    result = closed_loop(60.0, {**ORACLE, **plant}, fmus=fmu_dir)
    error = result["resp_rate_est"] / result["truth.resp_rate"] - 1.0
    assert np.abs(error[result.time >= 40.0]).max() <= 0.02  # four breaths' window, then confirmed
    phase = m.respiration_phase_error(result["resp_phase"], result["truth.resp_phase"])
    assert np.abs(phase[result.time >= 45.0]).mean() <= 0.03


def test_several_slips_are_each_recovered(fmu_dir):
    result = closed_loop(30.0, {**ORACLE, "slip.time": 8.0, "slip.count": 3, "slip.interval": 6.0, "slip.distance": 3.0}, fmus=fmu_dir)
    error = m.distance(m.vectors(result, "E."), m.vectors(result, "truth.E."))
    slips = m.runs(result["truth.slipping"] > 0.5)
    assert len(slips) == 3
    for start, stop in slips:
        settle = m.settling_time(result.time[stop:start + 500], error[stop:start + 500], 1.0)
        assert settle - result.time[stop] <= 1.0


def test_a_distortion_drift_moves_the_measurement_and_is_reported_in_truth(fmu_dir):
    result = closed_loop(20.0, {**ORACLE, "distortion.time": 5.0, "distortion.rate": 0.2}, fmus=fmu_dir)
    drift = m.vectors(result, "truth.distortion.")
    assert np.linalg.norm(drift[-1]) == pytest.approx(0.2 * 15.0, rel=1e-6)
    assert outputs_are_finite(result)


@pytest.mark.slow
def test_a_20_percent_heart_rate_step_with_the_rr_readout_stopped_is_followed_by_the_r_waves(fmu_dir):
    """The monitor's R-R readout (no oracle) stops at 10 s while the R waves go on: heart_rate_est
    is the beat clock's, within 2 % in 5 s of the step (measured 2.54 s)."""
    plant = {"ecg.stop_time": 10.0, "cardiac.step_time": 15.0, "cardiac.step_factor": 1.2}
    result = closed_loop(25.0, plant, fmus=fmu_dir)
    assert result.error is None, result.error
    assert not result["ecg.valid"][result.time >= 10.0].any() and result["ecg.r_wave"][result.time >= 15.0].any()
    error = result["heart_rate_est"] / result["truth.heart_rate"] - 1.0
    assert np.abs(error[result.time >= 20.0]).max() <= 0.02


@pytest.mark.parametrize("factor", [1.2, 0.8])
def test_a_heart_rate_step_with_the_ecg_running_is_followed_at_once(fmu_dir, factor):
    result = closed_loop(25.0, {**ORACLE, "cardiac.step_time": 15.0, "cardiac.step_factor": factor}, ORACLE_READOUT, fmus=fmu_dir)
    after = result.time >= 15.5
    assert result["heart_rate_est"][after] == pytest.approx(1.16 * factor, rel=0.02)
    cardiac = m.cardiac_phase_error(result["cardiac_phase"], result["truth.cardiac_phase"])
    assert np.mean(np.abs(cardiac[result.time > 18.0])) <= 0.02
