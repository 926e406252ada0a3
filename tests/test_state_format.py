"""The FMU state as data (fmu_common.state, fmu_common.fmu_state, format 3; docs/fmu-state.md).

In process, the slaves are driven as pythonfmu's binary drives them (their `setup_experiment`,
`exit_initialization_mode`, `do_step` and state hooks); through the FMUs, each risky case runs
in its own process with fmpy's low-level API, with the binary shim in front of pythonfmu's.
"""
from __future__ import annotations

import gzip
import hashlib
import json
import math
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
from fmu_common.life_cycle import Phase
from fmu_common.parameters import declared
from fmu_common.shim import has_shim
from orchestration.runs.scenarios import load, shipped
from plant_fmu.heartlander_plant import HeartLanderPlant
from plant_fmu.plant import Plant
from plant_fmu.presets import PORCINE

DT = 0.01
DATA = Path(__file__).with_name("data")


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


def plant_slave(start: dict | None = None) -> HeartLanderPlant:
    slave = HeartLanderPlant(instance_name="plant")
    for f, meta in declared(slave.params):
        if meta["name"] in (start or {}):
            setattr(slave.params, f.name, type(getattr(slave.params, f.name))(start[meta["name"]]))
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    return slave


def plant_run(slave: HeartLanderPlant, steps: int, first: int = 0) -> np.ndarray:
    rows = []
    for k in range(first, first + steps):
        slave.inputs["step_command"] = k % 250 < 3
        assert slave.do_step(k * DT, DT)
        rows.append(list(slave.outputs.values()))
    return np.array(rows, dtype=float)


# --- the round trip ------------------------------------------------------------------------------

# The plant's every part at once: drift, heavy tails, a field bias, faults of every kind, steps, slips.
EVERYTHING = {**PORCINE, "tracker.noise_dof": 5.0, "tracker.field_bias": 1.0, "dropout.probability": 0.1,
              "outlier.probability": 0.05, "quaternion.glitch_probability": 0.05, "ecg.extra_r_wave_probability": 0.3,
              "ecg.missed_r_wave_probability": 0.2, "ventilator.extra_inspiration_probability": 0.3,
              "operator.step_interval": 2.0, "operator.start_time": 1.0, "operator.jitter": 0.3, "slip.time": 3.0,
              "dropout.time": 2.0, "distortion.time": 1.0, "cardiac.step_time": 2.0}


@pytest.mark.parametrize("start", [{}, EVERYTHING], ids=["phantom", "everything"])
def test_the_plant_core_saves_only_its_true_state_and_continues_bit_identically(start):
    params = plant_slave(start).params
    core = Plant(params)
    for k in range(1234):
        core.step(DT, k % 250 < 3)
    saved = core.state()
    core.state_schema().check(saved)
    assert not any(part.startswith("_") for name in saved for part in name.split("."))
    # the noise blocks are not saved: a block stream is its generator's state at the block and a count
    assert all(not isinstance(v, np.ndarray) or v.size <= 4 for v in saved.values())
    fresh = Plant(params)
    fresh.load_state(saved)
    fresh.outputs.update(core.outputs)  # the outputs are the slave's to save
    mine, theirs = [], []
    for k in range(1234, 3234):
        core.step(DT, k % 250 < 3), fresh.step(DT, k % 250 < 3)
        mine.append(list(core.outputs.values())), theirs.append(list(fresh.outputs.values()))
    assert np.array_equal(np.array(mine, float), np.array(theirs, float))
    assert np.ptp(np.array(mine, float)[:, 0]) > 1.0


def test_serialized_states_replay_bit_identically():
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
def test_every_shipped_scenario_saves_and_restores(scenario):
    pair = Pair(scenario)
    pair.run(1500)
    saved = [serialized(pair.plant), serialized(pair.estimator)]
    expected = pair.run(100)
    fresh = Pair(scenario)
    assert [restore(fresh.plant, saved[0]), restore(fresh.estimator, saved[1])] == ["", ""]
    fresh.t = pair.t - 100 * DT
    assert np.array_equal(fresh.run(100), expected)


def test_the_fmi3_twin_saves_and_restores_with_the_same_hooks():
    from plant_fmu.heartlander_plant_fmi3 import HeartLanderPlant as Plant3

    def started(name: str) -> Plant3:
        slave = Plant3(instance_name=name)
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        return slave

    def rows(slave: Plant3, first: int, steps: int) -> np.ndarray:
        out = []
        for k in range(first, first + steps):
            assert slave.do_step(k * DT, DT)
            out.append(list(slave.outputs.values()))
        return np.array(out, dtype=float)

    saved, fresh = started("saved"), started("fresh")
    rows(saved, 0, 100)
    data = Plant3._fmu_state_to_bytes(saved._get_fmu_state())
    assert restore(fresh, data) == "" and fresh.plant is not saved.plant
    assert np.array_equal(rows(fresh, 100, 300), rows(saved, 100, 300))


