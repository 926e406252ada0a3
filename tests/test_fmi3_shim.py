"""The FMI 3.0 twins behind their shim (fmu_common/shim/fmi3_shim.c): bare native hosts run them,
their FMU state is got, set and serialized through fmpy's FMI 3.0 API, a varying step size is
taken as the FMI 2.0 FMUs take it, the shim's life-cycle, time and argument checks, and no fault
at the host's exit. fmpy runs in child processes, so that a crash is a failed test.
"""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
import shim_builds
from fmpy.validation import validate_fmu

from fmu_common.build import build_all
from fmu_common.shim import has_shim
from orchestration.cosim import native_hosts

BARE = {"PATH": "/usr/bin:/bin"}


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory) -> Path:
    shim_builds.require_shim(3, "no C compiler: the twins keep pythonfmu3's binary alone")
    out = tmp_path_factory.mktemp("fmus3-shim")
    return build_all(out, 3)[0].parent


@pytest.fixture(scope="module")
def fmusim() -> Path:
    try:
        return native_hosts.fmusim_executable()
    except native_hosts.HostError as error:
        pytest.skip(str(error))


def twin(fmi3_dir: Path, which: str) -> Path:
    return fmi3_dir / f"HeartLander{which}.fmu"


@pytest.mark.parametrize("which", ["Plant", "Estimator"])
def test_the_twins_carry_the_shim_declare_state_and_variable_steps_and_validate(fmi3_dir, which):
    path = twin(fmi3_dir, which)
    assert has_shim(path)
    with zipfile.ZipFile(path) as archive:
        cosim = ElementTree.fromstring(archive.read("modelDescription.xml")).find("CoSimulation").attrib
    for flag in ("canGetAndSetFMUState", "canSerializeFMUState", "canHandleVariableCommunicationStepSize"):
        assert cosim[flag] == "true", flag
    assert validate_fmu(str(path)) == []


def run_fmusim(fmusim: Path, fmu: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "1", "--output-interval", "0.01",
                           *options, "--output-file", str(out), str(fmu)], env=BARE, capture_output=True,
                          text=True, timeout=300)


def fmusim_columns(csv: Path) -> dict[str, np.ndarray]:
    """fmusim's CSV: an array is its elements separated by spaces."""
    rows = [line.split(",") for line in csv.read_text().splitlines()]
    header = [h.strip('"') for h in rows[0]]
    return {name: np.array([[float(x) for x in row[i].split()] for row in rows[1:]]) for i, name in enumerate(header)}


SIMULATE_CHILD = """
import json, sys
import fmpy
result = fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.01, start_values=json.loads(sys.argv[3]),
                           output=[sys.argv[2]])
print(json.dumps(result[sys.argv[2]].tolist()))
"""


