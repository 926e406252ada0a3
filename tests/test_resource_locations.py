"""The shim's fmi2Instantiate takes any file URI of the resources folder and refuses what is not
one, or a NULL, with a logged error and a NULL instance (docs/bad-input.md).

Each host runs in a child process, so that a crash is a failed test, not a lost session:
tests/native_host.c (a bare C host, no Python of its own) and fmpy. The FMU is unzipped into a
folder whose name holds a non-ASCII letter, a space, '%20', '#', '?' and '%'.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

import fmpy
import pytest
import shim_builds

from fmu_common.shim import has_shim

STRANGE = "x_ü %20#?%"  # every character a resource URI has to carry


@pytest.fixture(scope="module")
def native_host(tmp_path_factory) -> Path:
    return shim_builds.native_host(tmp_path_factory.mktemp("native"))


@pytest.fixture(scope="module")
def unzipped(plant_fmu, tmp_path_factory) -> Path:
    if not has_shim(plant_fmu):
        pytest.skip("the FMUs were built without the shim (no C compiler)")
    folder = tmp_path_factory.mktemp("locations") / STRANGE / "plant"
    return Path(fmpy.extract(str(plant_fmu), unzipdir=str(folder)))


def run_host(native_host: Path, folder: Path, case: str, location: str = "",
             env: dict[str, str] | None = None) -> tuple[int, dict[str, str], list[str]]:
    """(exit code, {key: value}, logged lines) of native_host in a bare environment."""
    description = fmpy.read_model_description(str(folder))
    vr = {v.name: v.valueReference for v in description.modelVariables}["tracker.x"]
    done = subprocess.run([str(native_host), str(folder), description.coSimulation.modelIdentifier,
                           description.guid, case, str(vr), location],
                          env={"PATH": "/usr/bin:/bin", **(env or {})}, capture_output=True, text=True,
                          timeout=600)
    values, log = {}, []
    for line in done.stdout.splitlines():
        if line.startswith("log="):
            log.append(line[4:])
            continue
        for part in line.split(" "):
            key, _, value = part.partition("=")
            values[key] = value
    return done.returncode, values, log


def locations(folder: Path) -> dict[str, str]:
    """The same resources folder as hosts write its URI."""
    path = str(folder / "resources")
    return {"file:///, percent-encoded (fmpy)": (folder / "resources").as_uri(),
            "file:/, percent-encoded": "file:" + quote(path),
            "file://localhost/": "file://localhost" + quote(path),
            "file:// upper-case hex": "file://" + quote(path).replace("%c3%bc", "%C3%BC"),
            "file:///, nothing encoded": "file://" + path,
            "FILE: scheme in capitals": "FILE://" + quote(path)}


def test_every_form_of_a_file_uri_runs_the_same(native_host, unzipped):
    results = {}
    for form, uri in locations(unzipped).items():
        code, values, log = run_host(native_host, unzipped, "location", uri)
        assert code == 0, (form, uri, log)
        assert values.get("instantiated") == "1", (form, uri, log)
        assert values.get("step_failures") == "0" and values.get("done") == "1", (form, values, log)
        results[form] = values["value"]
    assert len(set(results.values())) == 1, results


@pytest.mark.parametrize("case, message", [
    ("location", "the resource location is NULL"),
    ("empty_location", "the resource location is empty"),
    ("http_location", "is not a file URI"),
    ("relative_location", "has no absolute path"),
    ("remote_location", 'names the host "elsewhere", not this machine'),
    ("missing_folder", "names no folder"),
    ("name", "instanceName is NULL"),
    ("guid", "fmuGUID is NULL"),
])
def test_a_bad_argument_is_a_logged_error_and_a_null_instance(native_host, unzipped, case, message):
    code, values, log = run_host(native_host, unzipped, "nulls")
    assert code == 0, log
    assert values.get(f"null_{case}") == "1", values
    assert any(message in line and line.startswith("3:fmi2Instantiate: refused:") for line in log), log


def test_a_host_without_memory_callbacks_gets_an_instance(native_host, unzipped):
    code, values, log = run_host(native_host, unzipped, "nulls")
    assert code == 0 and values["instance_without_allocator"] == "1", log


def test_no_callbacks_or_no_logger_is_refused_on_stderr_and_the_host_goes_on(native_host, unzipped):
    description = fmpy.read_model_description(str(unzipped))
    done = subprocess.run([str(native_host), str(unzipped), description.coSimulation.modelIdentifier,
                           description.guid, "nulls", "0"], env={"PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "null_callbacks=1" in done.stdout and "null_logger=1" in done.stdout, done.stdout
    assert "fmi2Instantiate: refused: the callback functions are NULL" in done.stderr
    assert "fmi2Instantiate: refused: the callback functions' logger is NULL" in done.stderr
    assert "instantiated=1" in done.stdout and "done=1" in done.stdout  # a good instance afterwards


def test_debug_logging_with_null_categories_is_an_error_and_the_instance_goes_on(native_host, unzipped):
    code, values, log = run_host(native_host, unzipped, "nulls")
    assert code == 0
    assert values["debug_logging_null_categories"] == "3"  # fmi2Error
    assert any("fmi2SetDebugLogging: refused: categories is NULL with nCategories = 5" in line for line in log)
    assert values["step_failures"] == "0" and values["done"] == "1"


def test_a_pythonpath_longer_than_16k_characters_is_restored_exactly(native_host, unzipped):
    long_path = ":".join(f"/nonexistent/folder-{i:05d}" for i in range(1500))
    assert len(long_path) > 2 * 16_384
    code, values, log = run_host(native_host, unzipped, "run", env={"PYTHONPATH": long_path})
    assert code == 0 and values["instantiated"] == "1", log
    assert values["pythonpath_kept"] == "1" and int(values["pythonpath_length"]) == len(long_path), values
    code, values, _ = run_host(native_host, unzipped, "run")
    assert values["pythonpath_kept"] == "1" and values["pythonpath_length"] == "0"  # unset stays unset


FMPY_CHILD = """
import ctypes, json, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \\
    fmi2CallbackFreeMemoryTYPE, calloc, free
