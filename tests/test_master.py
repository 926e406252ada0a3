"""The closed-loop master (orchestration.cosim.master) through the built FMUs: connections,
recorded columns, agreement with the model cores called directly, and FMU errors."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
from closed_loop import closed_loop
from fmpy import read_model_description

from estimator_fmu.interface import EVENT_INPUTS, INPUT_NAMES
from estimator_fmu.interface import OUTPUT_NAMES as ESTIMATOR_OUTPUTS
from fmu_common.shim import has_shim
from orchestration.cosim import master
from orchestration.cosim.fmi import Component, Signals
from orchestration.cosim.master import CoSimulation, simulate
from plant_fmu.interface import OUTPUT_NAMES as PLANT_OUTPUTS

# The stepping scenario's settings (orchestration/runs/scenarios/stepping.toml); a step near 10 s.
PLANT_START = {"operator.start_time": 10.0, "operator.step_interval": 7.9, "operator.steps": 2,
               "slip.time": 15.0, "seed": 1}
ESTIMATOR_START = {"synchronize": False}
STEP = 0.01


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu"


def variables(fmu) -> dict:
    return {v.name: v for v in read_model_description(str(fmu)).modelVariables}


def names(fmu, causality: str) -> list[str]:
    return [name for name, v in variables(fmu).items() if v.causality == causality]


def cores_loop(stop_time: float, plant_start: dict, estimator_start: dict) -> tuple[list[str], np.ndarray]:
    """The master's data flow with the cores in one Python loop (tests/closed_loop.py), its record
    as the master's columns: the master records the point at stop_time too."""
    columns = ["time", *PLANT_OUTPUTS, *ESTIMATOR_OUTPUTS]
    record = closed_loop(stop_time + STEP, plant_start, estimator_start, dt=STEP)
    return columns, np.column_stack([record[c] for c in columns])


def in_order(result, columns: list[str]) -> np.ndarray:
    return result.data[:, [result.columns.index(c) for c in columns]]


@pytest.fixture(scope="module")
def stepping_12s(fmus):
    return simulate(*fmus, 12.0, STEP, plant_start=PLANT_START, estimator_start=ESTIMATOR_START)


# --- the FMI calls the master makes ---------------------------------------------------------------
def test_batched_sets_and_gets_round_trip_through_the_fmu(fmus):
    _, estimator_fmu = fmus
    comp = Component(estimator_fmu, "estimator")
    try:
        reals, booleans = comp.signals(INPUT_NAMES)
        assert (reals.kind, booleans.kind) == ("Real", "Boolean") and len(reals.names) + len(booleans.names) == len(INPUT_NAMES)
        pattern = ([1, 0, 1, 0, 0, 1] * 2)[:len(booleans.names)]
        for offset in (0.5, 7.25):  # the first call of a tuple of references compiles its accessor, the next uses it
            reals.array[:] = np.arange(len(reals.names)) + offset
            booleans.array[:] = pattern
            comp.set(reals)
            comp.set(booleans)
            reals.array[:] = 0.0
            booleans.array[:] = 0
            comp.get(reals)
            comp.get(booleans)
            np.testing.assert_array_equal(reals.array, np.arange(len(reals.names)) + offset)
            np.testing.assert_array_equal(booleans.array, pattern)
        assert not [m for m in comp.messages if not m.startswith("[OK]")]
    finally:
        comp.close()


def test_a_bad_value_reference_is_logged_and_read_as_zero(fmus):
    _, estimator_fmu = fmus
    comp = Component(estimator_fmu, "estimator")
    try:
        group = Signals("Real", ["tracker.x", "status"])
        group.bind({"tracker.x": comp.variables["tracker.x"].valueReference,
                    "status": comp.variables["status"].valueReference})  # an Integer read as a Real
        group.array[:] = 9.0
        comp.get(group)  # logged, not fatal: the instance lives on
        np.testing.assert_array_equal(group.array, [0.0, 0.0])
        status = comp.variables["status"].valueReference
        assert f"[Error] value reference {status} is not a Real variable" in comp.messages
        comp.set_values({"tracker.x": 3.5})
        x = comp.signals(["tracker.x"])[0]
        comp.get(x)
        assert list(x.array) == [3.5]
    finally:
        comp.close()


