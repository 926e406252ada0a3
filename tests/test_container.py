"""HeartLanderClosedLoop.fmu: what `heartlander build` writes with fmu-manipulation-toolbox, and its interface.

Its agreement with the master is in tests/test_hosts.py (the `container` host).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from orchestration.cli import main
from orchestration.cosim import container
from orchestration.cosim.ssp import read_parameter_set, write_ssp
from orchestration.runs.scenarios import shipped


@pytest.fixture(scope="module")
def built(fmu_dir, tmp_path_factory) -> tuple[Path, Path]:
    out = tmp_path_factory.mktemp("container")
    ssp = write_ssp(fmu_dir, out / "HeartLander.ssp")
    return ssp, container.build_container(ssp)


@pytest.mark.slow
def test_build_writes_the_closed_loop_fmu_beside_the_ssp(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path)]) == 0
    assert f"wrote {tmp_path / 'HeartLanderClosedLoop.fmu'}" in capsys.readouterr().out
    assert read_model_description(str(tmp_path / "HeartLanderClosedLoop.fmu")).coSimulation is not None


def test_it_exposes_the_estimates_the_truth_and_the_scenario_parameters(built):
    ssp, fmu = built
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    outputs = {name for name, v in variables.items() if v.causality == "output"}
    estimator = {n for c, n, _ in container.exposed_outputs(ssp) if c == "estimator"}
    assert {"E.x", "E.y", "E.z", "F.x", "R.y", "C.z", "resp_phase", "cardiac_phase", "step_command",
            "status"} <= estimator
    assert outputs == estimator | {n for c, n, _ in container.exposed_outputs(ssp) if c == "plant"}
    assert {"truth.E.x", "truth.F.z", "truth.R.y", "truth.C.x", "truth.step_count"} <= outputs
    assert not any(name.startswith("tracker.") for name in outputs)  # measurements stay inside
    parameters = {name for name, v in variables.items() if v.causality == "parameter"}
    for scenario in shipped("closed-loop"):  # every value a shipped closed-loop scenario sets can be set on the container
        for component, values in read_parameter_set(ssp, scenario).items():
            assert {f"{component}.{name}" for name in values} <= parameters, scenario
    assert variables["plant.seed"].type == "Integer" and variables["estimator.synchronize"].type == "Boolean"


def fmutool_check(fmu: Path) -> None:
    fmutool = Path(sys.executable).with_name("fmutool")
    done = subprocess.run([str(fmutool), "-input", str(fmu), "-check"], capture_output=True, text=True)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    assert "compliant with FMI-2.0" in log and "No semantic error" in log, log
    assert "WARNING" not in log and "ERROR" not in log, log


def test_it_validates_in_fmpy_and_fmutool(built):
    _, fmu = built
    assert validate_fmu(str(fmu)) == []
    fmutool_check(fmu)


@pytest.mark.parametrize("which", ["plant_fmu", "estimator_fmu"])
def test_fmutool_finds_both_fmus_clean_with_their_dependencies(which, request):
    fmutool_check(request.getfixturevalue(which))


def test_without_fmucontainer_the_build_says_why(monkeypatch, built):
    ssp, _ = built
    monkeypatch.setattr(container.shutil, "which", lambda *args, **kwargs: None)
    with pytest.raises(container.ContainerError, match=r"^fmucontainer not found: pip install 'heartlander\[container\]'$"):
        container.build_container(ssp, ssp.parent / "absent")


def test_build_without_fmucontainer_fails_in_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(container.shutil, "which", lambda *args, **kwargs: None)
    assert main(["build", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("heartlander build: fmucontainer not found") and len(err.strip().splitlines()) == 1