def test_a_state_taken_before_initialization_restores_before_initialization():
    slave = plant_slave({"respiration.frequency": math.nan})  # any value of its type, until exitInitializationMode
    data = serialized(slave)
    running = plant_slave()
    running.exit_initialization_mode()
    plant_run(running, 10)
    assert restore(running, data) == ""
    assert running.plant is None and running.phase is Phase.INITIALIZATION
    assert math.isnan(running.params.respiration_frequency)
    running.exit_initialization_mode()  # refused now, naming the parameter, as it would have been
    assert "respiration.frequency" in running.failure
    assert not running.do_step(0.0, DT)


def test_the_header_names_the_fmu_its_build_the_schema_and_the_payload_checksum():
    slave = plant_slave()
    slave.exit_initialization_mode()
    plant_run(slave, 10)
    HeartLanderPlant._guid = "guid-of-this-build"
    try:
        data = serialized(slave)
    finally:
        HeartLanderPlant._guid = ""
    line, _, payload = data[len(fmt.MAGIC):].partition(b"\n")
    header = json.loads(line)
    assert header["format"] == 3 and header["fmu"] == "HeartLanderPlant" and header["guid"] == "guid-of-this-build"
    assert (header["schema"], header["version"]) == ("HeartLanderPlant", slave.plant.state_schema().version)
    assert header["sha256"] == hashlib.sha256(payload).hexdigest()
    assert header["body_bytes"] + header["array_bytes"] == len(payload)
    body = json.loads(payload[:header["body_bytes"]])
    names = set(body["values"]) | {entry[0] for entry in body["arrays"]}
    assert {"parameter.respiration.frequency", "input.step_command", "output.truth.E.x", "start_time",
            "plant.respiration.fraction", "plant.tracker.noise.rng"} <= names
    assert not any(part.startswith("_") for name in names for part in name.split("."))  # no private names
    assert len(data) < 20_000


@pytest.mark.parametrize("name", ["format2_plant_instantiated.state", "format2_plant_stepping.state.gz"])
def test_a_format_2_state_is_refused_with_a_clear_message_and_the_instance_is_unchanged(name):
    data = (DATA / name).read_bytes()
    data = gzip.decompress(data) if name.endswith(".gz") else data
    assert data.startswith(b"HeartLander FMU state 2\n")
    slave, twin = plant_slave(), plant_slave()
    for s in (slave, twin):
        s.exit_initialization_mode()
        plant_run(s, 20)
    assert restore(slave, data) == ("state refused: a state of format 2, written by an older build; "
                                    "this FMU reads format 3")
    assert np.array_equal(plant_run(slave, 50, 20), plant_run(twin, 50, 20))


def test_a_format_2_estimator_state_is_refused():
    data = (DATA / "format2_estimator_stepping.state").read_bytes()
    state = HeartLanderEstimator._fmu_state_from_bytes(data)
    assert state == {"refused": "state refused: a state of format 2, written by an older build; "
                                "this FMU reads format 3"}


def test_restoring_loads_no_module_even_one_the_data_names():
    slave = plant_slave()
    slave.exit_initialization_mode()
    genuine = serialized(slave)
    HeartLanderPlant._fmu_state_from_bytes(genuine)  # numpy's own lazy imports, once
    named = mutated(genuine, {"plant.tracker.noise.rng": {"bit_generator": "antigravity", "state": {}},
                              "antigravity": "antigravity.fly"})
    before = set(sys.modules)
    assert HeartLanderPlant._fmu_state_from_bytes(genuine)["refused"] == ""
    assert "unknown ['antigravity']" in HeartLanderPlant._fmu_state_from_bytes(named)["refused"]
    assert set(sys.modules) == before and "antigravity" not in sys.modules


# --- refused states: the instance stays as it was --------------------------------------------

def mutated(data: bytes, changes: dict, drop: tuple[str, ...] = (), fmu: str = "HeartLanderPlant",
            guid: str = "") -> bytes:
    """The state with some values changed, added or dropped, written by the project's own encoder
    with a valid checksum (what an attacker can write)."""
    decoded = fmt.read(data, fmu, "")
    values = {name: value for name, value in decoded.values.items() if name not in drop}
    values.update(changes)
    return fmt.encode(fmt.StateSchema(decoded.schema, decoded.version, ()), values, fmu, guid)


