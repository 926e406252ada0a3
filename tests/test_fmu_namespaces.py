"""Each FMU runs its own Python (fmu_common/namespace.py): FMUs in one process, one of them
with a changed copy of fmu_common, each run the code they carry, in either order.

The changed plant takes no step above 1 ms (MAX_STEP_SIZE in its resources' life_cycle.py);
the stock estimator next to it must still take a 10 ms step, and the plant must refuse one.
Each pair runs in a fresh interpreter: this test process has imported fmu_common itself.
"""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_common.namespace import carried_module, rewrite

# One fmpy process: instantiate the FMUs in the order given, initialize them, and take one
# 10 ms step with each; prints {path: "OK" or the refused status}.
CHILD = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
outcome, instances = {}, []
for path in sys.argv[1:]:
    md = read_model_description(path)
    if md.fmiVersion.startswith("3"):
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=path)
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
    else:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=path)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    instances.append((path, fmu))
for path, fmu in instances:
    try:
        fmu.doStep(0.0, 0.01)
        outcome[path] = "OK"
    except FMICallException as refused:
        outcome[path] = f"refused {refused.status}"
print(json.dumps(outcome))
"""


def changed_copy(fmu: Path, out: Path) -> Path:
    """A copy of the FMU whose own fmu_common takes no step above 1 ms."""
    changed = 0
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in source.infolist():
            data = source.read(info)
            if info.filename.endswith("fmu_common/life_cycle.py"):
                data, changed = data.replace(b"\nMAX_STEP_SIZE = 1e6\n", b"\nMAX_STEP_SIZE = 1e-3\n"), changed + 1
            copy.writestr(info, data)
    assert changed == 1, "the FMU carries one fmu_common/life_cycle.py with MAX_STEP_SIZE = 1e6"
    return out


def run_together(*fmus: Path) -> dict[str, str]:
    done = subprocess.run([sys.executable, "-c", CHILD, *map(str, fmus)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def changed_plant(plant_fmu, tmp_path_factory) -> Path:
    return changed_copy(plant_fmu, tmp_path_factory.mktemp("changed") / "HeartLanderPlant.fmu")


@pytest.mark.parametrize("plant_first", [True, False], ids=["changed plant first", "stock estimator first"])
def test_a_changed_plant_and_a_stock_estimator_each_run_their_own_code(changed_plant, estimator_fmu, plant_first):
    order = (changed_plant, estimator_fmu) if plant_first else (estimator_fmu, changed_plant)
    outcome = run_together(*order)
    assert outcome[str(estimator_fmu)] == "OK"  # the stock limit, 1e6 s
    assert outcome[str(changed_plant)] == "refused 2"  # its own limit, 1 ms: fmi2Discard


def test_two_builds_of_one_fmu_carry_different_packages(plant_fmu, tmp_path):
    from fmu_common.build import build_fmu, recipes

    again = build_fmu(recipes()[0], tmp_path)
    names = [carried_module(zipfile.ZipFile(f).namelist(), "fmu_common.life_cycle") for f in (plant_fmu, again)]
    assert names[0] != names[1] and all(n.startswith("heartlander_plant_") for n in names)


def test_the_fmu_carries_no_package_under_its_plain_name(plant_fmu, estimator_fmu):
    for fmu in (plant_fmu, estimator_fmu):
        with zipfile.ZipFile(fmu) as archive:
            names = archive.namelist()
            top = {n.split("/")[1] for n in names if n.startswith("resources/") and n.count("/") > 1}
            module = archive.read("resources/slavemodule.txt").decode().strip()
        namespace = module.removesuffix("_slave")
        assert top == {"pythonfmu", namespace}, top
        assert f"resources/{module}.py" in names
        assert carried_module(names, "fmu_common.life_cycle") == f"{namespace}.fmu_common.life_cycle"


def test_the_shim_asks_the_fmus_own_life_cycle_after_a_restored_state(plant_fmu):
    from fmu_common.shim import model_header

    with zipfile.ZipFile(plant_fmu) as archive:
        own = carried_module(archive.namelist(), "fmu_common.life_cycle")
        header = model_header(archive.read("modelDescription.xml"), life_cycle=own)[1]
    assert f'#define SHIM_LIFE_CYCLE_MODULE "{own}"' in header


def test_the_rewrite_moves_absolute_imports_of_the_carried_packages_only():
    source = ("from fmu_common.slave import DeclaredSlave\nfrom .interface import INPUTS\n"
              "from plant_fmu.interface import (\n    OUTPUTS,\n)\nfrom numpy import pi\n    # fmu_common.x\n")
    assert rewrite(source, {"fmu_common", "plant_fmu"}, "ns_1") == (
        "from ns_1.fmu_common.slave import DeclaredSlave\nfrom .interface import INPUTS\n"
        "from ns_1.plant_fmu.interface import (\n    OUTPUTS,\n)\nfrom numpy import pi\n    # fmu_common.x\n")
    with pytest.raises(ValueError, match="line 1|:1:"):
        rewrite("import fmu_common.slave\n", {"fmu_common"}, "ns_1")


def test_the_fmi3_twins_each_run_their_own_code(tmp_path):
    from orchestration.cli import main

    assert main(["build", "--out", str(tmp_path), "--fmi", "3"]) == 0
    folder = tmp_path / "fmi3"
    plant = changed_copy(folder / "HeartLanderPlant.fmu", tmp_path / "HeartLanderPlant.fmu")
    for order in ((plant, folder / "HeartLanderEstimator.fmu"), (folder / "HeartLanderEstimator.fmu", plant)):
        outcome = run_together(*order)
        assert outcome[str(folder / "HeartLanderEstimator.fmu")] == "OK"
        assert outcome[str(plant)].startswith("refused")
