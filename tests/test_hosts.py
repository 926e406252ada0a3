"""The `stepping` scenario in every host, against our master; and `heartlander host-env`.

Every host runs HeartLander.ssp (30 s at 0.01 s, parameter set `stepping`) and is compared
with the master (orchestration.cosim.master.simulate with the scenario's start values), row by
row at the same communication point k*h, on every output of both FMUs (truth.E.*, E.*,
F.*, truth.step_count, step_command, ...). All four hosts step Jacobi, as the master does,
so they take the same steps; what differs, and the tolerance that implies:

* fmpy simulate_ssp (connectors seeded with the outputs at t0, see hosts.run_fmpy_ssp):
  the master's doubles exactly; it reports no row at t = 0. Tolerance 1e-9.
* libcosim: its times are integer nanoseconds, so the t and h the FMUs get differ from
  k*0.01 in the last bits (measured: about 4e-12 on positions in mm). Tolerance 1e-9.
* The FMUs' two Enumeration outputs (status, truth.gait_phase) are Enumeration connectors of
  the system file: fmpy records them; libcosim 0.0.6 and Ecos 0.7.2 ignore FMI 2.0
  Enumeration variables, and run variants of the system file (orchestration.cosim.ssp).
* Ecos (Python API and command line): it initializes the estimator without passing the
  plant's outputs at t0 first, so the estimator's outputs in the t = 0 row come from its
  own input start values (E = 0 where the master holds the first tracker position); from
  the first step on it gets the same inputs as in the master. At t = 0 the plant's outputs
  are compared, from t = h on everything, to 1e-9.
* Phases are compared modulo their period (a cycle's end reads +1 or -1 depending on the
  last bit of t).
* Ecos command line: its CSV writes Reals with 6 decimals (std::to_string), so Reals agree
  to 5e-7 (half the last decimal); Integers and Booleans exactly.
* The closed loop as one FMU (HeartLanderClosedLoop.fmu, fmu-manipulation-toolbox's
  container, run through fmpy): its container.so steps both FMUs Jacobi from the outputs at
  t and initializes the plant first, then the estimator from the plant's outputs at t0, as
  the master does; it keeps its own clock, so the t the FMUs get may differ in the last
  bits. Tolerance 1e-9 on every output it exposes (the estimator's and the plant's truth.*),
  from t = 0 (measured: no difference at all).

* fmusim (the Reference FMUs' native simulator, HEARTLANDER_FMUSIM=path) on the closed-loop
  FMU, prepared as `heartlander host-env` says plus PYTHONHOME: as the container in fmpy,
  but through its CSV, which holds 16 significant digits (measured: 6e-14). Tolerance 1e-9.

A host that cannot load here is skipped with its reason; with HEARTLANDER_REQUIRE_HOSTS=1
it fails instead, so that CI can make sure that every host ran; fmusim, which is not
installed from PyPI, is skipped with its reason even then.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_common import host_env
from fmu_common.shim import has_shim
from orchestration.cli import main
from orchestration.cosim import hosts, native_hosts
from orchestration.cosim.ssp import write_ssp
from orchestration.runs.scenarios import load
from orchestration.runs.simulation import simulate

SCENARIO, STOP, STEP = "stepping", 30.0, 0.01
REQUIRE = os.environ.get("HEARTLANDER_REQUIRE_HOSTS") == "1"
CSV_DECIMALS = 5e-7  # half of the 6th decimal
# Phases wrap (respiration -1..1, cardiac 0..1): a point exactly at a cycle's end may read +1 in
# one host and -1 in another, the same phase. They are compared modulo their period.
PERIODS = {"truth.resp_phase": 2.0, "resp_phase": 2.0, "truth.cardiac_phase": 1.0, "cardiac_phase": 1.0,
           "truth.motion_resp_phase": 2.0, "truth.motion_cardiac_phase": 1.0}


@pytest.fixture(scope="module")
def ssp(fmu_dir, tmp_path_factory) -> Path:
    return write_ssp(fmu_dir, tmp_path_factory.mktemp("hosts") / "HeartLander.ssp")


@pytest.fixture(scope="module")
def reference(plant_fmu, estimator_fmu) -> dict[str, np.ndarray]:
    scenario = load(SCENARIO)
    assert (scenario.duration, scenario.step_size) == (STOP, STEP)
    result = simulate(plant_fmu, estimator_fmu, STOP, STEP, scenario.start_values("plant"),
                      scenario.start_values("estimator"))
    assert result.error is None
    return {name: result[name] for name in result.columns}


_runs: dict[str, dict[str, np.ndarray] | str] = {}


def run_host(name: str, ssp: Path) -> dict[str, np.ndarray]:
    """The host's record (run once per session), or skip (fail when REQUIRE) with its reason."""
    if name not in _runs:
        try:
            _runs[name] = hosts.HOSTS[name](ssp, STOP, STEP, SCENARIO)
        except hosts.HostError as error:
            _runs[name] = f"{name} cannot run here: {error}"
    if isinstance(_runs[name], str):
        (pytest.fail if REQUIRE and name not in hosts.NOT_FROM_PYPI else pytest.skip)(_runs[name])
    return _runs[name]


