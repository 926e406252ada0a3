"""Monte Carlo sweeps on Dask (orchestration.sweeps: spec, runner, report): distributions
and their errors, reset reuse, identical tables on an embedded and on an external cluster,
failed runs, resuming, reproducing a run alone, the report and the command line."""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from orchestration import cli
from orchestration.analysis.metric_table import METRICS, declared
from orchestration.cosim.master import CoSimulation
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import apply_override, load
from orchestration.sweeps import runner as sweep_runner
from orchestration.sweeps.distributions import parse_distribution
from orchestration.sweeps.prepare import prepare
from orchestration.sweeps.report import markdown_table, percentile, rows_of, statistics, write_sweep_report
from orchestration.sweeps.runner import RUNS_DIR, TABLE_FILE, claim, client_for, run_sweep
from orchestration.sweeps.spec import SweepError, SweepSpec, load_spec, parse_vary, shipped_specs

DURATION = 12.0  # s: one step onset after 5 s, and steady-state metrics after 10 s
VARY = ["plant.cardiac.frequency=uniform(1.0,1.4)", "plant.respiration.frequency=normal(0.25,0.02)",
        "estimator.gate.position=choice(8,12,16)", "plant.tracker.position_noise.y=loguniform(1.0,1.8)",
        "estimator.synchronize=true"]
N = 24


@pytest.fixture(scope="module")
def fmus(fmu_dir) -> dict[str, Path]:
    return fmu_paths(fmu_dir)


def make_sweep(fmus, vary=VARY, n=N, seed=7, duration=DURATION, scenario="crawl"):
    return prepare(SweepSpec("test", scenario, n, seed, [parse_vary(v) for v in vary], duration), fmus)


@pytest.fixture(scope="module")
def client():
    """An embedded cluster as `heartlander sweep` makes it: 2 processes, 1 thread each."""
    with client_for(workers=2) as made:
        yield made


