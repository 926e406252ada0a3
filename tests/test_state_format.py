"""The serialized FMU state as data (fmu_common.state, format 2; docs/fmu-state.md).

In process, the slaves are driven as pythonfmu's binary drives them (their `setup_experiment`,
`exit_initialization_mode`, `do_step` and state hooks); through the FMUs, each risky case runs
in its own process with fmpy's low-level API, with the binary shim in front of pythonfmu's.
"""
from __future__ import annotations

import hashlib
import json
import pickle
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from estimator_fmu.heartlander_estimator import HeartLanderEstimator
from fmu_common import state as fmt
from fmu_common.parameters import declared
from fmu_common.shim import has_shim
from orchestration.runs.scenarios import load, shipped
from plant_fmu.heartlander_plant import HeartLanderPlant

DT = 0.01


class Pair:
    """A plant and an estimator slave in process, connected as the master connects them."""

    def __init__(self, scenario: str | None = None) -> None:
        self.plant = HeartLanderPlant(instance_name="plant")
        self.estimator = HeartLanderEstimator(instance_name="estimator")
        chosen = load(scenario) if scenario else None
        for slave, component in ((self.plant, "plant"), (self.estimator, "estimator")):
            values = chosen.start_values(component) if chosen else {}
            for f, meta in declared(slave.params):
                if meta["name"] in values:
                    setattr(slave.params, f.name, type(getattr(slave.params, f.name))(values[meta["name"]]))
            slave.setup_experiment(0.0, None, None)
            slave.enter_initialization_mode()
        self.plant.exit_initialization_mode()
        self._feed()
        self.estimator.exit_initialization_mode()
        self.t = 0.0

    def _feed(self) -> None:
        for name in self.estimator.inputs:
            if name in self.plant.outputs:
                self.estimator.inputs[name] = self.plant.outputs[name]

    def run(self, steps: int) -> np.ndarray:
        rows = []
        for _ in range(steps):
            self._feed()
            self.plant.inputs["step_command"] = self.estimator.outputs["step_command"]
            assert self.plant.do_step(self.t, DT) and self.estimator.do_step(self.t, DT)
            self.t += DT
            rows.append([*self.plant.outputs.values(), *self.estimator.outputs.values()])
        return np.array(rows, dtype=float)


def serialized(slave) -> bytes:
    data = type(slave)._fmu_state_to_bytes(slave._get_fmu_state())
    assert data.startswith(fmt.MAGIC)
    return data


def restore(slave, data: bytes) -> str:
    """Deserializes and sets a state as pythonfmu does; the refusal reason ('' if restored)."""
    state = type(slave)._fmu_state_from_bytes(data)
    slave._set_fmu_state(state)
    return state["refused"]


def test_serialized_states_replay_bit_identically_and_keep_shared_objects():
    pair = Pair("stepping")
    pair.run(500)
    saved = [serialized(pair.plant), serialized(pair.estimator)]
    first = pair.run(700)
    fresh = Pair("stepping")
    assert restore(fresh.plant, saved[0]) == "" and restore(fresh.estimator, saved[1]) == ""
    fresh.t = 5.0
    assert np.array_equal(fresh.run(700), first)
    # the slave's outputs dict is its core's, as before saving; the parameters object is shared too
    assert fresh.plant.outputs is fresh.plant.plant.outputs and fresh.plant.params is fresh.plant.plant.params
    assert fresh.estimator.outputs is fresh.estimator.estimator.outputs
    assert np.ptp(first[:, 0]) > 1.0


@pytest.mark.parametrize("scenario", shipped())
def test_every_shipped_scenario_saves_and_restores_with_its_schema(scenario):
    # each scenario brings other sub-objects and attributes (slips, dropouts, rate searches, ...):
    # saving refuses an attribute that its class's schema does not list
    pair = Pair(scenario)
    pair.run(1500)
    saved = [serialized(pair.plant), serialized(pair.estimator)]
    expected = pair.run(100)
    fresh = Pair(scenario)
    assert [restore(fresh.plant, saved[0]), restore(fresh.estimator, saved[1])] == ["", ""]
    fresh.t = pair.t - 100 * DT
    assert np.array_equal(fresh.run(100), expected)


