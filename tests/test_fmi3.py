"""The FMI 3.0 twins (`heartlander build --fmi 3`): their interface, fmpy, and their closed loop
through fmpy's FMI 3.0 API against the FMI 2.0 loop of our master, bit for bit.

The FMI 2.0 and 3.0 FMUs run in this one process: their scripts have distinct module names.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from estimator_fmu import interface as estimator_interface
from estimator_fmu.status import Status
from fmu_common.arrays import group
from fmu_common.build import build_all
from orchestration.cli import main
from orchestration.cosim import master3
from orchestration.cosim.master import simulate
from orchestration.runs.scenarios import load
from plant_fmu import interface as plant_interface

ARRAYS = {  # the vectors the twins declare: (FMU, FMI 3.0 name) -> (elements, unit)
    ("plant", "tracker.position"): (3, "mm"), ("plant", "tracker.q"): (4, "1"),
    ("plant", "truth.E"): (3, "mm"), ("plant", "truth.F"): (3, "mm"), ("plant", "truth.R"): (3, "mm"),
    ("plant", "truth.C"): (3, "mm"), ("plant", "truth.q"): (4, "1"),
    ("estimator", "tracker.position"): (3, "mm"), ("estimator", "tracker.q"): (4, "1"),
    ("estimator", "E"): (3, "mm"), ("estimator", "F"): (3, "mm"), ("estimator", "R"): (3, "mm"),
    ("estimator", "C"): (3, "mm"), ("estimator", "q"): (4, "1"),
}
INTERFACES = {"plant": plant_interface, "estimator": estimator_interface}


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus3")
    assert main(["build", "--out", str(out), "--fmi", "3"]) == 0
    return out / "fmi3"


def fmu3(fmi3_dir: Path, which: str) -> Path:
    return fmi3_dir / ("HeartLanderPlant.fmu" if which == "plant" else "HeartLanderEstimator.fmu")


def variables(path: Path) -> dict:
    return {v.name: v for v in fmpy.read_model_description(str(path)).modelVariables}


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_fmpy_validate_finds_no_problems(fmi3_dir, which):
    path = fmu3(fmi3_dir, which)
    assert fmpy.read_model_description(str(path)).fmiVersion == "3.0"
    assert validate_fmu(str(path)) == []


def test_vectors_are_arrays_sized_by_structural_parameters_with_units(fmi3_dir):
    for (which, name), (size, unit) in ARRAYS.items():
        v = variables(fmu3(fmi3_dir, which))[name]
        assert v.type == "Float64" and v.unit == unit, (which, name)
        (dimension,) = v.dimensions
        assert dimension.variable.causality == "structuralParameter" and dimension.variable.type == "UInt64"
        assert int(dimension.variable.start) == size, (which, name)
    plant = variables(fmu3(fmi3_dir, "plant"))
    assert "tracker.x" not in plant and "truth.E.x" not in plant  # no scalar twins left
    assert plant["seed"].causality == "parameter" and plant["respiration.amplitude"].unit == "mm"


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_the_variables_are_the_interface_files_grouped(fmi3_dir, which):
    # every interface variable is in exactly one FMI 3.0 variable: a new one needs no adapter change
    interface = INTERFACES[which]
    found = variables(fmu3(fmi3_dir, which))
    for declared in (interface.INPUTS, interface.OUTPUTS):
        grouped = group(declared)
        assert [m for g in grouped for m in g.members] == [v.name for v in declared]
        for g in grouped:
            assert found[g.name].causality == g.causality


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_the_gait_phase_and_the_status_are_enumerations_as_in_the_fmi2_fmus(fmi3_dir, which, request):
    # FMI 3.0's <EnumerationType>, read with fmi3GetInt64; the same items as the FMI 2.0 FMU's
    fmi2 = variables(request.getfixturevalue(f"{which}_fmu"))
    for name, declared in INTERFACES[which].ENUMERATIONS.items():
        variable = variables(fmu3(fmi3_dir, which))[name]
        assert variable.type == "Enumeration" and variable.declaredType.name == declared.name
        items = [(i.name, int(i.value), i.description) for i in variable.declaredType.items]
        assert items == list(declared.items) == [(i.name, int(i.value), i.description)
                                                 for i in fmi2[name].declaredType.items]


@pytest.mark.parametrize("which", ["plant", "estimator"])
def test_outputs_declare_no_feedthrough_and_initial_unknowns_their_knowns(fmi3_dir, which):
    description = fmpy.read_model_description(str(fmu3(fmi3_dir, which)))
    parameters = {v.name for v in description.modelVariables if v.causality == "parameter"}
    starts_from = {"estimator": {"tracker.position", "tracker.q", "resp_rate", "heart_rate"}, "plant": set()}[which]
    for unknown in description.outputs:
        assert unknown.dependencies == []
    for unknown in description.initialUnknowns:
        assert {v.name for v in unknown.dependencies} == parameters | starts_from


def test_fmpy_simulates_the_plant_twin_as_the_fmi2_plant(fmi3_dir, plant_fmu):
    scalars = ["truth.resp_rate", "truth.heart_rate", "truth.resp_phase", "truth.step_count", "resp_rate"]
    runs = [fmpy.simulate_fmu(str(path), stop_time=2.0, output_interval=0.01, output=scalars,
                              start_values={"seed": 4})
            for path in (plant_fmu, fmu3(fmi3_dir, "plant"))]
    assert len(runs[0]) == len(runs[1]) == 201
    for name in scalars:
        assert np.array_equal(runs[0][name], runs[1][name]), name
    assert np.ptp(runs[1]["truth.resp_phase"]) > 0.1


def test_fmpy_simulates_the_estimator_twin(fmi3_dir):
    run = fmpy.simulate_fmu(str(fmu3(fmi3_dir, "estimator")), stop_time=0.5, output_interval=0.01,
                            output=["status", "resp_rate_est"])
    assert len(run) == 51 and set(run["status"]) == {Status.CONVERGING}  # no tracker sample: it waits, converging


@pytest.mark.slow
def test_the_fmi3_closed_loop_equals_the_fmi2_loop_bit_for_bit(fmi3_dir, plant_fmu, estimator_fmu):
    scenario = load("stepping")
    starts = scenario.start_values("plant"), scenario.start_values("estimator")
    two = simulate(plant_fmu, estimator_fmu, scenario.duration, scenario.step_size, *starts)
    assert two.error is None
    three = master3.simulate(fmu3(fmi3_dir, "plant"), fmu3(fmi3_dir, "estimator"), scenario.duration,
                             scenario.step_size, *starts)
    element = {}
    for interface in INTERFACES.values():
        for g in group(interface.OUTPUTS):
            element.update({m: (f"{g.name}[{i}]" if g.size else g.name) for i, m in enumerate(g.members, 1)})
    assert set(element.values()) | {"time"} == set(three)
    for name in two.columns[1:]:
        assert np.array_equal(two[name], three[element[name]]), name
    assert three["truth.step_count"][-1] == 2 and np.ptp(three["E[1]"]) > 1.0  # the run did something


@pytest.mark.slow
def test_a_bad_parameter_fails_the_first_step_naming_it_and_the_host_survives(fmi3_dir):
    # In a fresh process, which goes on to run a good loop after the failed one: the host
    # survives the discard. It then leaves by os._exit: pythonfmu3 0.3.4's own teardown at
    # interpreter exit can abort the process after a discarded step ("corrupted double-linked
    # list", docs/hosts.md), a fault of that library's exit path, not of the run.
    plant, estimator = fmu3(fmi3_dir, "plant"), fmu3(fmi3_dir, "estimator")
    script = (f"import os\nfrom pathlib import Path\nfrom orchestration.cosim import master3\n"
              f"try:\n    master3.simulate(Path({str(plant)!r}), "
              f"Path({str(estimator)!r}), 0.05, 0.01, {{}}, {{'window.resp.lower': 2.0}})\n"
              f"except master3.FmuError as error:\n    print(error)\n"
              f"good = master3.simulate(Path({str(plant)!r}), Path({str(estimator)!r}), 0.05, 0.01, {{}}, {{}})\n"
              f"print('good run', len(good['time']))\n"
              f"os._exit(0)\n")
    for _ in range(3):
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert "estimator: fmi3DoStep failed" in done.stdout
        assert "parameter 'window.resp.lower' must be <= 1, got 2" in done.stdout
        assert "good run 6" in done.stdout, done.stdout


def test_build_fmi3_needs_no_fmi2_build(tmp_path):
    assert [p.name for p in build_all(tmp_path, 3)] == ["HeartLanderPlant.fmu", "HeartLanderEstimator.fmu"]
    assert not (tmp_path / "HeartLanderPlant.fmu").exists()


def test_a_structural_parameter_keeps_its_size_and_says_why(fmi3_dir):
    component = master3.Component3(fmu3(fmi3_dir, "plant"), "sized", {"axes": 4})
    try:
        assert "structural parameter 'axes' is 3, got 4" in " ".join(component.messages)
        component.exit_initialization()
        component.do_step(0.0, 0.01)
        (sizes,) = component.signals(["axes"])
        (position,) = component.signals(component.elements("truth.E"))
        assert component.get(sizes) == [3] and len(component.get(position)) == 3
    finally:
        component.close()


def test_fmusim_runs_the_plant_twin_as_an_fmi3_host(fmi3_dir, plant_fmu, tmp_path):
    # A native FMI 3.0 host (skipped with its reason where HEARTLANDER_FMUSIM is not set):
    # prepared as for the FMI 2.0 FMUs; it writes an array as its elements separated by spaces.
    from fmu_common.host_env import native_env
    from orchestration.cosim import native_hosts as hosts
    try:
        fmusim = hosts.fmusim_executable()
    except hosts.HostError as error:
        pytest.skip(str(error))
    out = tmp_path / "plant3.csv"
    done = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "2", "--output-interval", "0.01",
                           "--start-value", "seed", "3", "--output-file", str(out), str(fmu3(fmi3_dir, "plant"))],
                          env=native_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr + done.stdout
    rows = [line.split(",") for line in out.read_text().splitlines()]
    header = [h.strip('"') for h in rows[0]]
    three = np.array([[float(x) for x in row[header.index("truth.F")].split()] for row in rows[1:]])
    two = fmpy.simulate_fmu(str(plant_fmu), stop_time=2.0, output_interval=0.01, start_values={"seed": 3},
                            output=["truth.F.x", "truth.F.y", "truth.F.z"])
    assert three.shape == (201, 3) and np.ptp(three[:, 2]) > 0.5  # the heart moves
    assert np.abs(three - np.column_stack([two["truth.F.x"], two["truth.F.y"], two["truth.F.z"]])).max() <= 1e-9
