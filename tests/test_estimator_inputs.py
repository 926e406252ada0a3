"""No finite or infinite input raises in the estimator core or leaves an output non-finite:
an input beyond its physical range is an invalid sample, as a NaN position is."""
from __future__ import annotations

import math

import pytest

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS, INPUTS
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from fmu_common.quaternion import exp_map
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e200, 5e-324, -5e-324, 1e-310, 0.0, -0.0)
REAL_INPUTS = [v.name for v in INPUTS if v.kind == "Real"]
PARAMS = dict(synchronize=False)


@pytest.fixture(scope="module")
def run():
    """A converged core's state before the robot's second step, and the inputs over that step."""
    plant = Plant(PlantParameters(operator_direct=False, operator_start_time=2.0, operator_step_interval=2.0,
                                  operator_steps=2, seed=4))
    inputs = lambda: {name: plant.outputs.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES}  # noqa: E731
    estimator = Estimator(EstimatorParameters(**PARAMS), inputs())
    recorded, saved = [], None
    for i in range(600):
        if i == 380:
            saved = estimator.state()
        if i >= 380:
            recorded.append(inputs())
        command = bool(estimator.outputs["step_command"])
        estimator.step(inputs(), DT)
        plant.step(DT, command)
    moving = [not r["suction.front"] for r in recorded]
    assert any(moving[:60]) and estimator.ekf.turn.per_mm != [0.0, 0.0, 0.0]  # a turn learned, the robot moving
    return saved, recorded


def _finite(outputs: dict) -> bool:
    return all(math.isfinite(v) for v in outputs.values() if isinstance(v, float))


@pytest.mark.parametrize("name", REAL_INPUTS)
def test_every_value_of_a_real_input_is_taken_without_an_exception_or_a_non_finite_output(run, name):
    saved, recorded = run
    for value in VALUES:
        estimator = Estimator(EstimatorParameters(**PARAMS), recorded[0])
        estimator.load_state(saved)
        for i, inputs in enumerate(recorded):
            if 10 <= i < 70:
                inputs = {**inputs, name: value}
            estimator.step(inputs, DT)
            assert _finite(estimator.outputs), f"{name} = {value!r}, step {i}"


@pytest.mark.parametrize("value", [1e200, 1e308, math.inf])
def test_a_drive_speed_beyond_its_range_is_no_wire_motion(run, value):
    saved, recorded = run
    estimator = Estimator(EstimatorParameters(**PARAMS), recorded[0])
    estimator.load_state(saved)
    step = next(i for i, r in enumerate(recorded) if not r["suction.front"])
    for inputs in recorded[:step + 1]:
        estimator.step({**inputs, "drive.vL": value}, DT)
    assert list(estimator.ekf.Edot) == [0.0, 0.0, 0.0] and Status(estimator.status) == Status.STEPPING


def test_a_rotation_of_no_finite_angle_is_no_quaternion_and_no_exception():
    for rotation in ([math.inf, 0.0, 0.0], [1e200, 1e200, 0.0], [math.nan, 0.0, 0.0]):
        assert all(math.isnan(c) for c in exp_map(rotation))
    assert exp_map([math.pi, 0.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0, 0.0], abs=1e-15)