def rows(record: dict[str, np.ndarray]) -> np.ndarray:
    k = np.round(record["time"] / STEP).astype(int)
    assert np.allclose(record["time"], k * STEP, rtol=0, atol=1e-9)
    return k


def compare(ssp, reference, record, from_step: dict[str, int], real_tolerance: float,
            missing: frozenset[str] = frozenset()) -> dict[str, float]:
    """Max |host - master| per output over the rows both have (from row from_step[name], default 0):
    Reals within real_tolerance, Integers, Enumerations and Booleans equal; the host records every
    output but `missing`."""
    types = {name: kind for _, name, kind in hosts.outputs(ssp)}
    k_ref, k_host = rows(reference), rows(record)
    assert set(record) == set(reference) - missing
    differences = {}
    for name in record:
        if name == "time":
            continue
        common = np.intersect1d(k_ref, k_host[k_host >= from_step.get(name, 0)])
        a = reference[name][np.searchsorted(k_ref, common)]
        b = record[name][np.searchsorted(k_host, common)]
        period = PERIODS.get(name)
        difference = np.abs(a - b) if period is None else np.abs((a - b + period / 2) % period - period / 2)
        differences[name] = float(np.max(difference))
        tolerance = real_tolerance if types[name] == "Real" else 0.0
        assert differences[name] <= tolerance, (name, differences[name], tolerance)
    return differences


@pytest.fixture(scope="module")
def enumerations(plant_fmu, estimator_fmu) -> frozenset[str]:
    """The FMUs' Enumeration outputs, which libcosim and Ecos do not record."""
    names = frozenset(v.name for fmu in (plant_fmu, estimator_fmu) for v in read_model_description(str(fmu)).modelVariables
                      if v.type == "Enumeration" and v.causality == "output")
    assert names == {"status", "truth.gait_phase"}
    return names


def estimator_outputs(ssp: Path) -> dict[str, int]:
    return {name: 1 for component, name, _ in hosts.outputs(ssp) if component == "estimator"}


def test_master_runs_the_scenario(reference):
    assert len(reference["time"]) == int(STOP / STEP) + 1
    assert reference["truth.step_count"][-1] == 2  # the scenario's two steps (and a slip)


@pytest.mark.slow
def test_fmpy_simulate_ssp_matches_the_master(ssp, reference, enumerations):
    record = run_host("fmpy_ssp", ssp)
    assert rows(record)[0] == 1 and rows(record)[-1] == 3000  # no row at t = 0
    compare(ssp, reference, record, {}, 1e-9)  # every output, the Enumerations too
    assert enumerations <= set(record) and set(record["status"]) > {0.0}


@pytest.mark.slow
def test_fmpy_simulate_ssp_as_is_starts_the_filter_one_step_late(ssp, reference):
    # Its connectors start at 0.0: the estimator waits for a tracker sample, which arrives
    # with the first step's inputs; so its filter starts one step later than the master's.
    record = hosts.run_fmpy_ssp(ssp, 30.0, STEP, SCENARIO, seed_connectors=False)
    n = len(record["time"])
    late = record["time"] > 5.0
    for axis in "xyz":  # after convergence the one step hardly matters
        difference = record[f"E.{axis}"] - reference[f"E.{axis}"][-n:]
        assert np.abs(difference[late]).max() < 0.05
    for axis in "xyz":  # the plant's run is the same: only the filter's start differs
        assert record[f"truth.E.{axis}"][-1] == pytest.approx(reference[f"truth.E.{axis}"][-1], abs=1e-9)


@pytest.mark.slow
def test_libcosim_matches_the_master(ssp, reference, enumerations):
    record = run_host("libcosim", ssp)
    assert rows(record)[0] == 1 and rows(record)[-1] == 3000
    compare(ssp, reference, record, {}, 1e-9, missing=enumerations)


