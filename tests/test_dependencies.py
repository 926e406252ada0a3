"""The model structure's declared dependencies, read from the built FMUs and checked against their behaviour.

Outputs declare no direct feedthrough (`dependencies=""`): an input set between two steps
changes no output until the next doStep. InitialUnknowns declare the knowns the outputs
are computed from at exitInitializationMode: the parameters, and for the estimator (whose
filter starts from the inputs present then) the tracker position, quaternion and rates.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import read_model_description

from orchestration.cosim.fmi import Component

ESTIMATOR_START_INPUTS = {"tracker.x", "tracker.y", "tracker.z", "tracker.qw", "tracker.qx", "tracker.qy",
                          "tracker.qz", "resp_rate", "heart_rate"}


def structure(fmu: Path):
    description = read_model_description(str(fmu))
    by_causality = {c: {v.name for v in description.modelVariables if v.causality == c}
                    for c in ("input", "output", "parameter")}
    return description, by_causality


@pytest.mark.parametrize("which", ["plant_fmu", "estimator_fmu"])
def test_every_output_declares_no_direct_feedthrough(which, request):
    description, names = structure(request.getfixturevalue(which))
    assert {u.variable.name for u in description.outputs} == names["output"]
    for unknown in description.outputs:
        assert unknown.dependencies == [], unknown.variable.name  # present and empty, not absent (None)


def test_the_plant_starts_from_its_parameters_alone(plant_fmu):
    description, names = structure(plant_fmu)
    assert {u.variable.name for u in description.initialUnknowns} == names["output"]
    for unknown in description.initialUnknowns:
        assert {v.name for v in unknown.dependencies} == names["parameter"], unknown.variable.name


def test_the_estimator_starts_from_its_parameters_and_the_measurements(estimator_fmu):
    description, names = structure(estimator_fmu)
    assert {u.variable.name for u in description.initialUnknowns} == names["output"]
    for unknown in description.initialUnknowns:
        assert {v.name for v in unknown.dependencies} == names["parameter"] | ESTIMATOR_START_INPUTS
    assert ESTIMATOR_START_INPUTS <= names["input"]


def initial_outputs(fmu: Path, start: dict) -> dict[str, float]:
    component = Component(fmu, "probe", start)
    try:
        component.exit_initialization()
        return {n: v for g in component.signals(component.names("output")) for n, v in zip(g.names, component.get(g))}
    finally:
        component.close()


def test_declared_initial_dependencies_are_real(plant_fmu, estimator_fmu):
    q = {"tracker.qw": 1.0}
    moved = initial_outputs(estimator_fmu, {**q, "tracker.x": 7.0})
    assert moved["E.x"] == 7.0 and initial_outputs(estimator_fmu, {**q, "tracker.x": 2.0})["E.x"] == 2.0
    # an input left out of the list (the drive wires) does not change the initial outputs
    assert initial_outputs(estimator_fmu, {**q, "tracker.x": 7.0, "drive.vL": 5.0}) == moved
    assert initial_outputs(plant_fmu, {"step_command": True}) == initial_outputs(plant_fmu, {})


@pytest.mark.parametrize("which, inputs", [
    ("plant_fmu", {"step_command": True}),
    ("estimator_fmu", {"tracker.x": 40.0, "resp_rate": 0.4, "drive.vL": 3.0, "suction.front": False})])
def test_an_input_set_between_steps_changes_no_output_before_the_next_step(which, inputs, request):
    fmu = request.getfixturevalue(which)
    component = Component(fmu, "feedthrough", {"tracker.qw": 1.0} if which == "estimator_fmu" else {})
    try:
        component.exit_initialization()
        groups = component.signals(component.names("output"))

        def read() -> list:
            return [list(component.get(g)) for g in groups]
        for k in range(5):
            component.do_step(k * 0.01, 0.01)
        before = read()
        component.set_values(inputs)
        assert read() == before
        component.do_step(0.05, 0.01)
        assert read() != before  # a step does move them: the comparison can fail
    finally:
        component.close()