def test_the_header_names_the_fmu_its_build_and_the_payload_checksum():
    pair = Pair()
    pair.run(10)
    HeartLanderPlant._guid = "guid-of-this-build"
    try:
        data = serialized(pair.plant)
    finally:
        HeartLanderPlant._guid = ""
    line, _, payload = data[len(fmt.MAGIC):].partition(b"\n")
    header = json.loads(line)
    assert header["format"] == 2 and header["fmu"] == "HeartLanderPlant" and header["guid"] == "guid-of-this-build"
    assert header["sha256"] == hashlib.sha256(payload).hexdigest()
    assert header["tree_bytes"] + header["array_bytes"] == len(payload)
    tree = json.loads(payload[:header["tree_bytes"]])
    assert set(tree) == {"attributes", "arrays"} and set(tree["attributes"]) == set(HeartLanderPlant.STATE_ATTRIBUTES)


def test_restoring_loads_no_module_even_one_the_data_names():
    pair = Pair()
    pair.run(50)
    genuine = serialized(pair.estimator)
    HeartLanderEstimator._fmu_state_from_bytes(genuine)  # numpy's own lazy imports, once
    named = craft({"attributes": {name: {"$obj": "antigravity.fly", "attrs": {}} if name == "estimator" else None
                                  for name in HeartLanderEstimator.STATE_ATTRIBUTES}, "arrays": []},
                  fmu="HeartLanderEstimator")
    before = set(sys.modules)
    assert HeartLanderEstimator._fmu_state_from_bytes(genuine)["refused"] == ""
    refusal = HeartLanderEstimator._fmu_state_from_bytes(named)["refused"]
    assert "no schema named 'antigravity.fly'" in refusal
    assert set(sys.modules) == before and "antigravity" not in sys.modules


# --- refused states: the instance stays as it was --------------------------------------------

def craft(tree: dict, fmu: str = "HeartLanderPlant", guid: str = "") -> bytes:
    """A format-2 state with this tree and a valid checksum (what an attacker can write)."""
    payload = json.dumps(tree).encode()
    header = {"format": 2, "fmu": fmu, "guid": guid, "tree_bytes": len(payload), "array_bytes": 0,
              "sha256": hashlib.sha256(payload).hexdigest()}
    return fmt.MAGIC + json.dumps(header).encode() + b"\n" + payload


def attributes_with(value) -> dict:
    names = HeartLanderPlant.STATE_ATTRIBUTES
    return {"attributes": {name: (value if name == "plant" else None) for name in names}, "arrays": []}


