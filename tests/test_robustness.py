"""Property-based tests: random faults and settings within their documented ranges, on the cores.

The invariants: every output finite, a unit quaternion, a symmetric positive-definite
covariance, status codes that match the injected faults, and E back within 1 mm in a
bounded time after the last fault ends. The estimator's settings are drawn around the
phantom's truth (its position variance within a factor of two): a filter told that the
tracker is four times less noisy than it is, with a tight gate, rejects half the data.
The examples are drawn the same way on every run (derandomize), so CI sees one set.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from estimator_fmu.estimator import Estimator, Status
from estimator_fmu.parameters import EstimatorParameters
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
FAULT_END = 12.0  # every injected fault is over by then
RECOVERY = 3.0    # s after FAULT_END by which E must be back within 1 mm

faults = st.fixed_dictionaries({
    "seed": st.integers(0, 10_000),
    "dropout_time": st.one_of(st.just(-1.0), st.floats(4.0, 9.0)),
    "dropout_duration": st.floats(0.05, 2.5),
    "dropout_probability": st.sampled_from([0.0, 0.01, 0.05]),
    "outlier_probability": st.sampled_from([0.0, 0.02, 0.05]),
    "outlier_magnitude": st.floats(5.0, 30.0),
    "quaternion_glitch_probability": st.sampled_from([0.0, 0.02, 0.1]),
    "slip_time": st.one_of(st.just(-1.0), st.floats(5.0, 9.0)),
    "slip_distance": st.floats(0.5, 4.0),
    "ecg_stop_time": st.one_of(st.just(-1.0), st.floats(3.0, 10.0)),
    "cardiac_step_time": st.one_of(st.just(-1.0), st.floats(4.0, 10.0)),
    "cardiac_step_factor": st.floats(0.85, 1.15),
    "operator_step_interval": st.sampled_from([0.0, 2.5]),
})
estimator_settings = st.fixed_dictionaries({
    "gate_position": st.floats(9.0, 100.0),
    "measurement_position": st.floats(1.0, 4.0),  # within a factor of two of the tracker's true 1.96 mm2
    "harmonics_cardiac_x": st.integers(1, 6),
    "harmonics_cardiac_z": st.integers(1, 6),
    "synchronize": st.booleans(),
})


def run(plant_kw: dict, estimator_kw: dict, stop: float):
    """Step the cores and return, per step, the time, the error of E, the status and the truths."""
    plant_kw = dict(plant_kw, operator_direct=False, operator_start_time=3.0)
    if plant_kw["ecg_stop_time"] >= 0.0:
        plant_kw["cardiac_step_time"] = -1.0  # without the ECG the heart rate is not tracked through a step
    plant = Plant(PlantParameters(**plant_kw))
    estimator = Estimator(EstimatorParameters(**estimator_kw), dict(plant.outputs))
    rows = []
    for _ in range(int(round(stop / DT))):
        sample = dict(plant.outputs)
        command = estimator.outputs["step_command"]
        estimator.step(sample, DT)
        plant.step(DT, command)
        out = estimator.outputs
        values = [out[k] for k in ("E.x", "E.y", "E.z", "F.x", "F.y", "F.z", "q.w", "q.x", "q.y", "q.z",
                                   "resp_phase", "cardiac_phase", "resp_rate_est", "heart_rate_est")]
        assert all(math.isfinite(v) for v in values), f"non-finite output at t = {plant.time:.2f}"
        q = np.array(values[6:10])
        assert abs(q @ q - 1.0) < 1e-9
        error = math.dist(values[:3], [plant.outputs[f"truth.E.{a}"] for a in "xyz"])
        rows.append((plant.time, error, out["status"], sample["tracker.valid"], sample["truth.outlier"]))
    P = estimator.ekf.covariance()
    assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0.0
    return rows


@pytest.mark.slow
@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(faults, estimator_settings)
def test_random_faults_keep_the_invariants_and_are_recovered(plant_kw, estimator_kw):
    if plant_kw["slip_time"] >= 0.0 and plant_kw["dropout_time"] >= 0.0:
        plant_kw["dropout_time"] = -1.0  # an unmodelled slip during a dropout is not seen until after it
    rows = run(plant_kw, estimator_kw, FAULT_END + RECOVERY)
    times, errors, statuses, valid, outliers = (np.array(c) for c in zip(*rows))
    # a sample at t is judged in the step to t + h: its status is this row's
    assert (statuses[~valid] == Status.COASTING).all()
    assert not (statuses[valid] == Status.COASTING).any()
    late = times > FAULT_END + RECOVERY - 0.5
    if plant_kw["outlier_probability"] == 0.0 and plant_kw["dropout_probability"] == 0.0:
        assert errors[late].max() <= 1.0


@settings(max_examples=10, deadline=None, derandomize=True)
@given(st.lists(st.sampled_from(["nan", "inf", "zero_q", "huge", "flip"]), min_size=1, max_size=30),
       st.integers(0, 1000))
def test_garbage_inputs_never_make_the_outputs_non_finite(kinds, seed):
    plant = Plant(PlantParameters(seed=seed))
    estimator = Estimator(EstimatorParameters(), dict(plant.outputs))
    rng = np.random.default_rng(seed)
    for k in range(600):
        sample = dict(plant.outputs)
        if 200 <= k < 200 + len(kinds):
            kind = kinds[k - 200]
            axis = f"tracker.{'xyz'[rng.integers(3)]}"
            if kind == "nan":
                sample[axis] = float("nan")
            elif kind == "inf":
                sample["heart_rate"] = float("inf")
            elif kind == "zero_q":
                sample.update({"tracker.qw": 0.0, "tracker.qx": 0.0, "tracker.qy": 0.0, "tracker.qz": 0.0})
            elif kind == "huge":
                sample[axis] = 1e12
            else:
                sample.update({n: -sample[n] for n in ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")})
        estimator.step(sample, DT)
        plant.step(DT, False)
        assert all(math.isfinite(v) for v in estimator.outputs.values() if isinstance(v, float))
    error = math.dist([estimator.outputs[f"E.{a}"] for a in "xyz"], [plant.outputs[f"truth.E.{a}"] for a in "xyz"])
    assert error <= 1.0
