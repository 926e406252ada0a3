"""The slaves' guards, in process: no exception leaves a callback (BaseException included),
bounded work per step, late parameter sets, and the estimator core's recovery."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pythonfmu import Fmi2Slave

from estimator_fmu.estimator import Estimator
from estimator_fmu.heartlander_estimator import HeartLanderEstimator
from estimator_fmu.interface import INPUT_NAMES
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from fmu_common.life_cycle import MAX_STEP_SIZE, MIN_STEP_SIZE, Phase
from fmu_common.parameters import declared
from plant_fmu.heartlander_plant import HeartLanderPlant

ESCAPES = [SystemExit(3), KeyboardInterrupt(), GeneratorExit(), RuntimeError("boom")]


def ready(cls):
    slave = cls(instance_name="guards")
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    if cls is HeartLanderEstimator:
        slave.inputs["tracker.qw"] = 1.0
    slave.exit_initialization_mode()
    assert slave.phase is Phase.STEPPING and slave.failure is None
    return slave


def errors(slave) -> list[str]:
    return [m.msg for m in slave.log_queue if m.status.name == "error"]


def raiser(error: BaseException):
    def fail(*args, **kwargs):
        raise error
    return fail


class Exploding(dict):
    """A store whose every access raises."""

    def __init__(self, error: BaseException) -> None:
        super().__init__()
        self.error = error

    def __getitem__(self, *args):
        raise self.error

    __setitem__ = update = __getitem__


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
@pytest.mark.parametrize("error", ESCAPES, ids=lambda e: type(e).__name__)
def test_no_exception_leaves_a_step_or_the_initialization(cls, error):
    slave = ready(cls)
    slave.step = raiser(error)
    assert slave.do_step(0.0, 0.01) is False
    assert type(error).__name__ in errors(slave)[-1]
    fresh = cls(instance_name="guards")
    fresh.start = raiser(error)
    fresh.enter_initialization_mode()
    fresh.exit_initialization_mode()  # returns: pythonfmu then reports fmi2OK
    assert fresh.phase is Phase.ERROR and type(error).__name__ in fresh.failure
    assert fresh.do_step(0.0, 0.01) is False and fresh.failure in errors(fresh)[-1]


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
@pytest.mark.parametrize("error", ESCAPES, ids=lambda e: type(e).__name__)
def test_no_exception_leaves_a_getter_or_setter(cls, error):
    slave = ready(cls)
    vrs = {v.name: vr for vr, v in slave.vars.items()}
    outputs = [vrs["tracker.x" if cls is HeartLanderPlant else "E.x"]]
    assert slave.get_real(outputs) == [slave.outputs[slave.vars[outputs[0]].name]]  # compiled now
    slave.outputs = Exploding(error)
    assert slave.get_real(outputs) == [0.0]  # a zero in its place, logged
    assert slave.get_boolean([vrs["step_command"]]) == [False]
    slave.inputs = Exploding(error)
    if cls is HeartLanderEstimator:
        slave.set_real([vrs["tracker.x"], vrs["tracker.y"]], [1.0, 2.0])
    slave.set_boolean([vrs["step_command" if cls is HeartLanderPlant else "step_request"]], [True])
    assert len(errors(slave)) >= 2 and all(type(error).__name__ in m for m in errors(slave))


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
@pytest.mark.parametrize("error", ESCAPES, ids=lambda e: type(e).__name__)
def test_no_exception_leaves_setup_enter_or_terminate(cls, error, monkeypatch):
    slave = cls(instance_name="guards")

    class Time(float):
        def __abs__(self):
            raise error

    slave.setup_experiment(Time(1.0), None, None)
    monkeypatch.setattr(Fmi2Slave, "enter_initialization_mode", raiser(error))
    monkeypatch.setattr(Fmi2Slave, "terminate", raiser(error))
    slave.enter_initialization_mode()
    slave.terminate()
    assert len(errors(slave)) == 3 and all(type(error).__name__ in m for m in errors(slave))


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
def test_steps_before_initialization_and_beyond_the_limit_are_refused(cls):
    slave = cls(instance_name="guards")
    assert slave.phase is Phase.INSTANTIATED and slave.do_step(0.0, 0.01) is False
    assert "exitInitializationMode has not been called" in errors(slave)[-1]
    slave = ready(cls)
    for h in (MAX_STEP_SIZE * 1.0000001, 1e9, math.inf, math.nan, 0.0, -0.01, 5e-324, MIN_STEP_SIZE / 2):
        assert slave.do_step(0.0, h) is False, h
        assert "step size" in errors(slave)[-1]
    assert slave.do_step(0.0, MAX_STEP_SIZE) is True  # the limit itself is taken, in bounded time
    assert all(math.isfinite(v) for v in slave.outputs.values() if isinstance(v, float))
    slave.exit_initialization_mode()  # twice: refused, the model kept
    assert "not allowed while the instance is stepping" in errors(slave)[-1] and slave.do_step(0.0, 0.01) is True


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
def test_a_non_finite_start_time_is_refused(cls):
    slave = cls(instance_name="guards")
    for t0 in (math.nan, math.inf, 1e300):
        slave.setup_experiment(t0, None, None)
        assert slave.start_time == 0.0 and "start time" in errors(slave)[-1]


@pytest.mark.parametrize("cls", [HeartLanderPlant, HeartLanderEstimator])
def test_fixed_parameters_after_initialization_are_refused_and_keep_their_value(cls):
    slave = cls(instance_name="guards")
    vrs = {v.name: vr for vr, v in slave.vars.items()}
    slave.set_real([vrs["respiration.ie_ratio"]], [2.0])  # before: taken, validated at exitInitializationMode
    assert slave.params.respiration_ie_ratio == 2.0
    slave = ready(cls)
    for value in (math.nan, -1.0, 2.0):
        slave.set_real([vrs["respiration.ie_ratio"]], [value])
        assert slave.get_real([vrs["respiration.ie_ratio"]]) == [1.0]
        assert "is fixed" in errors(slave)[-1] and "respiration.ie_ratio" in errors(slave)[-1]
    gate = "gate.position" if cls is HeartLanderEstimator else "tracker.position_noise.x"
    slave.set_real([vrs[gate]], [-1.0])  # read live by the core: it must not change under it
    assert slave.get_real([vrs[gate]]) != [-1.0]
    assert all(slave.do_step(0.01 * k, 0.01) for k in range(20))


def test_a_tunable_parameter_is_validated_before_it_is_taken():
    slave = ready(HeartLanderEstimator)
    field, meta = next((f, m) for f, m in declared(slave.params) if m["name"] == "respiration.ie_ratio")
    tunable = {**meta, "tunable": True}
    for bad in (math.nan, math.inf, 0.0, 11.0):
        slave._set_parameter("params", field.name, tunable, bad)
        assert slave.params.respiration_ie_ratio == 1.0 and "refused" in errors(slave)[-1]
    slave._set_parameter("params", field.name, tunable, 2.0)
    assert slave.params.respiration_ie_ratio == 2.0


# --- the estimator core ------------------------------------------------------------------------
def clean_inputs(**changes) -> dict:
    inputs = dict.fromkeys(INPUT_NAMES, 0.0)
    inputs.update({"tracker.qw": 1.0, "resp_rate": 0.25, "heart_rate": 1.16, "suction.front": True,
                   "suction.back": True, "step_request": False, "tracker.valid": True, "ventilator.valid": True,
                   "ecg.valid": True})
    inputs.update(changes)
    return inputs


def finite_outputs(estimator: Estimator) -> bool:
    return all(math.isfinite(v) for v in estimator.outputs.values())


def test_an_overflow_in_a_step_restarts_the_filter_instead_of_failing_for_good():
    estimator = Estimator(EstimatorParameters(), clean_inputs())
    for _ in range(50):
        estimator.step(clean_inputs(), 0.01)
    failing = estimator.ekf
    failing.predict = raiser(OverflowError(34, "Numerical result out of range"))
    estimator.step(clean_inputs(), 0.01)  # does not raise
    assert estimator.status == Status.RESTARTED and finite_outputs(estimator)
    assert estimator.ekf is not failing  # a new filter from the measurements
    for _ in range(50):
        estimator.step(clean_inputs(), 0.01)
        assert finite_outputs(estimator)
    assert estimator.status != Status.RESTARTED


def test_a_state_that_is_no_longer_finite_restarts_from_the_measurements():
    estimator = Estimator(EstimatorParameters(), clean_inputs())
    estimator.ekf.frequencies.omega[1] = math.inf  # the outputs would show heart_rate_est = inf
    estimator.step(clean_inputs(**{"tracker.x": 5.0}), 0.01)
    assert estimator.status == Status.RESTARTED and finite_outputs(estimator)
    assert estimator.outputs["heart_rate_est"] == pytest.approx(1.16, abs=0.05)
    assert float(estimator.ekf.E[0]) == pytest.approx(5.0)


def test_an_unusable_first_sample_is_refused_by_the_core():
    for changes in ({"tracker.x": math.nan}, {"tracker.y": math.inf}, {"tracker.valid": False},
                    {"tracker.qw": 0.0}, {"tracker.z": 1e7}):
        with pytest.raises(ValueError, match="valid tracker sample"):
            Estimator(EstimatorParameters(), clean_inputs(**changes))
    absurd = Estimator(EstimatorParameters(), clean_inputs(heart_rate=1e155, resp_rate=-3.0))
    assert absurd.outputs["heart_rate_est"] == 1.16 and absurd.outputs["resp_rate_est"] == 0.25


RATE = st.one_of(st.floats(0.1, 3.0), st.sampled_from([1e155, 1e308, -1.0, 0.0, 0.019, 5.01, math.nan, math.inf]))


@pytest.mark.slow
@settings(max_examples=60, derandomize=True, database=None, deadline=None)
@given(st.lists(st.tuples(RATE, RATE, st.integers(1, 30)), min_size=1, max_size=6))
def test_no_rate_reading_poisons_the_estimator(readings):
    """60 random sequences of rate readings, absurd ones among them: after clean readings
    again every output is finite and the rates come back."""
    estimator = Estimator(EstimatorParameters(), clean_inputs())
    for resp, heart, repeat in readings:
        for _ in range(repeat):
            estimator.step(clean_inputs(resp_rate=resp, heart_rate=heart), 0.01)
            assert finite_outputs(estimator)
    for _ in range(600):
        estimator.step(clean_inputs(), 0.01)
    assert finite_outputs(estimator)
    assert np.allclose([estimator.outputs["resp_rate_est"], estimator.outputs["heart_rate_est"]], [0.25, 1.16],
                       atol=0.05)


@pytest.mark.parametrize("module, name", [("plant_fmu.heartlander_plant_fmi3", "HeartLanderPlant"),
                                          ("estimator_fmu.heartlander_estimator_fmi3", "HeartLanderEstimator")])
def test_the_fmi3_twins_share_the_life_cycle(module, name):
    cls = getattr(pytest.importorskip(module), name)
    slave = cls(instance_name="guards")
    assert slave.do_step(0.0, 0.01) is False and "exitInitializationMode has not been called" in errors(slave)[-1]
    slave.setup_experiment(math.nan)
    assert slave.start_time == 0.0 and slave.time == 0.0
    slave.enter_initialization_mode()
    if name == "HeartLanderEstimator":
        slave.inputs["tracker.qw"] = 1.0
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.01) is True and slave.time == 0.01
    assert slave.do_step(0.01, 1e9) is False and slave.time == 0.01
    ratio = next(v for v in slave.vars.values() if v.name == "respiration.ie_ratio")
    ratio.setter(math.nan)
    assert slave.params.respiration_ie_ratio == 1.0 and "is fixed" in errors(slave)[-1]
    slave.step = raiser(SystemExit(2))
    assert slave.do_step(0.01, 0.01) is False and "SystemExit" in errors(slave)[-1]


@pytest.mark.parametrize("kept", ["memory", "serialized"])
def test_a_state_taken_before_initialization_brings_its_phase_back(kept):
    slave = HeartLanderPlant(instance_name="guards")
    slave.setup_experiment(0.0, None, None)
    early = slave._get_fmu_state()
    if kept == "serialized":
        early = HeartLanderPlant._fmu_state_from_bytes(HeartLanderPlant._fmu_state_to_bytes(early))
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.01) and slave.time == 0.01
    slave._set_fmu_state(early)
    assert not early["refused"] and (slave.phase, slave.time) == (Phase.INSTANTIATED, 0.0)
    assert slave.do_step(0.0, 0.01) is False and "has not been called" in errors(slave)[-1]
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.phase is Phase.STEPPING and slave.do_step(0.0, 0.01) and slave.do_step(0.01, 0.01)


@pytest.mark.parametrize("saved", [("FATAL", 0.0, None), ("NOWHERE", 0.0, None), ("STEPPING", math.nan, None),
                                   ("STEPPING", "0", None), ("ERROR", 0.0, None), ("STEPPING", 0.0, "why")])
def test_a_state_with_a_bad_life_cycle_is_refused_and_changes_nothing(saved):
    slave = ready(HeartLanderPlant)
    state = slave._get_fmu_state()
    state["values"].update(zip(("life_cycle.phase", "life_cycle.time", "life_cycle.failure"), saved))
    before = slave.params, slave.inputs, slave.outputs
    slave._set_fmu_state(state)
    assert "life_cycle." in state["refused"] and "life_cycle." in errors(slave)[-1]
    assert slave.phase is Phase.STEPPING and (slave.params, slave.inputs, slave.outputs) == before
