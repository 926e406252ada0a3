"""FMU state: save and restore, serialize into a fresh instance, reset; several instances at once.

A small hand-written Jacobi loop over fmpy's FMU2Slave keeps the FMI calls in view.
"""
from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from orchestration.cosim.fmi import access_type

DT = 0.01
STEPPING = {"operator.start_time": 4.0, "operator.step_interval": 3.0, "operator.direct": False, "slip.time": 12.0}
RECORDED = ("E.x", "E.y", "E.z", "F.x", "F.y", "F.z", "C.y", "resp_phase", "cardiac_phase", "q.w", "q.z")
TRUTH = ("truth.E.x", "truth.E.y", "truth.F.z", "tracker.x", "truth.cardiac_phase")


class Instance:
    """One FMU instance with value references by name."""

    def __init__(self, fmu: Path, name: str, start: dict | None = None) -> None:
        self.description = fmpy.read_model_description(str(fmu))
        self.vars = {v.name: v for v in self.description.modelVariables}
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=fmpy.extract(str(fmu)),
                               modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()
        self.start = dict(start or {})
        self.enter()

    def enter(self) -> None:
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(self.start)

    def get(self, names) -> list:
        out = []
        for name in names:
            v = self.vars[name]
            getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                      "Boolean": self.slave.getBoolean}[access_type(v.type)]
            out.append(getter([v.valueReference])[0])
        return out

    def set(self, values: dict) -> None:
        for name, value in values.items():
            v = self.vars[name]
            setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger, "Boolean": self.slave.setBoolean}[v.type]
            setter([v.valueReference], [value])

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


class Loop:
    """A plant driving one or more estimators; the first estimator's step_command drives the plant."""

    def __init__(self, fmu_dir: Path, estimators: list[dict], plant: dict | None = None,
                 initialize: bool = True) -> None:
        self.plant = Instance(fmu_dir / "HeartLanderPlant.fmu", "plant", {**STEPPING, **(plant or {})})
        self.estimators = [Instance(fmu_dir / "HeartLanderEstimator.fmu", f"estimator{i}", start)
                           for i, start in enumerate(estimators)]
        # the estimator's inputs that the plant outputs (the patient's events may lack a source)
        outputs = {v.name for v in self.plant.description.modelVariables if v.causality == "output"}
        self.inputs = [v.name for v in self.estimators[0].description.modelVariables
                       if v.causality == "input" and v.name in outputs]
        self.t = 0.0
        if initialize:
            self.initialize()

    def initialize(self) -> None:
        self.plant.slave.exitInitializationMode()
        for estimator in self.estimators:
            self._feed(estimator)
            estimator.slave.exitInitializationMode()

    def _feed(self, estimator: Instance) -> None:
        estimator.set(dict(zip(self.inputs, self.plant.get(self.inputs))))

    def run(self, until: float) -> np.ndarray:
        rows = []
        while self.t < until - DT / 2:
            for estimator in self.estimators:
                self._feed(estimator)
            self.plant.set({"step_command": self.estimators[0].get(["step_command"])[0]})
            for instance in (self.plant, *self.estimators):
                instance.slave.doStep(currentCommunicationPoint=self.t, communicationStepSize=DT)
            self.t = round(self.t + DT, 10)
            rows.append(self.plant.get(TRUTH) + [x for e in self.estimators for x in e.get(RECORDED)])
        return np.array(rows, dtype=float)

    def instances(self) -> list[Instance]:
        return [self.plant, *self.estimators]

    def serialized(self) -> list[bytes]:
        blobs = []
        for instance in self.instances():
            state = instance.slave.getFMUstate()
            blobs.append(instance.slave.serializeFMUstate(state))
            instance.slave.freeFMUstate(state)
        return blobs

    def restore(self, blobs: list[bytes], t: float) -> None:
        for instance, blob in zip(self.instances(), blobs):
            state = instance.slave.deSerializeFMUstate(blob)
            instance.slave.setFMUstate(state)
            instance.slave.freeFMUstate(state)
        self.t = t

    def reset(self) -> None:
        for instance in self.instances():
            instance.slave.reset()
            instance.enter()
        self.t = 0.0
        self.initialize()

    def close(self) -> None:
        for instance in self.instances():
            instance.close()


@pytest.fixture
def loop(fmu_dir):
    made = Loop(fmu_dir, [{}])
    yield made
    made.close()