# --- connections and columns -------------------------------------------------------------------
def test_connections_are_found_by_shared_names(fmus):
    plant_fmu, estimator_fmu = fmus
    with CoSimulation(plant_fmu, estimator_fmu) as cosim:
        connections = {(c.source, c.target): c.names for c in cosim.connections}
    assert set(connections) == {("plant", "estimator"), ("estimator", "plant")}, "nothing else is connected"
    estimator_inputs = names(estimator_fmu, "input")
    assert set(estimator_inputs) == set(INPUT_NAMES)
    provided = [n for n in estimator_inputs if n in names(plant_fmu, "output")]
    assert connections["plant", "estimator"] == provided, "every estimator input the plant has comes from it"
    assert set(estimator_inputs) - set(provided) <= set(EVENT_INPUTS), "only the events may lack a source"
    assert connections["estimator", "plant"] == ["step_command"]
    assert names(plant_fmu, "input") == ["step_command"]


def test_connected_variables_have_the_same_type_and_unit_on_both_ends(fmus):
    plant, estimator = (variables(f) for f in fmus)
    for name in (n for n in INPUT_NAMES if n in plant):
        assert (plant[name].type, plant[name].unit) == (estimator[name].type, estimator[name].unit), name
    assert plant["step_command"].type == estimator["step_command"].type == "Boolean"


def test_recorded_columns_are_time_and_every_output_of_both_fmus_with_units(fmus, stepping_12s):
    result = stepping_12s
    plant, estimator = (variables(f) for f in fmus)
    outputs = {n: v for v in (plant, estimator) for n, v in v.items() if v.causality == "output"}
    assert result.columns[0] == "time"
    assert len(result.columns) == len(set(result.columns)) == 1 + len(PLANT_OUTPUTS) + len(ESTIMATOR_OUTPUTS)
    assert set(result.columns[1:]) == set(outputs) == set(PLANT_OUTPUTS) | set(ESTIMATOR_OUTPUTS)
    assert result.units["time"] == "s"
    assert set(result.units) == set(result.columns)
    for name, variable in outputs.items():
        assert result.units[name] == (variable.unit or ""), name
    assert result.units["tracker.x"] == "mm" and result.units["F.y"] == "mm" and result.units["heart_rate_est"] == "Hz"
    assert result.data.shape == (1201, len(result.columns))
    np.testing.assert_array_equal(result.time, np.arange(1201) * STEP)


# --- the same closed loop as the cores ------------------------------------------------------------
def test_fmi_closed_loop_equals_the_cores_in_one_python_loop(stepping_12s):
    result = stepping_12s
    assert result.error is None, result.error
    columns, direct = cores_loop(12.0, PLANT_START, ESTIMATOR_START)
    assert sorted(columns) == sorted(result.columns)
    through_fmi = in_order(result, columns)
    assert through_fmi.shape == direct.shape
    np.testing.assert_allclose(through_fmi, direct, rtol=0.0, atol=1e-9)
    # the run exercises both directions of the loop: the estimator's command started a step
    assert result["step_command"].max() == 1.0 and result["truth.step_count"][-1] == 1.0


def test_the_masters_shortcuts_do_not_change_the_results(fmus, stepping_12s, monkeypatch):
    # Inputs are normally set straight from the record (their sources lie side by side) and
    # Integer/Boolean inputs only when they change: gather and set every input every step instead.
    monkeypatch.setattr(master, "_side_by_side", lambda group, sources: False)
    monkeypatch.setattr(master, "_changed", lambda source: (lambda k: True))
    plain = simulate(*fmus, 12.0, STEP, plant_start=PLANT_START, estimator_start=ESTIMATOR_START)
    assert plain.error is None, plain.error
    assert plain.columns == stepping_12s.columns
    np.testing.assert_array_equal(plain.data, stepping_12s.data)


def test_the_bound_calls_keep_the_gil_for_pythonfmu_fmus_only(fmus):
    # A pythonfmu FMU runs its Python in the calling thread under the GIL: the master's bound
    # calls keep it (a PyDLL function). Any other FMU's are plain CDLL calls, which release it.
    component = Component(fmus[0], "plant")
    try:
        assert component.runs_python
        assert component._raw("fmi2DoStep")._flags_ & ctypes._FUNCFLAG_PYTHONAPI
        component.runs_python = False  # as for an FMU another tool generated
        assert not component._raw("fmi2DoStep")._flags_ & ctypes._FUNCFLAG_PYTHONAPI
    finally:
        component.close()


# --- FMU errors -----------------------------------------------------------------------------------
def test_a_bad_parameter_stops_the_run_at_the_first_step_with_the_fmus_message(fmus):
    # within its bounds, refused by the plant's own check at exitInitializationMode
    result = simulate(*fmus, 2.0, STEP, plant_start={"robot.step_length": 30.0})
    assert result.error is not None
    assert "plant" in result.error and "fmi2DoStep" in result.error and "Discard" in result.error
    assert "robot.step_length" in result.error, result.error
    assert any("robot.step_length" in m and m.startswith("[Error]") for m in result.messages["plant"])
    assert result.data.shape == (1, len(result.columns)), "the initial row is kept"
    assert result.time[0] == 0.0


