"""The FMU binary shim (fmu_common/shim) in native hosts with no environment prepared.

Native hosts run in child processes whose environment holds only PATH (no LD_PRELOAD,
PYTHONPATH or PYTHONHOME), once with the system's folders and once with a folder first on
PATH that holds another python3. The Ecos command line also gets the tbb wheel's folder on
LD_LIBRARY_PATH when the wheel has one: libtbb.so.12 is a library of `ecos` itself, not of
our FMUs. Hosts and tolerances:

* the Ecos command line (ecospy's `binaries/ecos`): both FMUs alone against fmpy's
  simulate_fmu, and HeartLander.ssp against our master, to its CSV's 6 decimals (5e-7);
  in the SSP the estimator's t = 0 row is left out, as in tests/test_hosts.py.
* fmusim (HEARTLANDER_FMUSIM=path, skipped without): both FMUs against simulate_fmu, to its
  CSV's 16 significant digits (it writes %.16g: relative 1e-15).
* tests/native_host.c, compiled here: a bare FMI host for the missing interpreter, the life
  cycle and the FMI state calls.
"""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import shim_builds
from hidden_python import machine_pythons_with_numpy

from fmu_common.host_env import libtbb_dir
from fmu_common.shim import HEADERS, compiler, has_shim
from orchestration.cosim import host_common, native_hosts
from orchestration.cosim.ssp import variant_copy, write_ssp
from orchestration.runs.scenarios import load
from orchestration.runs.simulation import simulate

FMUSIM = os.environ.get("HEARTLANDER_FMUSIM")
CSV_DECIMALS = 5e-7
SYSTEM_PATH = "/usr/local/bin:/usr/bin:/bin"
PERIODS = {"truth.resp_phase": 2.0, "resp_phase": 2.0, "truth.cardiac_phase": 1.0, "cardiac_phase": 1.0}


@pytest.fixture(scope="module")
def fmus(fmu_dir) -> Path:
    if not has_shim(fmu_dir / "HeartLanderPlant.fmu"):
        pytest.skip("the FMUs were built without the shim (no C compiler)")
    return fmu_dir


@pytest.fixture(scope="module", params=["system PATH", "another python3 first on PATH"])
def bare_path(request, tmp_path_factory) -> str:
    if request.param == "system PATH":
        return SYSTEM_PATH
    folder = tmp_path_factory.mktemp("other-python")
    other = Path("/usr/bin/python3")
    if other.exists() and other.resolve() != Path(sys.executable).resolve():
        (folder / "python3").symlink_to(other)
    else:  # a python3 that is not ours
        (folder / "python3").write_text("#!/bin/sh\nexit 1\n")
        (folder / "python3").chmod(0o755)
    return f"{folder}:{SYSTEM_PATH}"


def bare_env(path: str) -> dict[str, str]:
    return {"PATH": path}


def ecos(tmp: Path) -> tuple[Path, dict[str, str]]:
    """A runnable copy of the ecos command line and the library path it needs for itself."""
    executable = tmp / "ecos"
    shutil.copy(native_hosts.ecos_executable(), executable)
    executable.chmod(0o755)
    tbb = libtbb_dir()
    return executable, ({"LD_LIBRARY_PATH": str(tbb)} if tbb else {})


def run_ecos(path: Path, stop: float, step: float, env: dict[str, str], tmp: Path,
             *extra: str) -> subprocess.CompletedProcess:
    executable, own = ecos(tmp)
    command = [str(executable), "simulate", "--path", str(path), "--stopTime", repr(stop + step / 2),
               "--stepSize", repr(step), *extra]
    return subprocess.run(command, cwd=tmp, env={**env, **own}, capture_output=True, text=True, timeout=600)


def read_ecos_single(csv_file: Path) -> dict[str, np.ndarray]:
    with csv_file.open() as lines:
        header = [h.strip().rsplit("[", 1)[0].split("::", 1)[-1] for h in lines.readline().split(",")]
    table = np.loadtxt(csv_file, delimiter=",", skiprows=1, ndmin=2)
    return {name: table[:, i] for i, name in enumerate(header)}