def test_libcosim_says_why_it_cannot_load_a_broken_system_file(ssp, tmp_path):
    run_host("libcosim", ssp)  # skips where libcosim cannot run
    broken = tmp_path / "broken.ssp"  # the estimator FMU left out of the package
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            if not item.filename.endswith("HeartLanderEstimator.fmu"):
                target.writestr(item, source.read(item.filename))
    with pytest.raises(hosts.HostError, match="libcosim cannot load .*HeartLanderEstimator.fmu"):
        hosts.run_libcosim(broken, STEP, STEP, SCENARIO)  # libcosim's own message (libcosim_compat)


@pytest.mark.slow
def test_ecospy_matches_the_master_after_t0(ssp, reference, enumerations):
    record = run_host("ecospy", ssp)
    assert rows(record)[0] == 0 and rows(record)[-1] == 3000
    compare(ssp, reference, record, estimator_outputs(ssp), 1e-9, missing=enumerations)
    assert record["E.x"][0] != reference["E.x"][0]  # the stated t = 0 difference, still there


@pytest.mark.slow
def test_ecos_command_line_matches_the_master_to_its_csv_decimals(ssp, reference, enumerations):
    record = run_host("ecos_cli", ssp)
    assert rows(record)[0] == 0 and rows(record)[-1] == 3000
    compare(ssp, reference, record, estimator_outputs(ssp), CSV_DECIMALS + 1e-9, missing=enumerations)


@pytest.mark.slow
def test_the_closed_loop_fmu_matches_the_master(ssp, reference):
    record = run_host("container", ssp)
    assert rows(record)[0] == 0 and rows(record)[-1] == 3000
    from orchestration.cosim.container import exposed_outputs
    exposed = {name for _, name, _ in exposed_outputs(ssp)}
    assert {"E.x", "F.z", "status", "step_command", "truth.E.x", "truth.step_count"} <= exposed
    assert set(record) == exposed | {"time"}
    compare(ssp, {name: reference[name] for name in record}, record, {}, 1e-9)
    assert record["truth.step_count"][-1] == 2  # the stepping set's operator.* parameters took effect


@pytest.mark.slow
def test_fmusim_on_the_closed_loop_fmu_matches_the_master(ssp, reference):
    record = run_host("fmusim", ssp)
    assert rows(record)[0] == 0 and rows(record)[-1] == 3000
    compare(ssp, {name: reference[name] for name in record}, record, {}, 1e-9)
    assert record["truth.step_count"][-1] == 2


def test_fmusim_is_skipped_with_its_reason_where_it_is_not_installed(monkeypatch):
    monkeypatch.delenv(native_hosts.FMUSIM_VARIABLE, raising=False)
    with pytest.raises(hosts.HostError, match="fmusim is not installed here: set HEARTLANDER_FMUSIM"):
        native_hosts.fmusim_executable()
    monkeypatch.setattr(sys.modules[__name__], "REQUIRE", True)
    monkeypatch.setitem(_runs, "fmusim", "fmusim cannot run here: not installed")
    with pytest.raises(pytest.skip.Exception):
        run_host("fmusim", Path("unused.ssp"))


@pytest.mark.slow
def test_libcosim_and_ecospy_agree_with_each_other(ssp):
    # The two native engines, each on its own parameter-set mechanism, from t = h on.
    libcosim, ecos = run_host("libcosim", ssp), run_host("ecospy", ssp)
    assert set(libcosim) == set(ecos)
    k = rows(libcosim)
    for name in ("truth.E.x", "truth.E.y", "truth.E.z", "E.x", "E.y", "E.z", "F.x", "F.y", "F.z",
                 "truth.step_count", "step_command"):
        assert np.max(np.abs(libcosim[name] - ecos[name][k])) <= 1e-9, name


@pytest.mark.parametrize("require", [False, True])
def test_a_host_that_cannot_load_is_skipped_or_with_require_fails(monkeypatch, require):
    def cannot_load(*args):
        raise hosts.HostError("no such engine")
    monkeypatch.setitem(hosts.HOSTS, "absent", cannot_load)
    monkeypatch.setattr(sys.modules[__name__], "REQUIRE", require)
    monkeypatch.delitem(_runs, "absent", raising=False)
    outcome = pytest.fail.Exception if require else pytest.skip.Exception
    with pytest.raises(outcome, match="absent cannot run here: no such engine"):
        run_host("absent", Path("unused.ssp"))
    _runs.pop("absent", None)


