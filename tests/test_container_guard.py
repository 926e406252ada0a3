"""HeartLanderClosedLoop.fmu: the guard in front of container.so, and its completed model description.

Every crash-risk case runs in a fresh child process (tests/container_calls.py) with a timeout, so
that a crash fails with its exit code and a hang with the timeout instead of blocking the suite.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description

from fmu_common.shim import compiler
from orchestration.cosim import container, container_description
from orchestration.cosim.container_guard import guard_header
from orchestration.cosim.ssp import write_ssp

HERE = Path(__file__).resolve().parent
ERROR = 3


@pytest.fixture(scope="module")
def built(fmu_dir, tmp_path_factory) -> Path:
    if compiler() is None:
        pytest.skip("no C compiler: the container keeps container.so alone")
    out = tmp_path_factory.mktemp("guarded")
    return container.build_container(write_ssp(fmu_dir, out / "HeartLander.ssp"))


@pytest.fixture(scope="module")
def unzipped(built, tmp_path_factory) -> Path:
    return Path(fmpy.extract(str(built), unzipdir=str(tmp_path_factory.mktemp("unzipped"))))


@pytest.fixture(scope="module")
def variables(built) -> dict:
    return {v.name: v for v in read_model_description(str(built)).modelVariables}


def run_case(unzipped: Path, case: str, *args) -> dict:
    guid = read_model_description(str(unzipped)).guid
    done = subprocess.run([sys.executable, str(HERE / "container_calls.py"), str(unzipped), guid, case,
                           *(str(a) for a in args)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["done"]
    result["stderr"] = done.stderr
    result["status"] = dict(result["calls"])
    return result


def refused(result: dict, label: str, words: str) -> None:
    """The call `label` gave fmi2Error and a message at error level holding `words`."""
    assert result["status"][label] == ERROR, (label, result["calls"])
    assert any(status == ERROR and words in message for status, message in result["log"]), (words, result["log"])


def good_steps_pass(result: dict) -> None:
    assert [s for label, s in result["calls"] if label == "good_step"] and \
        all(s == 0 for label, s in result["calls"] if label == "good_step"), result["calls"]


def last_vr(variables: dict, kind: str) -> int:
    return max(v.valueReference for v in variables.values() if v.type == kind)


def test_a_good_run_steps_and_logs_no_error(unzipped, variables):
    result = run_case(unzipped, "good", variables["truth.E.x"].valueReference)
    good_steps_pass(result)
    assert math.isfinite(result["value"])
    assert not [m for s, m in result["log"] if s >= ERROR], result["log"]  # no "Solver configure...."


def test_value_references_out_of_range_are_refused_for_each_type(unzipped, variables):
    integers = {v.valueReference for v in variables.values() if v.type == "Integer"}
    undeclared = min(integers) - 1  # the container's own port below the first declared Integer
    result = run_case(unzipped, "value_references", last_vr(variables, "Real"), last_vr(variables, "Integer"),
                      last_vr(variables, "Boolean"), undeclared)
    past = last_vr(variables, "Real") + 1
    refused(result, "get_real_past_last", f"value reference {past} is not declared for a Real variable")
    refused(result, "set_real_past_last", f"fmi2SetReal: refused: value reference {past}")
    refused(result, "get_real_huge", "value reference 4294967295 is not declared")
    refused(result, "get_integer_past_last", "not declared for a Integer variable")
    refused(result, "set_integer_undeclared", f"value reference {undeclared} is not declared")
    refused(result, "get_boolean_past_last", "not declared for a Boolean variable")
    refused(result, "set_boolean_past_last", "fmi2SetBoolean: refused")
    refused(result, "get_real_as_integer", "value reference 1 is not declared for a Integer")
    assert result["status"]["get_last_real"] == 0
    good_steps_pass(result)


def test_only_parameters_are_set_and_a_fixed_one_not_after_initialization(unzipped, variables):
    fixed = variables["plant.operator.start_time"]
    result = run_case(unzipped, "sets", variables["truth.E.x"].valueReference, fixed.valueReference)
    refused(result, "set_output", "(truth.E.x) is not a parameter or an input")
    assert result["status"]["set_fixed_before"] == 0
    refused(result, "set_fixed_after", "(plant.operator.start_time) is a fixed parameter")
    assert result["fixed"] == 5.0  # the value set before initialization stays
    good_steps_pass(result)


def test_step_sizes_and_communication_points_that_are_not_a_step_are_refused(unzipped):
    result = run_case(unzipped, "step_sizes")
    for h in ("nan", "inf", "-inf", "0.0", "-0.01", "1e+300"):
        refused(result, f"h={h}", "fmi2DoStep: refused: the step size")
    refused(result, "t=nan", "currentCommunicationPoint nan is not 0")
    refused(result, "t=inf", "currentCommunicationPoint inf is not 0")
    refused(result, "t=0.02", "currentCommunicationPoint 0.02 is not 0, where the last step ended")
    good_steps_pass(result)  # the instance is unchanged: it steps from 0


def test_start_and_stop_times_that_are_not_finite_are_refused(unzipped):
    result = run_case(unzipped, "start_times")
    for label in ("nan", "inf", "1e300"):
        refused(result, f"setup_{label}", "the start time must be finite, |t| <= 1e+09 s")
    refused(result, "setup_stop_nan", "the stop time must be finite and not before the start time")
    refused(result, "setup_stop_before_start", "the stop time must be finite")
    assert result["status"]["setup"] == 0
    good_steps_pass(result)


def test_a_freed_instance_keeps_a_tombstone_and_a_second_free_is_refused(unzipped):
    result = run_case(unzipped, "free_twice")  # also after the host unloads the library, as fmpy does
    assert result["status"]["step_after_free"] == result["status"]["get_after_free"] == ERROR
    assert result["stderr"].count("refused: the instance was freed (fmi2FreeInstance)") == 2, result["stderr"]
    assert result["stderr"].count("fmi2FreeInstance: refused: the instance was freed already") == 2


def test_calls_out_of_the_life_cycle_are_refused(unzipped, variables):
    result = run_case(unzipped, "phases", variables["plant.operator.start_time"].valueReference)
    refused(result, "step_before_initialization", "fmi2DoStep: refused: not allowed while the instance is instantiated")
    refused(result, "exit_before_enter", "fmi2ExitInitializationMode: refused: not allowed")
    refused(result, "setup_in_initialization", "not allowed while the instance is in initialization mode")
    refused(result, "exit_again", "not allowed while the instance is stepping")
    refused(result, "enter_after_exit", "fmi2EnterInitializationMode: refused")
    good_steps_pass(result)
    refused(result, "step_after_terminate", "not allowed while the instance is terminated")
    refused(result, "set_after_terminate", "fmi2SetReal: refused: not allowed while the instance is terminated")
    refused(result, "state_call", "fmi2GetFMUstate: refused: the container FMU does not provide it")


def test_after_a_reset_it_steps_again_only_after_initialization(unzipped):
    result = run_case(unzipped, "reset")
    assert result["status"]["reset"] == 0
    refused(result, "step_after_reset", "not allowed while the instance is instantiated")
    good_steps_pass(result)  # from 0 again, after setup, enter and exit
    assert [label for label, _ in result["calls"]].count("good_step") == 6


def test_null_and_bad_instantiation_arguments_are_refused(unzipped):
    result = run_case(unzipped, "nulls")
    assert not any(result["instances"].values()), result["instances"]  # every one a NULL instance
    messages = "\n".join(m for _, m in result["log"])
    for words in ("the instance name is NULL or empty", "the guid is not this FMU's", "the resource location is NULL",
                  "only co-simulation"):
        assert words in messages, words
    assert "the callback functions are NULL" in result["stderr"]
    refused(result, "get_null_refs", "NULL value references or values")
    refused(result, "get_null_values", "fmi2GetReal: refused: NULL")
    refused(result, "set_null_values", "fmi2SetReal: refused: NULL")
    refused(result, "debug_null_categories", "5 categories in a NULL array")
    assert result["status"]["step_null_instance"] == result["status"]["get_null_instance"] == ERROR
    assert "refused: the instance is NULL" in result["stderr"]
    good_steps_pass(result)


def test_fmusim_runs_it_bare_without_an_error_line(built, tmp_path):
    fmusim = os.environ.get("HEARTLANDER_FMUSIM")
    if not fmusim:
        pytest.skip("fmusim is not installed here: set HEARTLANDER_FMUSIM to its path")
    done = subprocess.run([fmusim, "--interface-type", "cs", "--stop-time", "0.1", "--output-interval", "0.01",
                           "--output-file", str(tmp_path / "out.csv"), str(built)],
                          env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "[Error]" not in done.stdout + done.stderr
    assert len((tmp_path / "out.csv").read_text().splitlines()) == 12  # a header and t = 0 .. 0.1


# --- the model description -----------------------------------------------------------------------

def test_its_reals_carry_the_units_and_every_variable_a_description(built, variables, plant_fmu, estimator_fmu):
    plant = {v.name: v for v in read_model_description(str(plant_fmu)).modelVariables}
    estimator = {v.name: v for v in read_model_description(str(estimator_fmu)).modelVariables}
    assert variables["time"].unit == "s"
    assert variables["E.x"].unit == estimator["E.x"].unit == "mm"
    assert variables["truth.heart_rate"].unit == plant["truth.heart_rate"].unit
    assert variables["plant.operator.start_time"].unit == "s"
    assert variables["heartlanderplant.tracker.x"].unit == plant["tracker.x"].unit
    inners = {"output": lambda name: estimator.get(name) or plant.get(name),
              "parameter": lambda name: (plant if name.startswith("plant.") else estimator)[name.split(".", 1)[1]]}
    checked = 0
    for name, variable in variables.items():  # every exposed Real has the unit of the variable inside
        if variable.type == "Real" and variable.causality in inners:
            assert variable.unit == inners[variable.causality](name).unit, name
            checked += 1
    assert checked > 60
    assert all(variable.description for variable in variables.values())
    units = {u.name for u in read_model_description(str(built)).unitDefinitions}
    assert {v.unit for v in variables.values() if v.unit} <= units


def test_its_dependencies_are_the_inner_fmus_mapped_through_the_container(built, variables):
    description = read_model_description(str(built))
    assert description.outputs and all(u.dependencies == [] for u in description.outputs)  # no feedthrough inside
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in description.initialUnknowns}
    # E at t = 0 is the tracker position the plant gives at t = 0, which its parameters make
    assert {"plant.seed", "plant.tracker.position_noise.x"} <= initial["E.x"]
    assert "estimator.synchronize" not in initial["truth.E.x"] and "plant.seed" in initial["truth.E.x"]
    assert all(variables[name].causality == "parameter" for names in initial.values() for name in names)


def test_it_names_the_project_as_author_with_version_and_licence(built):
    description = read_model_description(str(built))
    metadata = container_description.project_metadata()
    assert description.author == metadata["author"] and description.author != "root"
    assert description.license == "MIT" and description.version == metadata["version"]
    assert metadata["author"] in description.copyright


def test_the_guard_knows_every_declared_value_reference(built):
    import zipfile
    with zipfile.ZipFile(built) as archive:
        names = archive.namelist()
        _, header = guard_header(archive.read("modelDescription.xml"), 0.01)
    assert "binaries/linux64/HeartLanderClosedLoop.container.so" in names
    declared = {v.valueReference for v in read_model_description(str(built)).modelVariables}
    assert sum(f"{{{vr}u," in header for vr in declared) == len(declared)
    assert "#define GUARD_MAX_STEP 10000.0" in header