def fmpy_run(fmu: Path, stop: float, step: float) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=step, validate=False)


# --- the Ecos command line ---------------------------------------------------------------------

@pytest.mark.parametrize("name", ["HeartLanderPlant", "HeartLanderEstimator"])
def test_ecos_runs_each_fmu_without_preparation_as_fmpy_does(fmus, bare_path, name, tmp_path):
    done = run_ecos(fmus / f"{name}.fmu", 2.0, 0.01, bare_env(bare_path), tmp_path)
    assert done.returncode == 0, done.stderr[-2000:] + done.stdout[-2000:]
    record = read_ecos_single(tmp_path / f"{name}.csv")
    reference = fmpy_run(fmus / f"{name}.fmu", 2.0, 0.01)
    assert len(record["time"]) == len(reference) == 201
    compared = 0
    for column in reference.dtype.names[1:]:
        if column in record:
            difference = np.abs(record[column] - reference[column].astype(float))
            if column in PERIODS:
                difference = np.minimum(difference, np.abs(difference - PERIODS[column]))
            assert difference.max() <= CSV_DECIMALS + 1e-9, column
            compared += 1
    assert compared >= 20
    if name == "HeartLanderPlant":  # the run moves: not a trivial agreement
        assert np.ptp(record["tracker.x"]) > 1.0


def test_ecos_runs_the_ssp_without_preparation_as_the_master(fmus, bare_path, tmp_path):
    stop, step = 5.0, 0.01
    ssp = write_ssp(fmus, tmp_path / "shipped" / "HeartLander.ssp")
    variant = variant_copy(ssp, "stepping", "ecos", tmp_path)  # the set bound as Ecos applies one
    done = run_ecos(variant, stop, step, bare_env(bare_path), tmp_path, "--parameterSet", "stepping")
    assert done.returncode == 0, done.stderr[-2000:] + done.stdout[-2000:]
    record = native_hosts._read_ecos_csv(tmp_path / "HeartLander.csv", ssp, step)
    scenario = load("stepping")
    master = simulate(fmus / "HeartLanderPlant.fmu", fmus / "HeartLanderEstimator.fmu", stop, step,
                      scenario.start_values("plant"), scenario.start_values("estimator"))
    assert master.error is None
    n = int(round(stop / step))
    assert len(record["time"]) == n + 1
    assert {name for _, name, _ in host_common.outputs(ssp, enumerations=False)} <= set(record)  # Ecos reads no Enumeration
    for _, name, _ in host_common.outputs(ssp, enumerations=False):
        difference = np.abs(record[name][1:] - master[name][1:n + 1])
        if name in PERIODS:
            difference = np.minimum(difference, np.abs(difference - PERIODS[name]))
        assert difference.max() <= CSV_DECIMALS + 1e-9, name
    assert np.ptp(record["E.x"][1:]) > 1.0


# --- fmusim ------------------------------------------------------------------------------------

def read_fmusim(csv_file: Path) -> dict[str, np.ndarray]:
    with csv_file.open() as lines:
        rows = list(csv.reader(lines))
    names = [n.strip().strip('"') for n in rows[0]]
    table = np.array([[float(x) for x in row] for row in rows[1:]])
    return {name: table[:, i] for i, name in enumerate(names)}


@pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path")
@pytest.mark.parametrize("name", ["HeartLanderPlant", "HeartLanderEstimator"])
def test_fmusim_runs_each_fmu_without_preparation_to_the_last_bit(fmus, bare_path, name, tmp_path):
    out = tmp_path / "out.csv"
    done = subprocess.run([FMUSIM, "--interface-type", "cs", "--stop-time", "2", "--output-interval", "0.01",
                           "--output-file", str(out), str(fmus / f"{name}.fmu")],
                          env=bare_env(bare_path), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr + done.stdout
    record = read_fmusim(out)
    reference = fmpy_run(fmus / f"{name}.fmu", 2.0, 0.01)
    for column in reference.dtype.names[1:]:
        assert np.allclose(record[column], reference[column].astype(float), rtol=1e-15, atol=1e-300), column


# --- a missing interpreter ---------------------------------------------------------------------

def broken_copy(fmu: Path, key: str, tmp: Path) -> Path:
    """A copy of the FMU whose resources/python-env.txt points `key` at a missing path."""
    copy = tmp / fmu.name
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "resources/python-env.txt":
                lines = [f"{key}=/nonexistent/{key}" if line.startswith(f"{key}=") else line
                         for line in data.decode().splitlines()]
                data = ("\n".join(lines) + "\n").encode()
            target.writestr(info, data)
    return copy


@pytest.fixture(scope="module")
def native_host(tmp_path_factory) -> Path:
    return shim_builds.native_host(tmp_path_factory.mktemp("native"))


def run_native(native_host: Path, fmu: Path, case: str, real: str, tmp: Path, path: str = SYSTEM_PATH,
               env: dict[str, str] | None = None):
    """native_host on the unzipped FMU in a bare environment (or `env`): (exit code, {key: value}, log lines)."""
    folder = Path(fmpy.extract(str(fmu), unzipdir=str(tmp / ("unzipped-" + fmu.stem))))
    description = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}[real]
    done = subprocess.run([str(native_host), str(folder), description.coSimulation.modelIdentifier, description.guid,
                           case, str(vr)], env=env or bare_env(path), capture_output=True, text=True, timeout=600)
    values, log = {}, []
    for line in done.stdout.splitlines():
        for part in line.split(" ") if not line.startswith("log=") else []:
            key, _, value = part.partition("=")
            values[key] = value
        if line.startswith("log="):
            log.append(line[4:])
    return done.returncode, values, log


@pytest.fixture
def no_search(tmp_path) -> dict[str, str]:
    """A bare environment in which the shim's search finds no other Python: pyenv's folder empty,
    and none with numpy in /usr/local or /usr (else the test skips)."""
    if machine_pythons_with_numpy():
        pytest.skip(f"{machine_pythons_with_numpy()} would serve a broken FMU")
    (tmp_path / "no-pyenv").mkdir()
    return {"PATH": SYSTEM_PATH, "PYENV_ROOT": str(tmp_path / "no-pyenv")}


@pytest.mark.parametrize("key, named", [("libpython", "/nonexistent/libpython not found"),
                                        ("stdlib", "no standard library at /nonexistent/stdlib"),
                                        ("path", "no numpy in /nonexistent/path")])
def test_a_missing_interpreter_fails_instantiate_with_a_message_naming_it(fmus, native_host, key, named, tmp_path,
                                                                          no_search):
    broken = broken_copy(fmus / "HeartLanderPlant.fmu", key, tmp_path)
    code, values, log = run_native(native_host, broken, "run", "truth.E.x", tmp_path, env=no_search)
    assert code == 0 and values["instantiated"] == "0"
    assert any(line.startswith("3:fmi2Instantiate: ") and named in line and "heartlander host-env" in line
               for line in log), log


def test_a_missing_interpreter_is_replaced_by_one_found_on_the_machine(fmus, native_host, tmp_path):
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv"))
    minor = f"{sys.version_info[0]}.{sys.version_info[1]}"
    found = [p for p in sorted(pyenv.glob(f"versions/{minor}.*")) if (p / "lib" / f"libpython{minor}.so.1.0").exists()
             and (p / "lib" / f"python{minor}" / "site-packages" / "numpy").is_dir()] + machine_pythons_with_numpy()
    if not found:
        pytest.skip(f"no Python {minor} with numpy in pyenv, /usr/local or /usr")
    broken = broken_copy(fmus / "HeartLanderPlant.fmu", "libpython", tmp_path)
    code, values, log = run_native(native_host, broken, "run", "truth.E.x", tmp_path)
    assert code == 0 and values["instantiated"] == "1", log