@pytest.mark.parametrize("host", sorted(hosts.HOSTS))
def test_a_missing_parameter_set_is_refused_before_the_host_runs(ssp, host):
    with pytest.raises(KeyError, match="no parameter set named 'no-such-set'"):
        hosts.HOSTS[host](ssp, STEP, STEP, "no-such-set")


@pytest.mark.parametrize("host", ["fmpy_ssp", "libcosim", "ecospy", "ecos_cli", "container"])
def test_a_parameter_set_other_than_the_default_is_the_one_applied(ssp, plant_fmu, estimator_fmu, host):
    # The system binds `stepping`; each runner selects another set its own way (ssp.variant_copy,
    # or the .ssv's values passed by the runner). porcine changes the heart at once.
    run_host(host, ssp)  # skips (fails with REQUIRE) where the host cannot run
    scenario = load("porcine")
    master = simulate(plant_fmu, estimator_fmu, 0.5, STEP, scenario.start_values("plant"),
                      scenario.start_values("estimator"))
    default = simulate(plant_fmu, estimator_fmu, 0.5, STEP, load(SCENARIO).start_values("plant"))
    record = hosts.HOSTS[host](ssp, 0.5, STEP, "porcine")
    k = rows(record)
    after = k >= 1  # Ecos's estimator outputs at t = 0 differ, as stated above
    tolerance = CSV_DECIMALS + 1e-9 if host == "ecos_cli" else 1e-9
    for name in ("truth.F.x", "truth.heart_rate", "F.x"):
        assert np.max(np.abs(record[name][after] - master[name][k[after]])) <= tolerance, name
    assert np.max(np.abs(record["truth.F.x"] - default["truth.F.x"][k])) > 0.1  # not the default set's run


def test_ecos_command_line_without_libpython_preloaded(ssp, fmu_dir, monkeypatch):
    # With the binary shim the FMUs load Python themselves; with pythonfmu's binary alone the
    # command line dies from a signal, which run_ecos_cli reports in one line. (Under 10 steps
    # the command line itself dies of SIGFPE, FMUs or not: 0.1 s is 10 steps.)
    run_host("ecos_cli", ssp)  # skips where the command line cannot run at all
    needed = {k: v for k, v in host_env.host_env().items() if k != "LD_PRELOAD"}
    monkeypatch.setattr(native_hosts, "host_env", lambda: needed)
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    if has_shim(fmu_dir / "HeartLanderPlant.fmu"):
        assert len(hosts.run_ecos_cli(ssp, 0.1, STEP, SCENARIO)["time"]) == 11
    else:
        with pytest.raises(hosts.HostError, match=r"ecos simulate exited -?\d+: killed by a signal"):
            hosts.run_ecos_cli(ssp, 0.1, STEP, SCENARIO)


# --- heartlander host-env ----------------------------------------------------------------------

def test_host_env_prints_exports_for_libpython_and_site_packages(capsys):
    assert main(["host-env"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line and not line.startswith("#")]
    exports = dict(line.removeprefix("export ").split("=", 1) for line in lines if line.startswith("export "))
    assert Path(exports["LD_PRELOAD"]).name.startswith("libpython3") and Path(exports["LD_PRELOAD"]).exists()
    assert exports["PYTHONPATH"].endswith("${PYTHONPATH:+:$PYTHONPATH}")
    import numpy
    folders = exports["PYTHONPATH"].split("$")[0].split(os.pathsep)
    assert any(Path(numpy.__file__).is_relative_to(f) for f in folders)


def test_host_env_is_shell_that_sets_the_environment():
    script = f'eval "$({sys.executable} -m orchestration.cli host-env)" && echo "$LD_PRELOAD" && echo "$PYTHONPATH"'
    done = subprocess.run(["bash", "-c", script], capture_output=True, text=True, env={**os.environ, "PYTHONPATH": "/x"},
                          cwd=Path(__file__).parent.parent)
    assert done.returncode == 0, done.stderr
    preload, path = done.stdout.splitlines()
    assert preload == str(host_env.libpython())
    assert path.split(os.pathsep) == [*map(str, host_env.site_packages()), "/x"]


def test_host_env_fails_in_one_line_without_a_shared_libpython(monkeypatch, capsys):
    real = host_env.sysconfig.get_config_var
    monkeypatch.setattr(host_env.sysconfig, "get_config_var",
                        lambda name: 0 if name == "Py_ENABLE_SHARED" else real(name))
    assert main(["host-env"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.strip().splitlines()) == 1
    assert captured.err.startswith("heartlander host-env: ") and "shared libpython" in captured.err
