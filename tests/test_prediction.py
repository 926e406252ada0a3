"""F_ahead: F predicted prediction.horizon seconds ahead, in the core and through the FMU."""
from __future__ import annotations

import copy

import fmpy
import numpy as np
import pytest

from estimator_fmu.estimator import Estimator
from estimator_fmu.layout import EDOT_SLOT
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.prediction import ahead
from fmu_common.parameters import declared
from orchestration.analysis import metrics as m
from orchestration.analysis.predictors import rms3
from orchestration.cosim.fmi import Component, FmuError
from orchestration.runs.simulation import simulate
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant


def tracking_estimator(**settings) -> Estimator:
    plant = Plant(PlantParameters())
    estimator = Estimator(EstimatorParameters(**settings), dict(plant.outputs))
    for _ in range(800):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, False)
    return estimator


def test_at_zero_horizon_it_is_F():
    estimator = tracking_estimator(prediction_horizon=0.0)
    F = [estimator.outputs[f"F.{a}"] for a in "xyz"]
    assert [estimator.outputs[f"F_ahead.{a}"] for a in "xyz"] == pytest.approx(F, abs=1e-9)


@pytest.mark.parametrize("horizon", [0.04, 0.1, 0.15, 1.0])
def test_it_is_the_filter_s_own_prediction_carried_forward(horizon):
    estimator = tracking_estimator()
    ekf = estimator.ekf
    predicted = ahead(ekf, horizon)
    coasting = copy.deepcopy(ekf)
    steps = round(horizon / 0.01)
    for _ in range(steps):  # no measurement: the model alone, robot still
        coasting.predict(0.01, 0.0, False)
    F, _ = coasting.position_and_respiration()
    assert predicted == pytest.approx(F.tolist(), abs=1e-9)
    assert not np.allclose(predicted, ekf.position_and_respiration()[0], atol=1e-3)  # it does move


def test_a_moving_robot_is_carried_on_by_its_velocity():
    ekf = tracking_estimator().ekf
    still = np.array(ahead(ekf, 0.1))
    ekf.axes.x[:, EDOT_SLOT] = (2.0, -1.0, 0.5)  # mm/s
    assert np.array(ahead(ekf, 0.1)) == pytest.approx(still + 0.1 * np.array([2.0, -1.0, 0.5]), abs=1e-12)


def test_the_horizon_s_bound_is_its_declaration_s_and_a_bad_one_is_refused_at_the_start():
    field = next(meta for f, meta in declared(EstimatorParameters()) if meta["name"] == "prediction.horizon")
    assert (field["low"], field["high"], field["tunable"]) == (0.0, 2.0, True)
    plant = Plant(PlantParameters())
    for horizon in (-0.1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="prediction.horizon"):
            Estimator(EstimatorParameters(prediction_horizon=horizon), dict(plant.outputs))
    Estimator(EstimatorParameters(prediction_horizon=2.0), dict(plant.outputs))  # the bound itself is in range


# --- through the FMUs ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def phantom_runs(fmu_dir):
    runs = {}
    for horizon in (0.04, 0.1, 0.15):
        result = simulate(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu", 20.0, 0.01,
                          plant_start={"seed": 3}, estimator_start={"prediction.horizon": horizon})
        assert result.error is None, result.error
        runs[horizon] = result
    return runs


@pytest.mark.parametrize("horizon", [0.04, 0.1, 0.15])
def test_on_the_phantom_F_ahead_meets_the_truth_h_later(phantom_runs, horizon):
    result = phantom_runs[horizon]
    shift = round(horizon / 0.01)
    rows = np.nonzero(result.time > 10.0)[0][:-shift]
    F_true = m.vectors(result, "truth.F.")
    ahead_error = rms3(m.vectors(result, "F_ahead.")[rows] - F_true[rows + shift])
    held_error = rms3(m.vectors(result, "F.")[rows] - F_true[rows + shift])
    own_error = rms3(m.vectors(result, "F.")[rows] - F_true[rows])  # F against the truth now
    # predicting h ahead costs almost nothing beyond F's own error (measured: 0.005 mm at 0.15 s)
    assert ahead_error <= own_error + 0.03
    # and F held for h misses by far more (measured 0.32, 0.79, 1.09 mm against 0.27)
    assert ahead_error < held_error and (horizon < 0.1 or ahead_error <= 0.5 * held_error)


def test_the_horizon_is_a_tunable_parameter_in_seconds(estimator_fmu):
    description = fmpy.read_model_description(str(estimator_fmu))
    variables = {v.name: v for v in description.modelVariables}
    horizon = variables["prediction.horizon"]
    assert (horizon.causality, horizon.variability, horizon.unit, float(horizon.start)) == ("parameter", "tunable", "s", 0.15)
    for a in "xyz":
        output = variables[f"F_ahead.{a}"]
        assert (output.causality, output.type, output.unit) == ("output", "Real", "mm")


def test_the_horizon_can_change_during_a_run_and_a_bad_one_is_discarded(estimator_fmu):
    comp = Component(estimator_fmu, "ahead", {"tracker.x": 3.0, "tracker.qw": 1.0})
    try:
        comp.exit_initialization()
        t = 0.0
        for _ in range(300):
            comp.set_values({"tracker.x": 3.0 + np.sin(2 * np.pi * 1.16 * t)})
            comp.do_step(t, 0.01)
            t += 0.01
        outputs = comp.signals(["F_ahead.x", "F.x"])[0]
        at_default = list(comp.get(outputs))
        comp.set_values({"prediction.horizon": 0.0})
        comp.do_step(t, 0.01)
        t += 0.01
        now = list(comp.get(outputs))
        assert now[0] == pytest.approx(now[1], abs=1e-9) and abs(at_default[0] - at_default[1]) > 1e-3
        with pytest.raises(FmuError, match="prediction.horizon = 5 is outside its range"):
            comp.set_values({"prediction.horizon": 5.0})  # out of range: refused at the set (fmi2Error), value kept
        comp.do_step(t, 0.01)
        t += 0.01
        kept = list(comp.get(outputs))
        assert kept[0] == pytest.approx(kept[1], abs=1e-9), "the horizon is still 0"
        comp.set_values({"prediction.horizon": 0.1})
        comp.do_step(t, 0.01)  # and it goes on
    finally:
        comp.close()
