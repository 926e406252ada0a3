"""Bounded parameters declare min and max in the model description, from their declarations
(fmu_common/parameters.py), and a value outside them is refused at once: by the shim at the
set call with fmi2Error and a logged message (fmpy and fmusim), by the Python slave at the set
and at exitInitializationMode in a host without the shim.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest

from estimator_fmu.heartlander_estimator import HeartLanderEstimator
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.life_cycle import Phase
from fmu_common.parameters import declared, fmi_bounds
from plant_fmu.heartlander_plant import HeartLanderPlant
from plant_fmu.parameters import PlantParameters

FMUSIM = os.environ.get("HEARTLANDER_FMUSIM")
PARAMETERS = {"HeartLanderPlant": PlantParameters, "HeartLanderEstimator": EstimatorParameters}
REFUSAL = "cardiac.frequency = -1 is outside its range (0, 5]"


def kind_of(field) -> str:
    return "Boolean" if field.type in ("bool", bool) else "Integer" if field.type in ("int", int) else "Real"


def typed_elements(fmu: Path) -> dict[str, ElementTree.Element]:
    """Each variable's type element (FMI 2.0's <Real>, FMI 3.0's <Float64> itself), by name."""
    with zipfile.ZipFile(fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    return {node.get("name"): (next(iter(node)) if node.tag == "ScalarVariable" else node)
            for node in root.find("ModelVariables")}


def check_declared_bounds(fmu: Path, parameters: type) -> None:
    elements = typed_elements(fmu)
    bounded = 0
    for f, meta in declared(parameters()):
        element, kind = elements[meta["name"]], kind_of(f)
        if kind == "Boolean" or (meta["low"] is None and meta["high"] is None):
            assert element.get("min") is None and element.get("max") is None, meta["name"]
            continue
        bounded += 1
        low, high = fmi_bounds(meta, kind)
        number = float if kind == "Real" else int
        declared_min, declared_max = element.get("min"), element.get("max")
        assert (declared_min is None) == (low is None) and (declared_max is None) == (high is None), meta["name"]
        if low is not None:
            assert number(declared_min) == low, meta["name"]
            if meta["low_open"]:  # the next value above the open end, which itself is outside
                assert number(declared_min) > meta["low"] and math.nextafter(low, -math.inf) <= meta["low"]
        if high is not None:
            assert number(declared_max) == high == meta["high"], meta["name"]
        start = number(element.get("start"))
        assert (low is None or start >= low) and (high is None or start <= high), meta["name"]
    assert bounded > 40  # the plant has 80, the estimator 47


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_every_bounded_parameter_declares_min_and_max_from_its_declaration(which, request):
    fmu = request.getfixturevalue(f"{which}_fmu")
    check_declared_bounds(fmu, PARAMETERS[fmu.stem])


def test_an_open_lower_end_is_declared_as_the_next_double_above_it(plant_fmu):
    element = typed_elements(plant_fmu)["cardiac.frequency"]
    assert float(element.get("min")) == math.nextafter(0.0, 1.0) and float(element.get("max")) == 5.0


def test_the_fmi3_twins_declare_the_same_bounds(tmp_path):
    from orchestration.cli import main

    assert main(["build", "--out", str(tmp_path), "--fmi", "3"]) == 0
    for name, parameters in PARAMETERS.items():
        check_declared_bounds(tmp_path / "fmi3" / f"{name}.fmu", parameters)


def test_fmpy_simulate_with_a_start_value_out_of_range_exits_non_zero_naming_it(plant_fmu):
    fmpy = Path(sys.executable).with_name("fmpy")
    done = subprocess.run([str(fmpy), "simulate", str(plant_fmu), "--start-values", "cardiac.frequency", "-1"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    assert REFUSAL in done.stdout + done.stderr


@pytest.mark.skipif(not FMUSIM, reason="fmusim not configured (HEARTLANDER_FMUSIM=path)")
def test_fmusim_with_a_start_value_out_of_range_exits_non_zero_naming_it(plant_fmu, tmp_path):
    done = subprocess.run([FMUSIM, "--start-value", "cardiac.frequency", "-1", "--output-file",
                           str(tmp_path / "out.csv"), str(plant_fmu)], capture_output=True, text=True, timeout=120,
                          env={"PATH": "/usr/bin:/bin"})
    assert done.returncode != 0
    assert REFUSAL in done.stdout + done.stderr


@pytest.mark.skipif(not FMUSIM, reason="fmusim not configured (HEARTLANDER_FMUSIM=path)")
def test_fmusim_takes_a_start_value_within_range_and_says_nothing(plant_fmu, tmp_path):
    done = subprocess.run([FMUSIM, "--start-value", "cardiac.frequency", "1.3", "--stop-time", "0.1",
                           "--output-file", str(tmp_path / "out.csv"), str(plant_fmu)],
                          capture_output=True, text=True, timeout=120, env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 0 and done.stdout + done.stderr == "", done.stdout + done.stderr


# One fmpy process: each case sets values (all at once) and reads them back, printing the
# status and the values read; the estimator's tunable prediction.horizon also after init.
SETS = textwrap.dedent("""
    import json, sys
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    path, cases = sys.argv[1], json.loads(sys.argv[2])
    description = fmpy.read_model_description(path)
    variables = {v.name: v for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=fmpy.extract(path),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="bounds")
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    def apply(values):
        kind = variables[next(iter(values))].type
        refs = [variables[n].valueReference for n in values]
        set_, get = (slave.setReal, slave.getReal) if kind == "Real" else (slave.setInteger, slave.getInteger)
        try:
            set_(refs, [float(v) if kind == "Real" else int(v) for v in values.values()])
            status = "OK"
        except FMICallException as error:
            status = error.status
        return [status, get(refs)]
    outcome = [apply(case) for case in cases["before"]]
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    outcome += [apply(case) for case in cases["after"]]
    print("RESULT", json.dumps(outcome))
""")


def sets(fmu: Path, before: list[dict], after: list[dict] = ()) -> tuple[list, str]:
    done = subprocess.run([sys.executable, "-c", SETS, str(fmu), json.dumps({"before": before, "after": list(after)})],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    result = next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))
    return json.loads(result[len("RESULT "):]), done.stdout


def test_the_shim_refuses_a_set_out_of_range_at_the_call_and_sets_nothing(plant_fmu):
    cases = [{"cardiac.frequency": -1}, {"cardiac.frequency": 0}, {"cardiac.frequency": "nan"},
             {"cardiac.frequency": 5.000000001}, {"cardiac.frequency": 5}, {"respiration.amplitude": 0},
             {"respiration.amplitude": 2.5, "cardiac.amplitude": 31}, {"slip.count": -1}, {"slip.count": 3}]
    outcome, log = sets(plant_fmu, cases)
    statuses = [status for status, _ in outcome]
    assert statuses == [3, 3, 3, 3, "OK", "OK", 3, 3, "OK"]  # fmi2Error at the call
    values = [read for _, read in outcome]
    assert values[0] == values[1] == values[2] == values[3] == [1.16] and values[4] == [5.0]
    assert values[6] == [0.0, 2.0]  # neither of the two was set
    assert values[7] == [1] and values[8] == [3]
    assert REFUSAL in log and "slip.count = -1 is outside its range [0, 10000]" in log
    assert "cardiac.amplitude = 31 is outside its range [0, 30]" in log


def test_the_shim_refuses_a_tunable_parameter_out_of_range_after_initialization(estimator_fmu):
    outcome, log = sets(estimator_fmu, [], [{"prediction.horizon": 3}, {"prediction.horizon": 0.5}])
    assert outcome == [[3, [0.15]], ["OK", [0.5]]]
    assert "prediction.horizon = 3 is outside its range [0, 2]" in log


def errors(slave) -> list[str]:
    return [m.msg for m in slave.log_queue if m.status.name == "error"]


def reference(slave, name: str) -> int:
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def test_without_the_shim_the_slave_refuses_the_set_and_then_its_initialization():
    slave = HeartLanderPlant(instance_name="no shim")
    slave.setup_experiment(0.0, None, None)
    slave.set_real([reference(slave, "cardiac.frequency")], [-1.0])
    assert slave.params.cardiac_frequency == 1.16
    assert errors(slave) == ["parameter 'cardiac.frequency' must be > 0, got -1 (refused at the set; it stays 1.16)"]
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.phase is Phase.ERROR and "'cardiac.frequency' must be > 0" in slave.failure
    assert slave.do_step(0.0, 0.01) is False


def test_without_the_shim_a_valid_value_after_a_refused_one_is_taken():
    slave = HeartLanderEstimator(instance_name="no shim")
    vr = reference(slave, "harmonics.cardiac.x")
    slave.set_integer([vr], [11])
    slave.set_integer([vr], [3])
    slave.enter_initialization_mode()
    slave.inputs["tracker.qw"] = 1.0
    slave.exit_initialization_mode()
    assert slave.phase is Phase.STEPPING and slave.params.harmonics_cardiac_x == 3
    assert errors(slave) == ["parameter 'harmonics.cardiac.x' must be <= 10, got 11 (refused at the set; it stays 5)"]


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_fmutool_check_finds_nothing(which, request):
    fmu = request.getfixturevalue(f"{which}_fmu")
    done = subprocess.run([str(Path(sys.executable).with_name("fmutool")), "-input", str(fmu), "-check"],
                          capture_output=True, text=True, timeout=120)
    log = done.stdout + done.stderr
    assert done.returncode == 0 and "No semantic error" in log and "WARNING" not in log and "ERROR" not in log, log


def test_the_shims_bounds_table_is_read_from_either_fmi_version(plant_fmu, tmp_path):
    from fmu_common.shim import bounds_rows
    from orchestration.cli import main

    assert main(["build", "--out", str(tmp_path), "--fmi", "3"]) == 0
    for fmu in (plant_fmu, tmp_path / "fmi3" / "HeartLanderPlant.fmu"):
        with zipfile.ZipFile(fmu) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        rows = [row for row in bounds_rows(root) if '"cardiac.frequency"' in row]
        assert len(rows) == 1 and f"{math.nextafter(0.0, 1.0).hex()}, {5.0.hex()}, \"(0, 5]\"" in rows[0], rows