def test_an_error_midway_stops_the_run_and_keeps_the_rows_recorded_so_far(fmus):
    # With valid parameters and any inputs the FMUs do not fail, so the fault is injected
    # through FMI: at t = 1 s (the progress callback) the host resets the estimator
    # (fmi2Reset), which leaves it uninitialized; its next doStep is refused with a logged
    # reason.
    plant_fmu, estimator_fmu = fmus
    with CoSimulation(plant_fmu, estimator_fmu, PLANT_START, ESTIMATOR_START) as cosim:
        def progress(t: float) -> None:
            if t >= 1.0:
                estimator = cosim.components["estimator"]
                estimator.call("fmi2Reset", estimator.fmu.component)
        result = cosim.run(5.0, progress)
        plant_columns = [result.columns.index(n) for n in cosim.components["plant"].names("output")]
    assert result.error is not None and result.error.startswith("estimator: fmi2DoStep returned fmi2"), result.error
    assert "refused" in result.error, result.error  # by the shim (life cycle) or by the slave (not initialized)
    # rows 0 .. 1.01 s were recorded (the plant stepped past 1.01 s, the estimator failed there)
    assert len(result.data) == 102
    np.testing.assert_allclose(result.time[-1], 1.01)
    reference = simulate(plant_fmu, estimator_fmu, 1.01, STEP, plant_start=PLANT_START,
                         estimator_start=ESTIMATOR_START)
    assert reference.error is None
    np.testing.assert_array_equal(result.data[:-1], reference.data[:-1])
    # at 1.01 s the reset estimator reads its start values; the plant's row is the reference's
    np.testing.assert_array_equal(result.data[-1, plant_columns], reference.data[-1, plant_columns])


def test_a_fixed_parameter_set_midway_is_refused(fmus):
    # At t = 1 s the host sets the estimator's fixed parameter phase_axis.cardiac to an axis
    # that does not exist. The binary shim refuses that set (fmi2Error, naming the parameter),
    # which stops the run; pythonfmu's binary alone returns fmi2OK, and the slave logs the
    # refusal and keeps the value: the run goes on unchanged.
    plant_fmu, estimator_fmu = fmus
    with CoSimulation(plant_fmu, estimator_fmu, PLANT_START, ESTIMATOR_START) as cosim:
        def progress(t: float) -> None:
            if t >= 1.0:
                cosim.components["estimator"].set_values({"phase_axis.cardiac": 5})
        result = cosim.run(2.0, progress)
    if has_shim(estimator_fmu):
        assert result.error is not None
        assert result.error.startswith("estimator: fmi2SetInteger returned fmi2Error"), result.error
        assert "phase_axis.cardiac" in result.error and "fixed parameter" in result.error
        assert any("phase_axis.cardiac" in m for m in result.messages["estimator"])
        assert len(result.data) == 101  # rows 0 .. 1.0 s: the run stopped at the refused set
        np.testing.assert_allclose(result.time[-1], 1.0)
        return
    assert result.error is None and len(result.data) == 201
    assert any("'phase_axis.cardiac' is fixed" in m for m in result.messages["estimator"])


def test_a_parameter_out_of_bounds_stops_the_run_before_it_starts_naming_it(fmus):
    with pytest.raises(master.FmuError, match=r"plant: fmi2SetReal returned fmi2Error: .*tracker.position_noise.x = -1 "
                                              r"is outside its range \[0, 100\]"):
        simulate(*fmus, 1.0, STEP, plant_start={"tracker.position_noise.x": -1.0})


def test_the_host_runs_on_after_an_fmu_error(fmus):
    failed = simulate(*fmus, 1.0, STEP, plant_start={"robot.step_length": 30.0})
    assert failed.error is not None
    with pytest.raises(master.FmuError):
        simulate(*fmus, 1.0, STEP, plant_start={"tracker.position_noise.x": -1.0})
    again = simulate(*fmus, 1.0, STEP, plant_start=PLANT_START, estimator_start=ESTIMATOR_START)
    assert again.error is None and len(again.data) == 101


def test_a_closed_cosimulation_refuses_to_run(fmus):
    cosim = CoSimulation(*fmus)
    cosim.close()
    with pytest.raises(RuntimeError, match="closed"):
        cosim.run(1.0)