def bad_states(data: bytes, other: bytes, before: bytes) -> dict[str, tuple[bytes, str]]:
    """Each bad state and a part of its refusal."""
    rng = random.Random(7)
    flips = {}
    for _ in range(24):
        position = rng.randrange(len(data))
        flipped = bytearray(data)
        flipped[position] ^= 1 << rng.randrange(8)
        flips[f"bit {position}"] = (bytes(flipped), "")
    values = fmt.read(data, "HeartLanderPlant", "").values
    rng_value = values["plant.tracker.noise.rng"]
    return {
        "empty": (b"", "no header"),
        "random": (bytes(rng.randrange(256) for _ in range(5000)), "no header"),
        "truncated header": (data[:40], "header"),
        "truncated payload": (data[:len(data) // 2], "truncated"),
        "padded": (data + b"\0", "truncated or padded"),
        "another FMU": (other, "not of HeartLanderPlant"),
        "format 1 (pickle)": (b"HeartLander FMU state 1\n" + pickle.dumps({"class": "HeartLanderPlant"}),
                              "format 1, written by an older build"),
        "format 4": (data.replace(b"state 3\n", b"state 4\n", 1), "format '4'; this FMU reads format 3"),
        "another build": (mutated(data, {}, guid="another-guid"), "another build"),
        "another schema version": (data.replace(b'"version":1', b'"version":7', 1), "version 7"),
        "a missing field": (mutated(data, {}, drop=("plant.cardiac.fraction",)), "missing ['plant.cardiac.fraction']"),
        "an unknown field": (mutated(data, {"plant._cache": 1.0}), "unknown ['plant._cache']"),
        # the hang: a NaN rate made the cycle clock loop for ever
        "a NaN rate": (mutated(data, {"plant.respiration.frequency": math.nan}), "'plant.respiration.frequency': must be finite"),
        "an infinite rate": (mutated(data, {"plant.cardiac.frequency": math.inf}), "'plant.cardiac.frequency': must be finite"),
        "a zero rate": (mutated(data, {"plant.respiration.frequency": 0.0}), "'plant.respiration.frequency': must be >="),
        "a rate beyond what the parameters allow": (mutated(data, {"plant.cardiac.locked_frequency": 1e3}), "must be <="),
        "a phase beyond a cycle": (mutated(data, {"plant.cardiac.fraction": 1.5}), "'plant.cardiac.fraction': must be <= 1.0"),
        "a str for a float input": (mutated(data, {"input.step_command": "yes"}), "'input.step_command': must be a bool"),
        "a list for a float parameter": (mutated(data, {"parameter.respiration.amplitude": [4.0]}),
                                         "'parameter.respiration.amplitude': must be a float"),
        "a float for an int parameter": (mutated(data, {"parameter.seed": 1.0}), "'parameter.seed': must be an int"),
        "a parameter out of its range": (mutated(data, {"parameter.respiration.ie_ratio": 100.0}),
                                         "'parameter.respiration.ie_ratio': must be <= 10.0"),
        "parameters that do not validate": (mutated(data, {"parameter.tracker.noise_dof": 1.5}), "tracker.noise_dof"),
        "a non-finite output": (mutated(data, {"output.truth.E.x": math.nan}), "'output.truth.E.x': must be finite"),
        "an output of the wrong type": (mutated(data, {"output.truth.step_count": "3"}), "'output.truth.step_count': must be an int"),
        # a get of an int beyond an FMI Integer raises in pythonfmu, into the host
        "an Integer output beyond int32": (mutated(data, {"output.truth.step_count": 2**40}), "must be <= 2147483647"),
        "a step count beyond int32": (mutated(data, {"plant.robot.step_count": 2**40}), "'plant.robot.step_count'"),
        "an Integer parameter beyond int32": (mutated(before, {"parameter.seed": 2**40}), "'parameter.seed': must be <="),
        "an enumeration output off its items": (mutated(data, {"output.truth.gait_phase": 9}), "'output.truth.gait_phase': must be one of"),
        "an array of the wrong shape": (mutated(data, {"plant.robot.location": np.zeros(4)}), "must have shape (3,)"),
        "an array of the wrong dtype": (mutated(data, {"plant.robot.location": np.zeros(3, dtype=np.int64)}), "dtype f8"),
        "a front foot off the heart": (mutated(data, {"plant.robot.location": np.zeros(3)}),
                                       "'plant.robot.location': [0.0, 0.0, 0.0] is not on the heart's surface"),
        "a gait phase that is none": (mutated(data, {"plant.robot.phase": 7}), "'plant.robot.phase': must be one of"),
        "a bit generator that is not PCG64": (mutated(data, {"plant.tracker.noise.rng": {**rng_value, "bit_generator": "MT19937"}}),
                                              "'plant.tracker.noise.rng': must be a PCG64"),
        "a bit generator state out of range": (
            mutated(data, {"plant.tracker.noise.rng": {**rng_value, "state": {"state": -1, "inc": 1}}}), "in [0, 2**128)"),
        "a count beyond the noise block": (mutated(data, {"plant.tracker.noise.drawn": 5000}), "must be <= 1024"),
        "a core before initialization": (mutated(before, {"core": True}), "'core': a core in a state that is not initialized"),
        "no core after initialization": (
            mutated(data, {"core": False}, drop=tuple(n for n in values if n.startswith("plant."))), "without its core"),
        "a start time beyond the bound": (mutated(data, {"start_time": 1e300}), "'start_time': must be <="),
        "an int for a float": (mutated(data, {"plant.time": 10**4000}), "'plant.time': must be a float"),
        **flips,
    }


def test_damaged_foreign_and_crafted_states_are_refused_and_the_instance_is_unchanged():
    slave, twin = plant_slave(), plant_slave()
    before = serialized(plant_slave())
    for s in (slave, twin):
        s.exit_initialization_mode()
        plant_run(s, 100)
    HeartLanderPlant._guid = "this-build"
    try:
        other = serialized(HeartLanderEstimator(instance_name="estimator"))
        cases = bad_states(mutated(serialized(slave), {}, guid="this-build"), other, before)
        messages = []
        slave.log_queue.clear()
        for name, (data, reason) in cases.items():
            refusal = restore(slave, data)
            assert refusal.startswith("state refused: ") and reason in refusal, (name, refusal)
            messages.append(slave.log_queue[-1].msg)
    finally:
        HeartLanderPlant._guid = ""
    assert all("not restored" in m and "the instance is unchanged" in m for m in messages)
    assert np.array_equal(plant_run(slave, 200, 100), plant_run(twin, 200, 100))


def test_an_in_memory_state_is_checked_as_a_serialized_one_is():
    slave, twin = plant_slave(), plant_slave()
    for s in (slave, twin):
        s.exit_initialization_mode()
        plant_run(s, 30)
    state = slave._get_fmu_state()
    state["values"]["plant.respiration.frequency"] = math.nan
    slave._set_fmu_state(state)
    assert "'plant.respiration.frequency': must be finite" in state["refused"]
    assert np.array_equal(plant_run(slave, 50, 30), plant_run(twin, 50, 30))


class Raises(float):
    """A float whose comparisons and conversion raise the given BaseException."""
    error: type[BaseException] = SystemExit

    def __float__(self):
        raise self.error("raised while converting")

    def __ge__(self, other):
        raise self.error("raised while comparing")

    __le__ = __ge__


def test_no_exception_leaves_a_state_hook_even_a_base_exception():
    slave, twin = plant_slave(), plant_slave()
    for s in (slave, twin):
        s.exit_initialization_mode()
        plant_run(s, 20)
    for error in (SystemExit, KeyboardInterrupt, GeneratorExit, MemoryError):
        raising = type("Raising", (Raises,), {"error": error})(1.0)
        state = slave._get_fmu_state()
        state["values"]["start_time"] = raising
        slave._set_fmu_state(state)
        assert error.__name__ in state["refused"]
        assert HeartLanderPlant._fmu_state_from_bytes(raising)["refused"].startswith("state refused")
        state = slave._get_fmu_state()
        state["values"]["plant.time"] = raising
        assert HeartLanderPlant._fmu_state_to_bytes(state) == b""

        def raise_it(error=error):
            raise error("raised while saving")
        slave.plant.state = raise_it
        assert error.__name__ in slave._get_fmu_state()["refused"]
        del slave.plant.state
    assert np.array_equal(plant_run(slave, 50, 20), plant_run(twin, 50, 20))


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


# A state holding a value with no serialized form cannot be serialized. In one process that had
# made and freed many instances of both FMUs (the test suite), asking its size crashed the host;
# the child does the same, then asks for the bytes with a guessed buffer anyway.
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
    # the slave runs in this interpreter: make its core's state hold an object
    cores = [o.plant for o in gc.get_objects() if type(o).__name__ == "HeartLanderPlant" and o.instance_name == "plant"]
    cores[0].state = lambda: {"time": object()}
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
    del cores[0].state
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