def test_a_missing_interpreter_in_the_ecos_command_line_is_logged_without_a_crash(fmus, tmp_path, no_search):
    broken = broken_copy(fmus / "HeartLanderPlant.fmu", "libpython", tmp_path)
    done = run_ecos(broken, 0.1, 0.01, no_search, tmp_path, "--logLevel", "debug")
    assert 0 <= done.returncode < 128, done.returncode
    assert "/nonexistent/libpython not found" in done.stdout + done.stderr


@pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path")
def test_a_missing_interpreter_in_fmusim_is_logged_without_a_crash(fmus, tmp_path, no_search):
    broken = broken_copy(fmus / "HeartLanderPlant.fmu", "libpython", tmp_path)
    done = subprocess.run([FMUSIM, "--interface-type", "cs", "--stop-time", "0.1", "--output-interval", "0.01",
                           "--output-file", str(tmp_path / "out.csv"), str(broken)],
                          env=no_search, capture_output=True, text=True, timeout=600)
    assert 0 < done.returncode < 128
    assert "/nonexistent/libpython" in done.stdout + done.stderr


# --- the native host: running, the life cycle, the state calls ---------------------------------

def test_a_native_host_runs_the_fmu_as_fmpy_does(fmus, native_host, bare_path, tmp_path):
    code, values, log = run_native(native_host, fmus / "HeartLanderPlant.fmu", "run", "tracker.x", tmp_path, bare_path)
    assert code == 0 and values["instantiated"] == "1" and values["done"] == "1", log
    assert values["step_failures"] == "0"
    reference = fmpy_run(fmus / "HeartLanderPlant.fmu", 1.0, 0.01)
    # fmpy steps by differences of its output times, this host by 0.01: the last bits differ
    assert float(values["value"]) == pytest.approx(reference["tracker.x"][-1], rel=1e-12)
    assert float(values["value"]) != 0.0


@pytest.mark.parametrize("name, fixed", [("HeartLanderPlant", "respiration.frequency"),
                                         ("HeartLanderEstimator", "process.position")])
def test_the_life_cycle_refuses_what_fmi_forbids_and_the_instance_goes_on(fmus, native_host, tmp_path, name, fixed):
    code, values, log = run_native(native_host, fmus / f"{name}.fmu", "lifecycle", fixed, tmp_path)
    assert code == 0 and values["done"] == "1"
    assert values["step_before_init"] == "3"  # fmi2Error
    assert values["set_fixed_in_init"] == "0" and values["set_fixed_after_init"] == "3"
    assert any("fmi2DoStep: refused" in line and "instantiated" in line for line in log), log
    assert any(fixed in line and "fixed parameter" in line for line in log), log
    assert values["step_failures"] == "0"


@pytest.mark.slow
def test_the_state_calls_follow_fmi_in_a_native_host(fmus, native_host, tmp_path):
    code, values, log = run_native(native_host, fmus / "HeartLanderPlant.fmu", "states", "truth.E.x", tmp_path)
    assert code == 0 and values["done"] == "1", log
    assert values["get"] == "0" and values["free"] == "0" and values["null_after_free"] == "1"
    assert values["free_again"] == "0"  # a NULL state is ignored
    assert values["free_copy"] == "3" and values["set_freed"] == "3"  # a freed state is refused, no crash
    assert values["get_into_existing_failures"] == "0"
    # 300 plant states of ~0.4 MB each would take 100 MB or more if leaked; reused, memory stays flat
    assert int(values["rss_growth_kb"]) < 20_000, values["rss_growth_kb"]
    assert values["set_kept"] == "0" and values["step_failures"] == "0"


@pytest.mark.parametrize("name", ["HeartLanderPlant", "HeartLanderEstimator"])
def test_a_step_must_start_where_the_last_one_ended(fmus, native_host, tmp_path, name):
    code, values, log = run_native(native_host, fmus / f"{name}.fmu", "time", "tracker.x" if name == "HeartLanderEstimator"
                                   else "truth.E.x", tmp_path)
    assert code == 0 and values["done"] == "1", log
    assert values["nan"] == values["inf"] == "3" and values["first"] == "0"  # fmi2Error, then OK
    assert values["back"] == values["ahead"] == "3" and values["rounded"] == "0"
    assert values["set"] == "0" and values["after_set_at_old_end"] == "3"  # the restored time counts
    assert sum("currentCommunicationPoint" in line for line in log) == 5, log
    assert any("nan is not finite" in line for line in log) and any("0 is not 0.01, where the last step ended" in line for line in log)
    assert values["step_failures"] == "0"  # from the restored time 0 the run goes on


