"""The estimator core's true state (Estimator.state, load_state): a fresh core given it steps on
bit-identically, at moments where each part of the state is busy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS, OUTPUT_NAMES
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from fmu_common.state import StateError
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
STEPPING = dict(operator_start_time=3.0, operator_step_interval=2.0, operator_steps=3, seed=2)


class Loop:
    """A plant and an estimator in a closed loop; `fault(inputs, t)` may change the estimator's inputs."""

    def __init__(self, plant: dict, estimator: dict | None = None, fault=None) -> None:
        self.plant = Plant(PlantParameters(operator_direct=False, **plant))
        self.params = EstimatorParameters(**(estimator or {}))
        self.fault, self.t = fault, 0.0
        self.estimator = Estimator(self.params, self.inputs())

    def inputs(self) -> dict:
        inputs = {name: self.plant.outputs.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES}
        if self.fault:
            self.fault(inputs, self.t)
        return inputs

    def step(self, *others: Estimator) -> dict:
        inputs = self.inputs()
        command = bool(self.estimator.outputs["step_command"])
        for estimator in (self.estimator, *others):
            estimator.step(dict(inputs), DT)
        self.plant.step(DT, command)
        self.t += DT
        return inputs


def _equal(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for name in a:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        if x.shape != y.shape or x.tobytes() != y.tobytes():
            return False
    return True


def _continues_identically(loop: Loop, steps: int) -> Estimator:
    """A fresh core loaded with the state steps on as the original, outputs and state alike."""
    original = loop.estimator
    fresh = Estimator(loop.params, loop.inputs())  # built from the parameters, at another moment
    fresh.load_state(original.state())
    assert fresh.outputs == original.outputs
    assert _equal(fresh.state(), original.state())
    for _ in range(steps):
        loop.step(fresh)
        assert fresh.outputs == original.outputs, f"t = {loop.t:.2f} s"
    assert _equal(fresh.state(), original.state())
    return fresh


def _run_until(loop: Loop, seconds: float) -> None:
    while loop.t < seconds - 1e-9:
        loop.step()


def test_while_converging():
    loop = Loop(STEPPING)
    _run_until(loop, 0.6)
    assert loop.estimator.status == Status.CONVERGING
    _continues_identically(loop, 300)


def test_while_the_robot_steps():
    loop = Loop(STEPPING)
    _run_until(loop, 3.0)
    while not loop.estimator.ekf.axes.moving and loop.t < 8.0:
        loop.step()
    loop.step()
    assert loop.estimator.status == Status.STEPPING
    _continues_identically(loop, 400)


def test_after_a_restart():
    loop = Loop({"seed": 2})
    _run_until(loop, 4.0)
    loop.estimator.ekf.frequencies.omega[1] = math.inf  # a non-finite state: the filter restarts
    loop.step()
    assert loop.estimator.status == Status.RESTARTED
    _continues_identically(loop, 400)


def test_with_the_pitch_trackers_running_and_the_heart_timed_by_the_motion():
    def no_readouts(inputs, t):  # the readouts and the R waves stop: the motion's pitch stands in
        if t >= 2.0:
            inputs["ecg.valid"] = inputs["ecg.r_wave_valid"] = inputs["ventilator.valid"] = False
    loop = Loop({"seed": 3, "cardiac_frequency": 1.4}, fault=no_readouts)
    _run_until(loop, 6.0)
    rates = loop.estimator.motion_rates
    resp, cardiac = rates.trackers
    assert cardiac.estimate is not None and rates.smoothed > 0.0 and loop.estimator.ekf.frequencies.follows_motion(1)
    assert cardiac.count > 0 and resp.count > 0 and cardiac.estimate is not None
    _continues_identically(loop, 300)  # across searches (every 0.5 s) of both trackers


def test_with_a_block_half_taken_at_100_hz():
    loop = Loop({"seed": 3})
    _run_until(loop, 5.02)
    tracker = loop.estimator.motion_rates.trackers[1]
    assert tracker.stride == 4 and 0 < tracker.held < 4 and tracker.estimate is not None
    _continues_identically(loop, 120)


def test_the_state_is_its_schemas_fields_with_no_cache():
    loop = Loop(STEPPING)
    _run_until(loop, 2.0)
    estimator = loop.estimator
    values, schema = estimator.state(), estimator.state_schema()
    assert list(values) == [f.name for f in schema.fields]
    schema.check(values)  # every value of its kind, shape, dtype, finiteness and bounds
    assert not any(part.startswith("_") for name in values for part in name.split("."))
    assert {f"outputs.{n}" for n in OUTPUT_NAMES} <= set(values)
    assert not {"ekf.H", "ekf.readout", "ekf.readout_at", "ekf.regressor", "ekf.frequencies.tracking"} & set(values)
    values["ekf.axes.x"][0, 0] = math.nan  # a copy: the core is unchanged
    assert math.isfinite(estimator.ekf.axes.x[0, 0])


def test_a_state_with_a_missing_unknown_or_bad_field_is_refused_and_the_core_is_unchanged():
    loop = Loop(STEPPING)
    _run_until(loop, 2.0)
    estimator = loop.estimator
    before = estimator.state()
    cases = {"ekf.phi": None, "ekf.extra": 1.0, "ekf.axes.x": np.zeros((3, 2)), "ekf.quaternion.q": np.array([0.5, 0, 0, 0]),
             "beat.since": math.nan, "status": 9}
    for name, value in cases.items():
        values = estimator.state()
        if value is None:
            del values[name]
        else:
            values[name] = value
        with pytest.raises(StateError, match=name):
            estimator.load_state(values)
    P = estimator.state()
    P["ekf.axes.P"][1, 2, 2] = -1.0  # not a covariance
    with pytest.raises(StateError, match="ekf.axes.P"):
        estimator.load_state(P)
    assert _equal(estimator.state(), before)


def test_a_pitch_trackers_state_of_another_size_is_refused_and_the_core_is_unchanged():
    loop = Loop({"seed": 3})
    _run_until(loop, 5.0)
    estimator = loop.estimator
    before = estimator.state()
    assert before["pitch.cardiac.buffer"].shape == (200, 3) and before["pitch.cardiac.estimate"] is not None
    for name, value in (("pitch.cardiac.buffer", np.zeros((199, 3))), ("pitch.cardiac.held", 4),
                        ("pitch.respiration.dt", 0.05), ("pitch.beat_ratio", 3)):
        values = estimator.state()
        values[name] = value
        with pytest.raises(StateError, match=name.rsplit(".", 1)[0]):
            estimator.load_state(values)
    assert _equal(estimator.state(), before)