@pytest.fixture(scope="module")
def local_table(fmus, client, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return run_sweep(make_sweep(fmus), out, client=client, show_progress=False), out


def without_wall_time(table):
    return table.drop_columns(["wall_time_s"])


# --- distributions ------------------------------------------------------------------------------
def test_distributions_parse_and_draw_inside_their_ranges():
    rng = np.random.default_rng(0)
    uniform = parse_distribution("uniform(1.0, 1.4)")
    assert (uniform.kind, uniform.args) == ("uniform", (1.0, 1.4))
    assert all(1.0 <= uniform.draw(rng) < 1.4 for _ in range(200))
    loguniform = [parse_distribution("loguniform(1,100)").draw(rng) for _ in range(2000)]
    assert min(loguniform) >= 1.0 and max(loguniform) <= 100.0
    assert 0.4 < np.mean(np.array(loguniform) < 10.0) < 0.6, "half the draws below the geometric middle"
    normal = [parse_distribution("normal(1.4,0.2)").draw(rng) for _ in range(2000)]
    assert abs(np.mean(normal) - 1.4) < 0.02 and abs(np.std(normal) - 0.2) < 0.02
    randint = {parse_distribution("randint(0,2)").draw(rng) for _ in range(200)}
    assert randint == {0, 1, 2}, "both ends are included"
    assert {parse_distribution("choice(8, 12, 16)").draw(rng) for _ in range(200)} == {8, 12, 16}
    assert {parse_distribution("choice(true,false)").draw(rng) for _ in range(50)} == {True, False}
    assert parse_distribution("3").draw(rng) == 3 and parse_distribution("-0.5").draw(rng) == -0.5
    assert parse_distribution("false").draw(rng) is False
    assert parse_distribution("uniform(1,2)").kinds() == {"Real"}
    assert parse_distribution("randint(1,2)").kinds() == {"Real", "Integer"}
    assert parse_distribution("choice(1, 2.5)").kinds() == {"Real"}
    assert parse_distribution("true").kinds() == {"Boolean"}


@pytest.mark.parametrize("text, message", [
    ("uniform(2,1)", "uniform(a,b) needs a < b"),
    ("uniform(1)", "uniform takes two numbers"),
    ("uniform(a,b)", "must be numbers or true/false"),
    ("normal(1,-1)", "needs std >= 0"),
    ("loguniform(0,1)", "needs 0 < a < b"),
    ("randint(0,1.5)", "needs integers a <= b"),
    ("choice()", "needs at least one value"),
    ("choice(1,true)", "takes numbers or true/false"),
    ("gauss(1,2)", "unknown distribution 'gauss'"),
    ("fast", "must be numbers or true/false"),
])
def test_bad_distributions_are_one_clear_error(text, message):
    with pytest.raises(SweepError, match=message.replace("(", r"\(").replace(")", r"\)")) as raised:
        parse_vary(f"plant.cardiac.frequency={text}")
    assert "\n" not in str(raised.value) and str(raised.value).startswith("--vary plant.cardiac.frequency=")


@pytest.mark.parametrize("assignment, message", [
    ("cardiac.frequency=uniform(1,2)", "expected plant.NAME=DIST or estimator.NAME=DIST"),
    ("plant.cardiac.frequency", "expected plant.NAME=DIST"),
    ("plant.nope=uniform(1,2)", "the plant FMU has no parameter 'nope'"),
    ("plant.tracker.x=uniform(1,2)", "the plant FMU has no parameter 'tracker.x'"),  # an output
    ("plant.seed=uniform(1,2)", "'seed' is Integer, which uniform cannot give; use randint"),
    ("plant.operator.steps=choice(1,2.5)", "'operator.steps' is Integer"),
    ("estimator.synchronize=uniform(0,1)", "'synchronize' is Boolean"),
    ("estimator.gate.position=true", "'gate.position' is Real"),
])
def test_names_and_types_are_checked_against_the_model_descriptions(fmus, assignment, message):
    with pytest.raises(SweepError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_sweep(fmus, vary=[assignment])


def test_each_run_draws_from_the_sweep_seed_and_its_index_alone(fmus):
    sweep = make_sweep(fmus)
    keys = [v.key for v in sweep.variations]
    assert keys == ["plant.cardiac.frequency", "plant.respiration.frequency", "estimator.gate.position",
                    "plant.tracker.position_noise.y", "estimator.synchronize", "plant.seed"], "the seed varies by default"
    again = make_sweep(fmus, n=3)
    for index in (0, 5, 23):
        values = sweep.values(index)
        assert values == again.values(index), "the same values whatever the number of runs"
        rng = np.random.default_rng([7, index])
        assert values["plant.cardiac.frequency"] == rng.uniform(1.0, 1.4)
        assert values["plant.respiration.frequency"] == rng.normal(0.25, 0.02)
        assert values["estimator.gate.position"] == (8.0, 12.0, 16.0)[rng.integers(3)]
        assert values["plant.tracker.position_noise.y"] == math.exp(rng.uniform(math.log(1.0), math.log(1.8)))
        assert values["plant.seed"] == rng.integers(0, 2**31 - 1, endpoint=True)
        assert isinstance(values["estimator.gate.position"], float) and isinstance(values["plant.seed"], int)
        assert values["estimator.synchronize"] is True
    seeds = {sweep.values(i)["plant.seed"] for i in range(N)}
    assert len(seeds) == N
    assert make_sweep(fmus, seed=8).values(0) != sweep.values(0)
    fixed = make_sweep(fmus, vary=["plant.seed=3"])
    assert {fixed.values(i)["plant.seed"] for i in range(5)} == {3}
    starts = sweep.start_values(sweep.values(1))
    assert starts["plant"]["operator.step_interval"] == 3.0, "the scenario's start values stay"
    assert starts["plant"]["seed"] == sweep.values(1)["plant.seed"]
    assert starts["estimator"]["gate.position"] == sweep.values(1)["estimator.gate.position"]


def test_shipped_specs_load_and_check_against_the_fmus(fmus):
    assert "phantom" in shipped_specs()
    for name in shipped_specs():
        spec = load_spec(name)
        sweep = prepare(spec, fmus)
        assert spec.n >= 100 and "plant.seed" in sweep.types, name
    phantom = load_spec("phantom")
    assert prepare(phantom, fmus).scenario.duration == 30.0 and phantom.n == 1000
    ranges = {v.key: v.distribution.args for v in phantom.vary}
    assert phantom.scenario == "crawl"
    assert ranges["plant.respiration.frequency"] == (0.2, 0.33) and ranges["plant.cardiac.frequency"] == (1.0, 1.5)
    for spec in (phantom, load_spec("porcine")):  # a tracker the estimator does not know
        for axis in "xyz":
            assert {v.key: v.distribution.args for v in spec.vary}[f"plant.tracker.position_noise.{axis}"] == (0.5, 2.5)


def test_a_bad_spec_file_is_one_clear_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('scenario = "crawl"\nruns = 3\n')
    with pytest.raises(SweepError, match="bad.toml: unknown key 'runs'"):
        load_spec(str(path))
    path.write_text('scenario = "crawl"\nn = "three"\n')
    with pytest.raises(SweepError, match="bad.toml: 'n' must be an int, got 'three'"):
        load_spec(str(path))
    path.write_text('scenario = "crawl"\n[vary]\n"plant.cardiac.frequency" = "uniform(2, 1)"\n')
    with pytest.raises(SweepError, match="needs a < b"):
        load_spec(str(path))


def test_the_crawl_scenario_has_onsets_lags_window_shares_and_a_slip(fmu_dir, tmp_path):
    scenario = load("crawl", fmu_paths(fmu_dir))
    assert (scenario.duration, scenario.estimator["synchronize"]) == (30.0, True)
    metrics = run_scenario(scenario, fmu_dir, tmp_path, show_progress=False)["metrics"]
    assert metrics["onsets"] >= 5 and len(metrics["ekf_step_lags_s"]) >= 4
    assert metrics["ekf_max_step_lag_s"] < 0.05 and metrics["baseline_min_step_lag_s"] > 0.3
    assert metrics["resp_window_share"] > 0.8 and metrics["cardiac_window_share"] > 0.8
    assert metrics["slip_recovery_s"] is not None and metrics["E_settling_1mm_s"] < 5.0


# --- reuse: reset and rerun -------------------------------------------------------------------
def test_a_reset_and_rerun_equals_fresh_instances_bit_for_bit(fmus):
    first = {"seed": 11, "respiration.frequency": 0.3, "tracker.position_noise.y": 1.8, "operator.step_interval": 2.5,
             "operator.steps": 3, "operator.start_time": 2.0, "operator.direct": True}
    second = {"seed": 12, "operator.step_interval": 3.0, "operator.steps": 2, "operator.start_time": 2.0}
    estimator_first, estimator_second = {"gate.position": 8.0, "synchronize": False}, {}
    with CoSimulation(fmus["plant"], fmus["estimator"], first, estimator_first) as fresh:
        expected_first = fresh.run(6.0)
    with CoSimulation(fmus["plant"], fmus["estimator"], second, estimator_second) as fresh:
        expected_second = fresh.run(6.0)
    assert not np.array_equal(expected_first.data, expected_second.data)
    with CoSimulation(fmus["plant"], fmus["estimator"], first, estimator_first) as reused:
        assert np.array_equal(reused.run(6.0).data, expected_first.data)
        # the first run's start values (noise, rate, gate, no synchronizer, operator.direct) must not leak
        reused.reset(second, estimator_second)
        again = reused.run(6.0)
        assert again.error is None and np.array_equal(again.data, expected_second.data)
        assert again["truth.step_count"][-1] >= 1, "the estimator drives the steps: operator.direct is off again"
        reused.reset(first, estimator_first)
        assert np.array_equal(reused.run(6.0).data, expected_first.data)


def test_a_reset_after_a_failed_run_runs_clean(fmus):
    with CoSimulation(fmus["plant"], fmus["estimator"], {"robot.step_length": 30.0}) as cosim:
        failed = cosim.run(1.0)
        assert failed.error is not None and "robot.step_length" in failed.error
        cosim.reset({"seed": 4}, {})
        result = cosim.run(2.0)
    fresh = CoSimulation(fmus["plant"], fmus["estimator"], {"seed": 4}, {})
    with fresh:
        expected = fresh.run(2.0)
    assert result.error is None
    assert not any(m.startswith("[Error]") for m in result.messages["plant"]), "the failure's messages are gone"
    assert np.array_equal(result.data, expected.data)


def test_a_worker_that_imported_a_package_the_fmus_carry_by_its_plain_name_refuses_to_run(fmus):
    # The FMUs carry their own code under a package of their build (fmu_common/namespace.py):
    # the tree's estimator_fmu, imported here, is no concern. pythonfmu they carry by its plain
    # name, and this process imported it from the environment: an FMU loaded here would run that.
    import pythonfmu

    import estimator_fmu  # noqa: F401
    sweep = make_sweep(fmus, n=1, duration=1.0)
    row = sweep_runner.run_job(sweep_runner.jobs(sweep, [0])[0])
    assert row["error"].startswith("RuntimeError: this worker imported the FMUs' packages from outside the FMUs")
    assert f"pythonfmu ({pythonfmu.__file__})" in row["error"] and "estimator_fmu" not in row["error"]
    assert "E_settling_1mm_s" not in row, "no metrics for a refused run"
    assert not sweep_runner._LOOPS, "the refused instances are freed"


# --- sweeps on clusters -----------------------------------------------------------------------
@pytest.mark.slow
def test_a_local_sweep_writes_a_typed_table_of_every_run(local_table, fmus):
    table, out = local_table
    sweep = make_sweep(fmus)
    assert table.num_rows == N and table.column("run").to_pylist() == list(range(N))
    assert table.column("error").null_count == N, table.column("error").to_pylist()
    expected = ["run", *(v.key for v in sweep.variations), *(metric.name for metric in METRICS), "wall_time_s", "error"]
    assert table.column_names == expected
    assert pq.read_table(out / TABLE_FILE).equals(table)
    assert len(list((out / RUNS_DIR).glob("*.json"))) == N
    for i, row in enumerate(table.to_pylist()):
        for key, value in sweep.values(i).items():
            assert row[key] == value, (i, key)
        assert row["duration_s"] == DURATION and row["wall_time_s"] > 0
        assert row["onsets"] >= 1 and len(row["ekf_step_lags_s"]) >= 1 and row["E_rms_mm"] > 0
    settling = table.column("E_settling_1mm_s").to_pylist()
    assert len(set(settling)) > 3, "the varied parameters change the results"
    assert len(set(table.column("E_rms_mm").to_pylist())) == N


@pytest.mark.slow
def test_an_external_cluster_gives_the_same_table(local_table, fmus, tmp_path):
    table, _ = local_table
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    bin_dir = Path(sys.executable).parent
    scheduler = subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--scheduler-file", str(scheduler_file),
                                  "--host", "127.0.0.1", "--port", "0", "--no-dashboard"],
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        for _ in range(600):
            if scheduler_file.exists() and scheduler_file.stat().st_size > 0:
                break
            time.sleep(0.05)
        worker = subprocess.Popen([str(bin_dir / "dask"), "worker", "--scheduler-file", str(scheduler_file),
                                   "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from distributed import Client
        with Client(scheduler_file=str(scheduler_file), timeout="60s") as external:
            external.wait_for_workers(2, timeout=120)
            assert len(external.scheduler_info()["workers"]) == 2
            elsewhere = run_sweep(make_sweep(fmus), tmp_path / "external", scheduler=str(scheduler_file),
                                  show_progress=False)
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
        for process in (worker, scheduler):
            if process is not None:
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
    assert elsewhere.column("error").null_count == N
    assert without_wall_time(elsewhere).equals(without_wall_time(table))


@pytest.mark.slow
def test_a_failing_run_is_recorded_and_the_others_are_unaffected(fmus, client, tmp_path):
    # choice(1.4, -1.0) and choice(1.4, 1.4) draw the same index, so every other value matches;
    # -1 is out of bounds, refused at the set
    failing = make_sweep(fmus, vary=["plant.tracker.position_noise.y=choice(1.4, -1.0)"], n=10, duration=3.0)
    reference = make_sweep(fmus, vary=["plant.tracker.position_noise.y=choice(1.4, 1.4)"], n=10, duration=3.0)
    bad = [i for i in range(10) if failing.values(i)["plant.tracker.position_noise.y"] < 0]
    assert 0 < len(bad) < 10
    table = run_sweep(failing, tmp_path / "failing", client=client, show_progress=False).to_pylist()
    good = run_sweep(reference, tmp_path / "reference", client=client, show_progress=False).to_pylist()
    for i, (row, expected) in enumerate(zip(table, good)):
        if i in bad:
            assert "fmi2Error" in row["error"] and "tracker.position_noise.y = -1 is outside" in row["error"], row["error"]
            assert row["E_settling_1mm_s"] is None and row["plant.tracker.position_noise.y"] == -1.0
        else:
            assert row["error"] is None
            row.pop("wall_time_s"), expected.pop("wall_time_s")
            expected["plant.tracker.position_noise.y"] = 1.4
            assert row == expected, i
    statistics_rows = {r["column"]: r for r in statistics(run_sweep(failing, tmp_path / "failing", client=client,
                                                                   show_progress=False))}
    assert statistics_rows["E_settling_1mm_s"]["count"] == 10 - len(bad), "failed runs are left out"


def test_a_folder_of_another_sweep_is_refused(fmus, tmp_path):
    claim(tmp_path, make_sweep(fmus))
    claim(tmp_path, make_sweep(fmus, n=100))  # the number of runs may change: more runs extend it
    with pytest.raises(SweepError, match="holds a sweep with other settings \\(differing: duration_s\\)"):
        claim(tmp_path, make_sweep(fmus, duration=5.0))
    with pytest.raises(SweepError, match="differing: seed, vary"):
        claim(tmp_path, make_sweep(fmus, seed=1, vary=VARY[:2]))


# the command after these starts with SIGINT ignored, as `cmd &` in a shell without job control
# starts it: Python then installs no KeyboardInterrupt handler unless the program does
SIGINT_IGNORED = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                                        "os.execv(sys.argv[1], sys.argv[1:])"]


def wait_for_rows(process: subprocess.Popen, runs: Path, count: int, patience: float = 600.0) -> None:
    """Until `count` rows are written, failing should the sweep end first (or hang)."""
    deadline = time.monotonic() + patience
    while len(list(runs.glob("*.json"))) < count:
        if process.poll() is not None:
            pytest.fail(f"the sweep ended (status {process.returncode}) before it was interrupted: "
                        f"{process.communicate()[1]}")
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {count} rows in {runs} after {patience} s")
        time.sleep(0.05)


WORKER_ERROR = """
import logging
from orchestration.sweeps.runner import client_for
def log_an_error():
    logging.getLogger("distributed.worker").error("a worker's error log")
    return 1
with client_for(workers=1) as client:
    assert client.submit(log_an_error).result() == 1
"""


@pytest.mark.slow
def test_the_embedded_cluster_s_workers_print_no_error_logs():
    # what a worker logs as an error is the cluster's teardown (a heartbeat to a closing scheduler,
    # after an interrupt): it must not put a traceback beside the sweep's one line
    done = subprocess.run([sys.executable, "-c", WORKER_ERROR], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "a worker's error log" not in done.stderr, done.stderr


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_with_the_missing_runs_only(fmu_dir, fmus, client, tmp_path):
    n, duration = 60, 6.0
    out = tmp_path / "interrupted"
    command = [*SIGINT_IGNORED, sys.executable, "-m", "orchestration.cli", "sweep", "crawl", "--n", str(n),
               "--duration", str(duration), "--seed", "7", "--out", str(out), "--fmus", str(fmu_dir),
               "--workers", "2", *(x for v in VARY for x in ("--vary", v))]
    # its own process group, which gets the SIGINT as a terminal's Ctrl-C: the workers too
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        wait_for_rows(process, out / RUNS_DIR, 6)  # 54 runs still to go: seconds of work on 2 workers
        os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    kept = {p.name: p.stat().st_mtime_ns for p in (out / RUNS_DIR).glob("*.json")}
    assert process.returncode == 130, stderr
    lines = [line for line in stderr.strip().splitlines()
             if not line.startswith(("building the FMUs", "sweep crawl: "))]  # nor the progress lines of a pipe
    assert len(lines) == 1 and f"interrupted: {len(kept)} of {n} runs kept" in lines[0], stderr
    assert 6 <= len(kept) < n and not (out / TABLE_FILE).exists()
    sweep = make_sweep(fmus, n=n, duration=duration)
    resumed = run_sweep(sweep, out, client=client, show_progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in (out / RUNS_DIR).glob("*.json") if p.name in kept} == kept, \
        "finished runs were not run again"
    assert len(list((out / RUNS_DIR).glob("*.json"))) == n
    uninterrupted = run_sweep(sweep, tmp_path / "whole", client=client, show_progress=False)
    assert resumed.column("error").null_count == n
    assert without_wall_time(resumed).equals(without_wall_time(uninterrupted))


@pytest.mark.slow
def test_a_run_reproduced_alone_has_the_metrics_of_its_row(local_table, fmu_dir, tmp_path):
    table, out = local_table
    row = table.to_pylist()[5]
    fingerprint = json.loads((out / "spec.json").read_text())
    scenario = load("crawl", fmu_paths(fmu_dir))
    scenario.duration = fingerprint["duration_s"]
    for key in fingerprint["vary"]:  # as `heartlander run crawl --set KEY=VALUE ...` takes them
        value = row[key]
        apply_override(scenario, f"{key}={('true' if value else 'false') if isinstance(value, bool) else repr(value)}")
    alone = run_scenario(scenario, fmu_dir, tmp_path, show_progress=False)
    assert alone["error"] is None
    assert alone["start_values"]["plant"]["seed"] == row["plant.seed"]
    for name, value in alone["metrics"].items():
        expected = math.inf if declared(name).never and value is None else value
        assert row[name] == expected, name


# --- the summary ----------------------------------------------------------------------------
def test_percentiles_count_never_settled_runs_as_infinite():
    values = np.array([1.0, 2.0, 3.0, 4.0])
    assert percentile(values, 50.0) == np.percentile(values, 50.0) and percentile(values, 95.0) == np.percentile(values, 95.0)
    assert percentile(np.array([1.0, 2.0, math.inf]), 95.0) == math.inf
    assert percentile(np.array([1.0, 2.0, 3.0, math.inf]), 50.0) == 2.5
    assert math.isnan(percentile(np.empty(0), 50.0))


@pytest.mark.slow
def test_the_report_and_the_markdown_table_give_median_and_95th_percentile(local_table, tmp_path):
    table, _ = local_table
    rows = {r["column"]: r for r in statistics(table)}
    settling = np.array(table.column("E_settling_1mm_s").to_pylist())
    assert rows["E_settling_1mm_s"]["median"] == np.median(settling)
    assert rows["E_settling_1mm_s"]["p95"] == np.percentile(settling, 95)
    assert rows["cardiac_phase_error"]["median"] == pytest.approx(100 * np.median(table.column("cardiac_phase_error").to_pylist()))
    lags = [abs(v) for run in table.column("ekf_step_lags_s").to_pylist() for v in run]
    assert rows["ekf_step_lags_s"]["count"] == len(lags) and rows["ekf_step_lags_s"]["p95"] == np.percentile(lags, 95)
    shares = 100 * np.array(table.column("cardiac_window_share").to_pylist())
    assert rows["cardiac_window_share"]["p05"] == pytest.approx(np.percentile(shares, 5))
    assert "p05" not in rows["E_settling_1mm_s"]
    markdown = markdown_table({"crawl": table}).splitlines()
    assert any(line.startswith("| cardiac window share") and "(5th pct " in line for line in markdown)
    assert markdown[0] == "| metric | crawl median | crawl 95th pct |"
    assert markdown[2] == f"| runs | {N} (0 failed) |  |"
    assert len(markdown) == 3 + len(rows_of())
    assert all(line.count("|") == 4 for line in markdown)
    assert [line.split(" | ")[0][2:] for line in markdown[3:]] == [row.heading for row in rows_of()]
    report = write_sweep_report(tmp_path, table, "test")
    page = report.read_text()
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert len(re.findall(r'<img[^>]*src="data:image/png;base64,', page)) == len(figures) and "95th percentile" in page
    assert page.count('class="plotly-graph-div"') == len(figures)
    assert {"sweep_s.png", "sweep_mm.png"} <= set(figures)
    for index in range(N):  # every run's row linked
        assert f'href="runs/{index:06d}.json"' in page


# --- the command line -------------------------------------------------------------------------
@pytest.mark.parametrize("vary, message", [
    ("plant.cardiac.frequency=uniform(2,1)", "heartlander sweep: --vary plant.cardiac.frequency=uniform(2,1): "
                                            "uniform(a,b) needs a < b"),
    ("plant.heart_rate=uniform(1,2)", "heartlander sweep: --vary plant.heart_rate: the plant FMU has no "
                                      "parameter 'heart_rate'"),
])
def test_a_bad_vary_on_the_command_line_is_one_line_and_exit_1(fmu_dir, capsys, vary, message):
    status = cli.main(["sweep", "crawl", "--n", "3", "--vary", vary, "--fmus", str(fmu_dir)])
    lines = capsys.readouterr().err.strip().splitlines()
    # (a "building the FMUs" notice may come first, should the sources change under a session)
    assert status == 1 and lines[-1] == message
    assert all(line.startswith("building the FMUs") for line in lines[:-1]), lines


@pytest.mark.slow
def test_the_robustness_command_prints_the_table_of_a_shipped_spec(fmu_dir, tmp_path, capsys):
    status = cli.main(["robustness", "--n", "4", "--spec", "phantom", "--out", str(tmp_path), "--workers", "2",
                       "--fmus", str(fmu_dir)])
    out = capsys.readouterr().out.strip().splitlines()
    assert status == 0
    assert out[0] == "| metric | phantom median | phantom 95th pct |" and out[2] == "| runs | 4 (0 failed) |  |"
    assert (tmp_path / "phantom" / TABLE_FILE).exists() and (tmp_path / "phantom" / "report.html").exists()
    table = pq.read_table(tmp_path / "phantom" / TABLE_FILE)
    assert table.column("duration_s").to_pylist() == [30.0] * 4
    assert len(set(table.column("plant.respiration.frequency").to_pylist())) == 4


@pytest.mark.slow
def test_the_embedded_workers_leave_sigint_to_the_client(client):
    """A terminal's Ctrl-C goes to the whole process group: workers keep it blocked (each would
    print a traceback), the client alone stops the sweep, and its own main thread gets it."""
    masks = client.run(signal.pthread_sigmask, signal.SIG_BLOCK, [])
    assert len(masks) == 2 and all(signal.SIGINT in mask for mask in masks.values()), masks
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def sigint_to_self(*_, **__) -> None:
    """SIGINT to this process, then a wait as a run would: an ignored SIGINT lets it go on."""
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(100):
        time.sleep(0.01)  # the handler raises KeyboardInterrupt between two of these
    raise AssertionError("the SIGINT was ignored: the sweep would have gone on to its end and exit 0")


@pytest.mark.parametrize("command, where, message", [
    ("sweep", "runs", "heartlander sweep: interrupted: 0 of 3 runs kept in {out}/runs; the same command resumes"),
    ("sweep", "setup", "heartlander sweep: interrupted"),
    ("robustness", "runs", "heartlander robustness: interrupted: 0 of 3 runs kept in {out}/phantom/runs; "
                           "the same command resumes"),
])
def test_sigint_ends_a_sweep_with_one_line_and_130_even_when_inherited_ignored(fmu_dir, tmp_path, capsys,
                                                                               monkeypatch, command, where, message):
    monkeypatch.setattr(*((sweep_runner, "run_sweep") if where == "runs" else (cli, "_sweep_of")), sigint_to_self)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        arguments = ["sweep", "crawl"] if command == "sweep" else ["robustness", "--spec", "phantom"]
        status = cli.main([*arguments, "--n", "3", "--out", str(tmp_path), "--fmus", str(fmu_dir)])
        restored = signal.getsignal(signal.SIGINT)
    except KeyboardInterrupt:  # (would stop pytest itself)
        pytest.fail("KeyboardInterrupt escaped heartlander's main")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert status == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == message.format(out=tmp_path)
    assert restored is signal.SIG_IGN, "the inherited disposition is put back"


def test_a_failed_step_is_kept_as_inf_in_the_run_table_and_its_pooling():
    import pyarrow as pa

    from orchestration.sweeps.report import column_values
    from orchestration.sweeps.table import row_of
    metrics = {"ekf_step_lags_s": [0.001, None], "ekf_max_step_lag_s": None, "ekf_failed_steps": 1}
    row = row_of(0, {}, metrics, 1.0, None)
    assert row["ekf_step_lags_s"] == [0.001, math.inf] and row["ekf_max_step_lag_s"] == math.inf
    table = pa.Table.from_pylist([row, {**row_of(1, {}, {"ekf_step_lags_s": [0.002], "ekf_max_step_lag_s": 0.002,
                                                         "ekf_failed_steps": 0}, 1.0, None)}])
    pooled = column_values(table, "ekf_step_lags_s")
    assert sorted(pooled.tolist()) == [0.001, 0.002, math.inf], "no failed step dropped"
    assert sorted(column_values(table, "ekf_max_step_lag_s").tolist()) == [0.002, math.inf]