def test_a_step_below_the_minimum_is_refused_and_the_minimum_is_taken_in_a_native_host(fmus, native_host, tmp_path):
    # the message is the slave's (tests/test_bad_input_hosts.py reads it): this host turns logging off
    code, values, log = run_native(native_host, fmus / "HeartLanderEstimator.fmu", "tiny", "tracker.x", tmp_path)
    assert code == 0 and values["done"] == "1", log
    assert values["subnormal"] == "2" and values["minimum"] == "0" and values["set"] == "0"  # Discard, OK
    assert values["step_failures"] == "0"


def test_calls_on_a_freed_instance_are_refused(fmus, native_host, tmp_path):
    code, values, log = run_native(native_host, fmus / "HeartLanderPlant.fmu", "freed", "truth.E.x", tmp_path)
    assert code == 0 and values["done"] == "1", (code, values, log)
    assert values["step"] == "0" and values["step_after_free"] == "3" and values["get_after_free"] == "3"


# --- in a Python host nothing changes ------------------------------------------------------------

def test_python_hosts_use_their_own_interpreter(fmus, tmp_path):
    # a child that has Python already: the shim leaves PYTHONHOME/PYTHONPATH and its interpreter alone
    script = (f"import os, fmpy; r = fmpy.simulate_fmu({str(fmus / 'HeartLanderPlant.fmu')!r}, stop_time=0.1, "
              "output_interval=0.01); print(len(r), os.environ.get('PYTHONHOME'))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONHOME"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["11", "None"]


@pytest.mark.slow
def test_the_state_calls_follow_fmi_in_a_python_host(fmus):
    script = f"""
import ctypes, json, fmpy
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
path = {str(fmus / 'HeartLanderPlant.fmu')!r}
md = fmpy.read_model_description(path)
slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="p")
slave.instantiate(); slave.setupExperiment(startTime=0.0); slave.enterInitializationMode(); slave.exitInitializationMode()
for k in range(50):
    slave.doStep(k * 0.01, 0.01)
state = slave.getFMUstate()
slave.freeFMUstate(state)
out = {{"null_after_free": state.value is None}}
slave.freeFMUstate(state)  # the same variable again: ignored
kept = fmi2FMUstate()
slave.fmi2GetFMUstate(slave.component, ctypes.byref(kept))
def resident():
    return int(open("/proc/self/statm").read().split()[1]) * 4
before = resident()
for _ in range(300):
    slave.fmi2GetFMUstate(slave.component, ctypes.byref(kept))  # into the existing state
out["rss_growth_kb"] = resident() - before
slave.setFMUstate(kept); slave.freeFMUstate(kept)
slave.doStep(0.5, 0.01); slave.terminate(); slave.freeInstance()
print(json.dumps(out))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["null_after_free"]
    assert out["rss_growth_kb"] < 20_000, out  # ~0.4 MB a state: 300 leaked states would be 100 MB or more


def test_without_a_compiler_the_fmu_keeps_pythonfmus_binary_and_with_one_only_the_binary_changes(tmp_path,
                                                                                                 monkeypatch):
    from fmu_common.build import build_fmu, recipes
    from fmu_common.shim import install_shim

    monkeypatch.setenv("HEARTLANDER_NO_SHIM", "1")
    assert compiler() is None
    plain = build_fmu(recipes()[0], tmp_path / "plain")
    assert not has_shim(plain)
    monkeypatch.delenv("HEARTLANDER_NO_SHIM")
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert compiler() is None and install_shim(plain) is False
    monkeypatch.undo()
    if compiler() is None:
        pytest.skip("no C compiler")
    shimmed = tmp_path / "shimmed.fmu"
    shutil.copy(plain, shimmed)
    assert install_shim(shimmed)
    with zipfile.ZipFile(plain) as a, zipfile.ZipFile(shimmed) as b:
        identifier = "HeartLanderPlant"
        binary = f"binaries/linux64/{identifier}.so"
        assert b.read(f"binaries/linux64/{identifier}.pythonfmu.so") == a.read(binary) != b.read(binary)
        env = dict(line.split("=", 1) for line in b.read("resources/python-env.txt").decode().splitlines()
                   if not line.startswith("#"))
        assert env["home"] == sys.base_prefix and Path(env["libpython"]).exists()
        added = {binary.replace(".so", ".pythonfmu.so"), "resources/python-env.txt"}
        assert set(b.namelist()) == set(a.namelist()) | added
        for name in a.namelist():  # the model description (and its guid) and the rest unchanged
            if name != binary:
                assert a.read(name) == b.read(name), name


def test_host_env_exports_the_interpreters_home_for_pythonfmus_binary_alone(capsys):
    from orchestration.cli import main

    assert main(["host-env"]) == 0
    exports = dict(line.removeprefix("export ").split("=", 1) for line in capsys.readouterr().out.splitlines()
                   if line.startswith("export "))
    assert exports["PYTHONHOME"] == sys.base_prefix  # the base prefix, never a venv
    assert (Path(sys.base_prefix) / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / "os.py").exists()


@pytest.mark.parametrize("taken", ["instantiated", "initialization"])
@pytest.mark.parametrize("kept", ["memory", "serialized"])
def test_a_state_restores_the_life_cycle_phase_it_was_taken_in(fmus, taken, kept):
    # A state taken before exitInitializationMode, set into a stepping instance (in memory, or
    # serialized and deserialized), brings back its phase in the shim and in Python alike: doStep
    # is refused with fmi2Error and a message until the host initializes again, then the run goes on.
    script = f"""
import json, fmpy
from fmpy.fmi1 import FMICallException
path = {str(fmus / 'HeartLanderPlant.fmu')!r}
md = fmpy.read_model_description(path)
slave = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
slave.instantiate(); slave.setupExperiment(startTime=0.0)
if {taken!r} == "initialization":
    slave.enterInitializationMode()
early = slave.getFMUstate()
if {kept!r} == "serialized":
    data = slave.serializeFMUstate(early)
    slave.freeFMUstate(early)
if {taken!r} == "instantiated":
    slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(0.0, 0.01)
state = slave.deSerializeFMUstate(data) if {kept!r} == "serialized" else early
slave.setFMUstate(state)
try:
    slave.doStep(0.01, 0.01)
    refused = None
except FMICallException as error:
    refused = error.status
if {taken!r} == "instantiated":
    slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(0.0, 0.01)
slave.doStep(0.01, 0.01)
print(json.dumps({{"refused": refused, "x": slave.getReal([0])[0]}}))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["refused"] == 3  # fmi2Error
    phase = "instantiated" if taken == "instantiated" else "in initialization mode"
    assert f"fmi2DoStep: refused: not allowed while the instance is {phase}" in done.stdout


def test_the_shims_phases_and_masks_are_the_slaves_life_cycle():
    # the C enum and masks are written from fmu_common.life_cycle; the source defines none of its own
    from fmu_common.life_cycle import ALLOWED, Phase, c_header
    header = c_header()
    assert f"enum phase {{ {', '.join(f'{p.name} = {p.value}' for p in Phase)} }};" in header
    for call, phases in ALLOWED.items():
        assert f"#define ALLOWED_{call} 0x{sum(1 << p for p in phases):02x}u" in header
    source = "".join((Path(HEADERS).parent / name).read_text()
                     for name in ("fmi2_shim.c", "shim_tracking.h", "call_checks.h"))
    assert "enum phase {" not in source and "PHASE_NAMES[] =" not in source
    used = set(re.findall(r"ALLOWED_(\w+)", source))
    assert used == set(ALLOWED), used ^ set(ALLOWED)