folder = sys.argv[1]
description = read_model_description(folder)
slave = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                  modelIdentifier=description.coSimulation.modelIdentifier, instanceName="fmpy")
logged = []
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: logged.append(message.decode()))
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
guid = description.guid.encode()
out = {}
for name, location in [("null", None), ("empty", b""), ("http", b"http://example.org/r"),
                       ("file_no_path", b"file://"), ("percent_nul", b"file:///tmp/a%00b")]:
    out[name] = slave.fmi2Instantiate(b"fmpy", 1, guid, location, ctypes.byref(callbacks), 0, 0) is None
out["null_name"] = slave.fmi2Instantiate(None, 1, guid, sys.argv[2].encode(), ctypes.byref(callbacks), 0, 0) is None
slave.instantiate()  # fmpy's own URI of the folder
slave.setupExperiment(startTime=0.0); slave.enterInitializationMode(); slave.exitInitializationMode()
for k in range(10):
    slave.doStep(k * 0.01, 0.01)
out["value"] = slave.getReal([0])[0]
slave.terminate(); slave.freeInstance()
out["logged"] = logged
print(json.dumps(out))
"""


def test_fmpy_hosts_the_fmu_from_a_strange_folder_and_survives_bad_locations(unzipped):
    done = subprocess.run([sys.executable, "-c", FMPY_CHILD, str(unzipped), (unzipped / "resources").as_uri()],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for name in ("null", "empty", "http", "file_no_path", "percent_nul", "null_name"):
        assert out[name] is True, (name, out)
    assert sum("fmi2Instantiate: refused:" in line for line in out["logged"]) == 6, out["logged"]


def test_fmpy_simulate_and_heartlander_run_with_a_non_ascii_tmpdir(plant_fmu, fmu_dir, tmp_path):
    tmpdir = tmp_path / STRANGE
    tmpdir.mkdir()
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    result = tmp_path / "plant.csv"
    done = subprocess.run([str(Path(sys.executable).parent / "fmpy"), "simulate", str(plant_fmu), "--stop-time",
                           "0.05", "--output-file", str(result)], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert len(result.read_text().splitlines()) == 1 + 6  # a header, t = 0 ... 0.05
    done = subprocess.run([str(Path(sys.executable).parent / "heartlander"), "run", "stationary", "--fmus", str(fmu_dir),
                           "--out", str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "out" / "stationary.csv").exists()