def bad_states(data: bytes, other: bytes) -> dict[str, tuple[bytes, str]]:
    rng = random.Random(7)
    flips = {}
    for _ in range(24):
        position = rng.randrange(len(data))
        flipped = bytearray(data)
        flipped[position] ^= 1 << rng.randrange(8)
        flips[f"bit {position}"] = (bytes(flipped), "")
    system = {"$obj": "posix.system", "attrs": {}}
    return {
        "empty": (b"", "no header"),
        "random": (bytes(rng.randrange(256) for _ in range(5000)), "no header"),
        "truncated header": (data[:40], "header"),
        "truncated payload": (data[:len(data) // 2], "truncated"),
        "padded": (data + b"\0", "truncated or padded"),
        "another FMU": (other, "not of HeartLanderPlant"),
        "format 1 (pickle)": (b"HeartLander FMU state 1\n" + pickle.dumps({"class": "HeartLanderPlant"}), "format '1'"),
        "format 3": (data.replace(b"state 2\n", b"state 3\n", 1), "format '3'"),
        "another build": (craft(attributes_with(None), guid="another-guid"), "another build"),
        "a class outside the schema": (craft(attributes_with(system)), "no schema named 'posix.system'"),
        "missing attributes": (craft({"attributes": {}, "arrays": []}), "saved attributes"),
        "an attribute outside the schema": (
            craft(attributes_with({"$obj": "plant_fmu.surface.Ellipsoid", "attrs": {"center": None, "radii": None,
                                                                                      "__class__": None}})),
            "not as its schema says"),
        "an unknown bit generator": (craft(attributes_with({"$rng": "os.system", "state": None})), "bit generator"),
        "a bad array index": (craft(attributes_with({"$array": 3})), "array index"),
        **flips,
    }


def test_damaged_foreign_and_crafted_states_are_refused_and_the_instance_is_unchanged():
    pair, twin = Pair(), Pair()
    pair.run(100), twin.run(100)
    HeartLanderPlant._guid = "this-build"
    try:
        cases = bad_states(serialized(pair.plant), serialized(pair.estimator))
        messages = []
        pair.plant.log_queue.clear()
        for name, (data, reason) in cases.items():
            refusal = restore(pair.plant, data)
            assert refusal.startswith("state refused: ") and reason in refusal, (name, refusal)
            messages.append(pair.plant.log_queue[-1].msg)
    finally:
        HeartLanderPlant._guid = ""
    assert all("not restored" in m and "the instance is unchanged" in m for m in messages)
    assert np.array_equal(pair.run(200), twin.run(200))


def test_no_exception_leaves_a_state_hook_even_a_base_exception():
    class Raises:
        def __init__(self, error: type[BaseException]) -> None:
            self.error = error

        def __deepcopy__(self, memo):
            raise self.error("raised while copying")

        def __bytes__(self):
            raise self.error("raised while reading")

    pair, twin = Pair(), Pair()
    pair.run(20), twin.run(20)
    plant = pair.plant
    for error in (SystemExit, KeyboardInterrupt, GeneratorExit, MemoryError):
        state = {"refused": "", "class": "HeartLanderPlant",
                 "attributes": {name: Raises(error) for name in plant.STATE_ATTRIBUTES}}
        plant._set_fmu_state(state)
        assert error.__name__ in state["refused"]
        assert HeartLanderPlant._fmu_state_from_bytes(Raises(error))["refused"].startswith("state refused")
        assert HeartLanderPlant._fmu_state_to_bytes(state) == b""
        saved, plant.params = plant.params, Raises(error)
        assert error.__name__ in plant._get_fmu_state()["refused"]
        plant.params = saved
    assert np.array_equal(pair.run(50), twin.run(50))


# --- through the FMUs, each case in its own process -----------------------------------------------

CHILD = textwrap.dedent('''
    import json, sys, fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi1 import FMICallException
    fmu_dir, case, marker = sys.argv[1:4]
    log = []

    def new(name):
        path = f"{fmu_dir}/{name}.fmu"
        md = fmpy.read_model_description(path)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path), modelIdentifier=name, instanceName=name)
        slave.instantiate(loggingOn=True)  # fmpy prints logged messages to stdout
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        return slave, [vr[n] for n in ("tracker.x", "tracker.y", "truth.E.x", "truth.heart_rate") if n in vr]

    def run(slave, refs, start, n):
        out = []
        for k in range(n):
            slave.doStep(currentCommunicationPoint=(start + k) * 0.01, communicationStepSize=0.01)
            out.append(slave.getReal(refs))
        return out

    plant, refs = new("HeartLanderPlant")
    twin, _ = new("HeartLanderPlant")
    run(plant, refs, 0, 100), run(twin, refs, 0, 100)
    state = plant.getFMUstate()
    data = bytes(plant.serializeFMUstate(state))
    plant.freeFMUstate(state)
    result = {}
    if case == "pickle":
        import os, pickle
        class Payload:
            def __reduce__(self):
                return (os.system, (f"touch {marker}",))
        bad = [b"HeartLander FMU state 1\\n" + pickle.dumps(Payload()), data[:24] + pickle.dumps(Payload())]
    elif case == "damaged":
        import random
        rng = random.Random(3)
        bad = [data[: len(data) // 3], bytes(rng.randrange(256) for _ in range(4096))]
        for _ in range(8):
            flipped = bytearray(data)
            flipped[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            bad.append(bytes(flipped))
    elif case == "percent":  # text the refusal message quotes, holding printf conversions
        bad = [b"HeartLander FMU state %s%s%s%s%s%s%n\\n{}", data.replace(b'"fmu":"HeartLanderPlant"', b'"fmu":"%s%n%s%n"')]
    else:  # foreign: the estimator's state
        estimator, _ = new("HeartLanderEstimator")
        other = estimator.getFMUstate()
        bad = [bytes(estimator.serializeFMUstate(other))]
    statuses = []
    for blob in bad:
        try:
            plant.deSerializeFMUstate(blob)
            statuses.append(0)
        except FMICallException as error:
            statuses.append(error.status)
    result["statuses"] = statuses
    twin_rows = run(twin, refs, 100, 200)
    result["same"] = run(plant, refs, 100, 200) == twin_rows
    restored = plant.deSerializeFMUstate(data)  # a good state still restores: back to t = 1 s
    plant.setFMUstate(restored)
    plant.freeFMUstate(restored)
    result["good_after"] = run(plant, refs, 100, 200) == twin_rows
    print(json.dumps(result))
''')


def run_child(fmu_dir: Path, case: str, marker: Path) -> tuple[dict, str]:
    done = subprocess.run([sys.executable, "-c", CHILD, str(fmu_dir), case, str(marker)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stdout + done.stderr


@pytest.fixture(scope="module")
def shimmed(fmu_dir) -> Path:
    if not has_shim(fmu_dir / "HeartLanderPlant.fmu"):
        pytest.skip("the FMUs were built without the shim (no C compiler): pythonfmu gives fmi2OK for a refused state")
    return fmu_dir


@pytest.mark.parametrize("case", ["pickle", "damaged", "foreign", "percent"])
def test_a_bad_state_file_gets_fmi2error_runs_no_code_and_the_instance_steps_on(shimmed, case, tmp_path):
    marker = tmp_path / "code-ran"
    result, output = run_child(shimmed, case, marker)
    assert not marker.exists()  # the pickle's command did not run
    assert result["statuses"] and all(status == 3 for status in result["statuses"]), result  # fmi2Error
    assert result["same"]  # the refused calls left the instance exactly as its twin
    assert result["good_after"]  # and a good state restores afterwards
    assert output.count("fmi2DeSerializeFMUstate: refused: state refused: ") == len(result["statuses"])


# A state whose object graph holds an attribute its schema does not list cannot be serialized. In
# one process that had made and freed many instances of both FMUs (the test suite), asking its size
# crashed the host; the child does the same, then asks for the bytes with a guessed buffer anyway.
UNSERIALIZABLE = textwrap.dedent('''
    import ctypes, gc, json, sys, fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi1 import FMICallException
    fmu_dir = sys.argv[1]

    def new(name, instance):
        path = f"{fmu_dir}/{name}.fmu"
        md = fmpy.read_model_description(path)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path), modelIdentifier=name, instanceName=instance)
        slave.instantiate(loggingOn=True)  # fmpy's logger formats each message, then prints it
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        return slave

    for k in range(6):  # as the suite does before: instances of both FMUs made, stepped, freed
        for name in ("HeartLanderPlant", "HeartLanderEstimator"):
            made = new(name, f"{name}{k}")
            for i in range(20):
                made.doStep(currentCommunicationPoint=i * 0.01, communicationStepSize=0.01)
            made.getFMUstate()  # left for fmi2FreeInstance to free
            made.terminate()
            made.freeInstance()
    plant = new("HeartLanderPlant", "plant")
    for i in range(50):
        plant.doStep(currentCommunicationPoint=i * 0.01, communicationStepSize=0.01)
    # the slave runs in this interpreter: give its core an attribute the plant's schema does not list
    cores = [o.plant for o in gc.get_objects() if type(o).__name__ == "HeartLanderPlant" and o.instance_name == "plant"]
    cores[0].unlisted_by_the_schema = 1.0
    result = {"cores": len(cores), "statuses": []}
    state = plant.getFMUstate()
    for attempt in range(3):
        try:
            plant.serializeFMUstate(state)
            result["statuses"].append(0)
        except FMICallException as error:
            result["statuses"].append(error.status)
    size = ctypes.c_size_t(12345)
    result["size_status"] = plant.dll.fmi2SerializedFMUstateSize(plant.component, state, ctypes.byref(size))
    result["size"] = size.value
    buffer = ctypes.create_string_buffer(1 << 20)  # a host that ignores the error and guesses a size
    result["bytes_status"] = plant.dll.fmi2SerializeFMUstate(plant.component, state, buffer, len(buffer))
    plant.freeFMUstate(state)
    del cores[0].unlisted_by_the_schema
    state = plant.getFMUstate()  # serializable again
    small = ctypes.create_string_buffer(100)
    result["small_status"] = plant.dll.fmi2SerializeFMUstate(plant.component, state, small, len(small))
    result["good_size"] = len(plant.serializeFMUstate(state))
    plant.freeFMUstate(state)
    steps = [plant.fmi2DoStep(plant.component, (50 + i) * 0.01, 0.01, 1) for i in range(50)]
    result["steps"] = steps
    plant.terminate()
    plant.freeInstance()
    print(json.dumps(result))
''')


def test_a_state_that_cannot_be_serialized_gets_fmi2error_and_the_instance_steps_on(shimmed):
    done = subprocess.run([sys.executable, "-c", UNSERIALIZABLE, str(shimmed)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]  # a crash is -11 (SIGSEGV)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["cores"] == 1
    assert result["statuses"] == [3, 3, 3]  # fmi2Error each time
    assert (result["size_status"], result["size"]) == (3, 0)
    assert result["bytes_status"] == 3  # refused: pythonfmu would copy 1 MB out of an empty string
    assert result["small_status"] == 3  # a buffer smaller than the state is refused, too
    assert result["good_size"] > 1000
    assert result["steps"] == [0] * 50  # fmi2OK: the instance steps on
    assert done.stdout.count("fmi2SerializedFMUstateSize: the state could not be serialized") == 4
    assert "fmi2SerializeFMUstate: the state could not be serialized" in done.stdout
    assert "fmi2SerializeFMUstate: refused: a buffer of 100 bytes" in done.stdout