def fmpy_run(fmu: Path, signal: str, starts: dict) -> list:
    """fmpy.simulate_fmu in a child process (an FMU run in this one would put its resources
    first on sys.path, where the build then finds the packages)."""
    done = subprocess.run([sys.executable, "-c", SIMULATE_CHILD, str(fmu), signal, json.dumps(starts)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("which, signal", [("Plant", "truth.F"), ("Estimator", "q")])
def test_bare_fmusim_runs_each_twin_and_agrees_with_fmpy(fmi3_dir, fmusim, tmp_path, which, signal):
    out = tmp_path / f"{which}.csv"
    done = run_fmusim(fmusim, twin(fmi3_dir, which), out, "--start-value", "seed", "3") if which == "Plant" else \
        run_fmusim(fmusim, twin(fmi3_dir, which), out)
    assert done.returncode == 0, done.stderr + done.stdout
    native = fmusim_columns(out)[signal]
    reference = np.array(fmpy_run(twin(fmi3_dir, which), signal, {"seed": 3} if which == "Plant" else {}))
    assert native.shape == (101, reference.shape[1])
    assert np.abs(native - reference).max() <= 1e-12
    if which == "Plant":
        assert np.ptp(native[:, 2]) > 0.1  # the heart moves


STATE_CHILD = """
import json, sys
import fmpy
from fmpy.fmi3 import FMU3Slave
path, signal = sys.argv[1], sys.argv[2]
md = fmpy.read_model_description(path)
vrs = {v.name: v.valueReference for v in md.modelVariables}
slave = FMU3Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="state")
logged = []
slave.instantiate(logMessage=lambda env, status, category, message: logged.append(message.decode()))
early = slave.getFMUState()  # taken before initialization
slave.enterInitializationMode(startTime=0.0)
slave.exitInitializationMode()
t = 0.0
for h in (0.01, 0.005, 0.02, 0.001, 0.0125):  # a varying step size
    slave.doStep(t, h); t += h
def run(n):
    global t
    values = []
    for _ in range(n):
        slave.doStep(t, 0.01); t += 0.01
        values.append(list(slave.getFloat64([vrs[signal]], nValues=3)))
    return values
state = slave.getFMUState()
start = t
first = run(20)
blob = slave.serializeFMUState(state)
slave.setFMUState(state); t = start
again = run(20)
restored = slave.deserializeFMUState(blob)
slave.setFMUState(restored); t = start
from_bytes = run(20)
late = slave.getFMUState()
slave.setFMUState(state); t = start
wrong_time = None
try:
    slave.doStep(start + 0.2, 0.01)
except Exception as error:
    wrong_time = str(error)
slave.setFMUState(early)  # back to instantiated: a step is refused until initialized again
before_init = None
try:
    slave.doStep(0.0, 0.01)
except Exception as error:
    before_init = str(error)
slave.enterInitializationMode(startTime=0.0); slave.exitInitializationMode()
slave.doStep(0.0, 0.01); t = 0.01
slave.freeFMUState(restored); slave.freeFMUState(late); slave.freeFMUState(state); slave.freeFMUState(early)
slave.terminate(); slave.freeInstance()
print(json.dumps({"first": first, "again": again, "from_bytes": from_bytes, "bytes": len(blob),
                  "wrong_time": wrong_time, "before_init": before_init, "end": t, "logged": logged}))
"""


@pytest.mark.parametrize("which, signal", [("Plant", "truth.F"), ("Estimator", "F")])
def test_fmu_state_get_set_and_serialize_round_trip_through_fmpy(fmi3_dir, which, signal):
    done = subprocess.run([sys.executable, "-c", STATE_CHILD, str(twin(fmi3_dir, which)), signal],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["bytes"] > 1000
    assert out["again"] == out["first"] and out["from_bytes"] == out["first"]  # bit for bit
    assert len({tuple(row) for row in out["first"]}) > 1 or which == "Estimator"  # the plant moves
    # after the set, the next step starts at the restored state's time: a later one is refused
    assert out["wrong_time"] is not None and "fmi3DoStep failed" in out["wrong_time"]
    # a state taken before initialization brings that phase back (the shim asks the slave's life cycle)
    assert out["before_init"] is not None and "fmi3DoStep failed" in out["before_init"]
    assert any("fmi3DoStep: refused: not allowed while the instance is instantiated" in m for m in out["logged"])


VARIABLE_STEPS = (0.01, 0.005, 0.02, 0.001, 1e-9, 0.0125, 0.5, 0.003)
STEPS_CHILD = """
import json, sys
import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
path, version, steps = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
md = fmpy.read_model_description(path)
vrs = {v.name: v.valueReference for v in md.modelVariables}
kind = FMU3Slave if version == "3" else FMU2Slave
slave = kind(guid=md.guid, unzipDirectory=fmpy.extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
             instanceName="steps")
slave.instantiate()
if version == "3":
    slave.enterInitializationMode(startTime=0.0)
else:
    slave.setupExperiment(startTime=0.0); slave.enterInitializationMode()
slave.exitInitializationMode()
t, rows = 0.0, []
for h in steps:
    slave.doStep(t, h); t += h
    if version == "3":
        rows.append(list(slave.getFloat64([vrs["truth.E"]], nValues=3)))
    else:
        rows.append(slave.getReal([vrs["truth.E.x"], vrs["truth.E.y"], vrs["truth.E.z"]]))
slave.terminate(); slave.freeInstance()
print(json.dumps(rows))
"""


def test_a_varying_step_size_is_taken_as_the_fmi2_plant_takes_it(fmi3_dir, plant_fmu):
    runs = {}
    for version, path in (("3", twin(fmi3_dir, "Plant")), ("2", plant_fmu)):
        done = subprocess.run([sys.executable, "-c", STEPS_CHILD, str(path), version, json.dumps(VARIABLE_STEPS)],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        runs[version] = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(runs["3"]) == len(VARIABLE_STEPS)
    assert runs["3"] == runs["2"]  # every step taken, the same motion, bit for bit


CHECKS_CHILD = """
import ctypes, json, sys
import fmpy
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
path = sys.argv[1]
md = fmpy.read_model_description(path)
vrs = {v.name: v.valueReference for v in md.modelVariables}
folder = fmpy.extract(path)
slave = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="checks")
logged = []
callback = fmi3LogMessageCallback(lambda env, status, category, message: logged.append(message.decode()))
def instantiate(name, token, resources):
    return slave.fmi3InstantiateCoSimulation(name, token, resources, 0, 0, 0, 0, None, 0, None, callback,
                                             fmi3IntermediateUpdateCallback())
token = md.guid.encode()
out = {"null_name": instantiate(None, token, None) is None,
       "null_token": instantiate(b"x", None, None) is None,
       "wrong_token": instantiate(b"x", b"{not-this-one}", None) is None,
       "no_folder": instantiate(b"x", token, b"/no/such/folder/") is None,
       "http": instantiate(b"x", token, b"http://example.org/resources/") is None}
beside = instantiate(b"beside", token, None)  # no resourcePath: the folder beside the binary
out["null_path_runs"] = beside is not None
slave.fmi3FreeInstance(beside)
slave.component = instantiate(b"checks", token, (str(folder) + "/resources/").encode())  # logging to `logged`
def status(call, *args):
    try:
        call(*args)
        return "ok"
    except Exception as error:
        return str(error)
out["step_before_init"] = status(slave.doStep, 0.0, 0.01)
slave.enterInitializationMode(startTime=0.0)
slave.exitInitializationMode()
out["fixed_after_init"] = status(slave.setFloat64, [vrs["cardiac.frequency"]], [1.5])
out["nan_time"] = status(slave.doStep, float("nan"), 0.01)
out["ahead"] = status(slave.doStep, 0.5, 0.01)
out["good"] = status(slave.doStep, 0.0, 0.01)
out["null_categories"] = status(slave.fmi3SetDebugLogging, slave.component, 1, 5, None)
state = slave.getFMUState()
copy = ctypes.c_void_p(state.value)
slave.freeFMUState(state)
out["null_after_free"] = state.value is None
out["free_copy"] = status(slave.freeFMUState, copy)  # freed already, through a copy of the pointer
out["set_freed"] = status(slave.setFMUState, copy)
out["damaged_bytes"] = status(slave.deserializeFMUState, b"not a state at all")
out["good_after"] = status(slave.doStep, 0.01, 0.01)
slave.terminate(); slave.freeInstance()
out["logged"] = logged
print(json.dumps(out))
"""


def test_the_shim_refuses_bad_arguments_states_calls_out_of_order_and_steps_at_the_wrong_time(fmi3_dir):
    done = subprocess.run([sys.executable, "-c", CHECKS_CHILD, str(twin(fmi3_dir, "Plant"))],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for case in ("null_name", "null_token", "wrong_token", "no_folder", "http"):
        assert out[case] is True, case
    assert out["null_path_runs"] is True
    log = "\n".join(out["logged"])
    for reason in ("instanceName is NULL", "instantiationToken is NULL", "is not this FMU's", "is not a folder",
                   "is not a file URI"):
        assert f"fmi3InstantiateCoSimulation: refused: {reason}" in log or reason in log, reason
    assert "fmi3DoStep failed" in out["step_before_init"]
    assert "not allowed while the instance is instantiated" in log
    assert "fmi3SetFloat64 failed" in out["fixed_after_init"] and "cardiac.frequency" in log
    assert "fmi3DoStep failed" in out["nan_time"] and "is not finite" in log
    assert "fmi3DoStep failed" in out["ahead"] and "where the last step ended" in log
    assert out["good"] == "ok"
    assert "fmi3SetDebugLogging failed with status 3" in out["null_categories"]  # fmi3Error
    assert "categories is NULL with nCategories = 5" in log
    assert out["null_after_free"] is True
    assert "fmi3FreeFMUState failed" in out["free_copy"] and "not a live state of this instance" in log
    assert "fmi3SetFMUState failed" in out["set_freed"]
    assert "fmi3DeserializeFMUState failed" in out["damaged_bytes"]
    assert out["good_after"] == "ok"  # the instance steps on


def test_a_bare_host_exits_with_code_0_after_both_twins(fmi3_dir, fmusim, tmp_path):
    for which in ("Plant", "Estimator"):
        done = run_fmusim(fmusim, twin(fmi3_dir, which), tmp_path / f"{which}.csv")
        assert done.returncode == 0, done.stderr + done.stdout


@pytest.mark.slow
def test_no_invalid_memory_access_at_the_hosts_exit(fmi3_dir, fmusim, tmp_path):
    # pythonfmu3's library destructor releases its static Python state after exit() has
    # destroyed it (valgrind: "Invalid read ... finalizePythonInterpreter ... _dl_fini", a block
    # freed by __run_exit_handlers); the shim releases it first, from its own exit handler
    valgrind = subprocess.run(["sh", "-c", "command -v valgrind"], capture_output=True, text=True).stdout.strip()
    if not valgrind:
        pytest.skip("valgrind is not installed")
    done = subprocess.run([valgrind, str(fmusim), "--interface-type", "cs", "--stop-time", "0.02",
                           str(twin(fmi3_dir, "Plant"))], env={**BARE, "PYTHONMALLOC": "malloc"},
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ERROR SUMMARY" in done.stderr  # valgrind ran
    assert "finalizePythonInterpreter" not in done.stderr, done.stderr[-5000:]
