"""Bad input at the FMI interface, in fmpy and in libcosim: the host survives and frees the instance.

Each case runs in a child process, so that a crash of the host would show as its exit code.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from estimator_fmu.status import Status

LIBCOSIM_CASE = textwrap.dedent("""
    import math, sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    fmu, case = sys.argv[1], sys.argv[2]
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=10_000_000)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="x"))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    if case == "bad-parameter":
        execution.real_initial_value(index, refs["tracker.position_noise.x"], -1.0)
    elif case == "bad-window":
        execution.real_initial_value(index, refs["window.cardiac.lower"], 0.9)
    elif case == "nan-input":
        execution.real_initial_value(index, refs["tracker.qw"], 1.0)
    ok = execution.step(1)
    if case == "nan-input":
        manipulator.slave_real_values(index, [refs["tracker.x"], refs["heart_rate"]], [math.nan, math.inf])
        ok = all(execution.step(1) for _ in range(50))
        values = observer.last_real_values(index, [refs["E.x"], refs["F.x"], refs["heart_rate_est"]])
        print("RESULT", "finite" if all(math.isfinite(v) for v in values) else "NON-FINITE")
    print("RESULT", "stepped" if ok else "refused")
    del execution  # frees the instance
    print("RESULT", "freed")
""")


def run_child(code: str, *args: str) -> list[str]:
    """The child's RESULT lines; fails the test when the child dies."""
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"the host died ({done.returncode}): {done.stderr[-1500:]}"
    return [line.split()[1] for line in done.stdout.splitlines() if line.startswith("RESULT ")]


@pytest.fixture(scope="module")
def libcosim_available():
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except (ImportError, OSError) as error:
        if os.environ.get("HEARTLANDER_REQUIRE_HOSTS") == "1":
            pytest.fail(f"libcosim cannot load: {error}")
        pytest.skip(f"libcosim cannot load: {error}")


def test_libcosim_survives_a_bad_parameter(fmu_dir, libcosim_available):
    # within its bounds, refused at exitInitializationMode: every step is discarded
    assert run_child(LIBCOSIM_CASE, str(fmu_dir / "HeartLanderEstimator.fmu"), "bad-window") == ["refused", "freed"]


@pytest.mark.parametrize("host", ["libcosim", "ecospy", "ecos_cli"])
def test_the_libcosim_and_ecos_runners_refuse_a_parameter_set_out_of_bounds_before_the_host_sees_it(
        fmu_dir, tmp_path, host):
    # The FMU refuses such a value with fmi2Error at the set call, which libcosim 0.0.6 turns
    # into an exception that escapes its worker thread and aborts the process, and which Ecos
    # 0.7.2 passes over, running on with the default value.
    from orchestration.cosim.host_common import HostError
    from orchestration.cosim.hosts import HOSTS
    from orchestration.cosim.ssp import write_ssp

    ssp = write_ssp(fmu_dir, tmp_path / "HeartLander.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(bad, "w") as copy:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "resources/stepping.ssv":
                data = re.sub(rb'(name="plant.operator.start_time">\s*<ssv:Real value=")[^"]*', rb"\g<1>-1", data)
            copy.writestr(info, data)
    with pytest.raises(HostError, match=r"'stepping': plant.operator.start_time = -1 is outside its range \[0, 1000000000\]"):
        HOSTS[host](bad, 0.1, 0.01, "stepping")


def test_the_runners_show_a_bound_as_the_shim_does():
    from fmu_common.parameters import declared, fmi_bounds
    from orchestration.cosim.host_common import bound_problem
    from plant_fmu.parameters import PlantParameters

    meta = next(meta for _, meta in declared(PlantParameters()) if meta["name"] == "cardiac.frequency")
    low, high = fmi_bounds(meta, "Real")
    # the shim's refusal of the same set (tests/test_parameter_bounds.py's REFUSAL)
    assert bound_problem("cardiac.frequency", -1.0, low, high) == "cardiac.frequency = -1 is outside its range (0, 5]"
    assert bound_problem("x", math.inf, 0.0, 1e9) == "x = inf is outside its range [0, 1000000000] (not finite)"
    assert bound_problem("x", 0.5, 0.0, 1.0) is None
    assert bound_problem("x", True, 2.0, 3.0) is None


def test_libcosim_survives_non_finite_inputs_and_the_outputs_stay_finite(fmu_dir, libcosim_available):
    assert run_child(LIBCOSIM_CASE, str(fmu_dir / "HeartLanderEstimator.fmu"), "nan-input") == ["finite", "stepped", "freed"]


def estimator(fmu_dir) -> tuple[FMU2Slave, dict]:
    description = fmpy.read_model_description(str(fmu_dir / "HeartLanderEstimator.fmu"))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=fmpy.extract(str(fmu_dir / "HeartLanderEstimator.fmu")),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="e")
    slave.instantiate()
    return slave, {v.name: v.valueReference for v in description.modelVariables}