def test_both_fmus_declare_state_handling(fmu_dir):
    for name in ("HeartLanderPlant", "HeartLanderEstimator"):
        cosim = fmpy.read_model_description(str(fmu_dir / f"{name}.fmu")).coSimulation
        assert cosim.canGetAndSetFMUstate and cosim.canSerializeFMUstate, name


@pytest.mark.slow
def test_restoring_a_state_replays_bit_identically(loop):
    loop.run(10.0)
    saved = [i.slave.getFMUstate() for i in loop.instances()]
    first = loop.run(20.0)
    for instance, state in zip(loop.instances(), saved):
        instance.slave.setFMUstate(state)
    loop.t = 10.0
    second = loop.run(20.0)
    assert first.shape == second.shape and np.array_equal(first, second)
    # the replay spans steps and the slip: the saved state carried the gait, the filter and the noise
    assert np.ptp(first[:, 0]) > 5.0
    for instance, state in zip(loop.instances(), saved):  # a state restores more than once
        instance.slave.setFMUstate(state)
        instance.slave.freeFMUstate(state)
    loop.t = 10.0
    assert np.array_equal(loop.run(20.0), first)


@pytest.mark.slow
def test_a_serialized_state_restores_in_a_fresh_instance(fmu_dir, loop):
    loop.run(10.0)
    blobs = []
    for instance in loop.instances():
        state = instance.slave.getFMUstate()
        blobs.append(instance.slave.serializeFMUstate(state))
        instance.slave.freeFMUstate(state)
    expected = loop.run(20.0)
    fresh = Loop(fmu_dir, [{}])
    try:
        for instance, blob in zip(fresh.instances(), blobs):
            instance.slave.setFMUstate(instance.slave.deSerializeFMUstate(blob))
        fresh.t = 10.0
        assert np.array_equal(fresh.run(20.0), expected)
    finally:
        fresh.close()
    assert all(len(blob) > 1000 for blob in blobs)


def converging(loop: Loop) -> None:
    loop.run(0.3)  # the estimator's E not yet converged


def stepping(loop: Loop) -> None:
    loop.run(4.3)  # the first step's extension (the operator asks at 4 s)


def restarted(loop: Loop) -> None:
    loop.run(1.0)
    loop.reset()
    loop.run(2.0)


@pytest.mark.parametrize("moment", [None, converging, stepping, restarted],
                         ids=["before initialization", "converging", "stepping", "after a reset"])
def test_a_serialized_state_continues_bit_identically_from_any_moment(fmu_dir, moment):
    # the loop that saved goes on; a fresh loop, elsewhere in its own run, restores and goes on alike
    original = Loop(fmu_dir, [{}], initialize=moment is not None)
    fresh = Loop(fmu_dir, [{}], initialize=moment is not None)
    try:
        if moment is None:
            blobs = original.serialized()
            original.initialize()
        else:
            moment(original)
            blobs = original.serialized()
            fresh.run(1.5)
        t = original.t
        expected = original.run(t + 8.0)
        fresh.restore(blobs, t)
        if moment is None:
            fresh.initialize()
        assert np.array_equal(fresh.run(t + 8.0), expected)
        assert np.ptp(expected[:, 0]) > 5.0  # the robot stepped in the part compared
    finally:
        original.close()
        fresh.close()


def test_reset_returns_an_instance_to_its_initial_state(fmu_dir, loop):
    reference = loop.run(6.0)
    for instance in loop.instances():
        instance.slave.reset()
        instance.enter()
    loop.t = 0.0
    loop.initialize()
    assert np.array_equal(loop.run(6.0), reference)


@pytest.mark.slow
def test_two_estimators_on_one_plant_do_not_interfere(fmu_dir):
    # the same requests pass at once in both (no synchronization), so either could drive the plant
    settings = [{"synchronize": False}, {"synchronize": False, "harmonics.cardiac.x": 3, "process.position": 1e-3}]
    together = Loop(fmu_dir, settings)
    alone = [Loop(fmu_dir, [s]) for s in settings]
    try:
        both = together.run(12.0)
        singles = [single.run(12.0) for single in alone]
    finally:
        for made in (together, *alone):
            made.close()
    n = len(TRUTH)
    width = len(RECORDED)
    assert np.array_equal(both[:, :n + width], singles[0])
    assert np.array_equal(np.hstack([both[:, :n], both[:, n + width:]]), singles[1])
    assert not np.array_equal(both[:, n:n + width], both[:, n + width:])  # the settings do differ