def test_fmpy_host_survives_non_finite_inputs_and_a_step_size_that_changes(fmu_dir):
    slave, vr = estimator(fmu_dir)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr["tracker.x"], vr["tracker.qw"], vr["resp_rate"], vr["heart_rate"]], [3.0, 1.0, 0.25, 1.16])
        slave.exitInitializationMode()
        t = 0.0
        for k in range(300):
            h = (0.01, 0.02, 0.005)[k % 3]  # a step size that changes from step to step
            bad = [math.nan if k % 7 == 0 else 3.0, math.inf if k % 11 == 0 else 1.16]
            slave.setReal([vr["tracker.x"], vr["heart_rate"]], bad)
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        values = slave.getReal([vr["E.x"], vr["F.x"], vr["heart_rate_est"]])
        assert all(np.isfinite(values)) and values[0] == pytest.approx(3.0, abs=0.5)
        with pytest.raises(fmpy.fmi1.FMICallException):  # a negative step is refused, fmi2Discard
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=-0.01)
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)  # and the instance goes on
        slave.terminate()
    finally:
        slave.freeInstance()




TINY_STEPS = textwrap.dedent("""
    import json, math, sys
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    path = sys.argv[1]
    description = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=fmpy.extract(path),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="e")
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["tracker.x"], vr["tracker.qw"], vr["resp_rate"], vr["heart_rate"]], [3.0, 1.0, 0.25, 1.16])
    slave.exitInitializationMode()
    t, statuses, refused = 0.0, set(), []
    def step(h):
        global t
        try:
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        except FMICallException as error:
            refused.append([h, error.status])
        statuses.add(slave.getInteger([vr["status"]])[0])
    for h in [0.01] * 300 + [1e-9, 0.01, 1e-7, 0.01, 1e-5, 0.01, 1e-3] + [0.01] * 20 + [5e-324, 1e-10] + [0.01] * 20:
        step(h)
    values = slave.getReal([vr["E.x"], vr["F.x"], vr["heart_rate_est"]])
    print("RESULT", json.dumps({"statuses": sorted(statuses), "refused": refused,
                                "finite": all(math.isfinite(v) for v in values)}))
    slave.terminate()
    slave.freeInstance()
""")


def test_any_step_from_the_minimum_up_is_taken_without_a_restart_and_a_shorter_one_is_refused(fmu_dir):
    done = subprocess.run([sys.executable, "-c", TINY_STEPS, str(fmu_dir / "HeartLanderEstimator.fmu")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-1500:]
    result = json.loads(next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))[7:])
    assert result["refused"] == [[5e-324, 2], [1e-10, 2]] and result["finite"]  # fmi2Discard
    assert Status.RESTARTED not in result["statuses"], result
    assert done.stdout.count("doStep refused: the step size must be in [1e-09, 1e+06] s") == 2, done.stdout[-2000:]
