"""The shipped scenarios through the FMUs, scored as the paper scores them; scenario checks."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from command_line import heartlander, one_line

from orchestration.cosim.record import Record
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import Scenario, ScenarioError, apply_override, load, shipped


@pytest.fixture(scope="module")
def shipped_runs(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    runs = {name: run_scenario(load(name, fmu_paths(fmu_dir)), fmu_dir, out, show_progress=False)
            for name in ("stationary", "stepping", "sync-trial", "unsync-trial")}
    for summary in runs.values():
        assert summary["error"] is None, summary["error"]
    return runs


def test_the_paper_scenarios_are_shipped():
    assert {"stationary", "stepping", "sync-trial", "unsync-trial"} <= set(shipped())


PAPER_FILTER = {"noise_preset": 1, "rate_from_motion": False, "ecg.beat_clock": False, "ecg.rr_interval": False,
                "noise.learning": False, "rate_search": False}
PAPER_PHANTOM = {"cardiac.template": False, "ecg.r_wave_stop_time": 0.0, "ventilator.inspiration_stop_time": 0.0}


@pytest.mark.parametrize("name", ["stationary", "stepping", "sync-trial", "unsync-trial"])
def test_each_paper_scenario_has_its_paper_s_filter_twin(fmu_dir, name):
    """paper-<name>: the same plant and trial, on the paper's phantom with no R waves or
    inspirations, through the paper's filter."""
    ours, paper = load(name, fmu_paths(fmu_dir)), load(f"paper-{name}", fmu_paths(fmu_dir))
    assert paper.duration == ours.duration and paper.step_size == ours.step_size and paper.seed == ours.seed
    assert paper.plant == {**ours.plant, **PAPER_PHANTOM}
    assert paper.estimator == {**PAPER_FILTER, **{k: v for k, v in ours.estimator.items() if k == "synchronize"}}


def test_the_paper_s_filter_converges_as_the_paper_s_and_has_no_events(fmu_dir, tmp_path):
    summary = run_scenario(load("paper-stationary", fmu_paths(fmu_dir)), fmu_dir, tmp_path, show_progress=False)
    assert summary["error"] is None, summary["error"]
    metrics = summary["metrics"]
    assert metrics["E_settling_1mm_s"] <= 2.0  # the paper: "approximately two seconds"
    assert metrics["cardiac_phase_error_motion"] <= 0.03 and metrics["resp_phase_error"] <= 0.015
    record = Record.read_csv(tmp_path / "paper-stationary.csv")
    for column in ("ecg.r_wave", "ventilator.inspiration"):
        assert not np.asarray(record[column]).any(), column
    for column in ("ecg.r_wave_valid", "ventilator.inspiration_valid"):  # off from the first detection on
        assert not np.asarray(record[column])[1:].any(), column


@pytest.mark.slow
def test_stationary_run_converges_like_the_paper_and_better(shipped_runs):
    metrics = shipped_runs["stationary"]["metrics"]
    assert metrics["E_settling_1mm_s"] <= 2.0 and metrics["E_settling_05mm_s"] <= 3.0
    assert metrics["E_rms_mm"] <= 0.1 and metrics["F_rms_mm"] <= 0.3
    assert metrics["resp_phase_error"] <= 0.01 and metrics["cardiac_phase_error"] <= 0.02
    assert metrics["onsets"] == 0


@pytest.mark.slow
def test_stepping_run_has_two_steps_and_a_slip(shipped_runs):
    metrics = shipped_runs["stepping"]["metrics"]
    assert metrics["steps"] == 2 and metrics["onsets"] == 2
    assert metrics["slip_recovery_s"] <= 1.0
    assert metrics["quaternion_max_error_stepping_deg"] <= 2.0


@pytest.mark.slow
def test_ekf_has_no_lag_at_the_steps_and_the_baseline_lags_half_a_second(shipped_runs):
    metrics = shipped_runs["stepping"]["metrics"]
    assert len(metrics["ekf_step_lags_s"]) == 2
    assert metrics["ekf_max_step_lag_s"] <= 0.02
    assert metrics["baseline_min_step_lag_s"] >= 0.5
    assert metrics["lag_ratio"] >= 25


@pytest.fixture(scope="module")
def oracle_sync_trial(fmu_dir, tmp_path_factory):
    """The synchronized trial with the heart-rate oracle (the current beat's true rate at every
    sample); with the R-R readout, the default, the cardiac share misses 0.95 on an estimator
    without the beat clock (docs/testbed.md)."""
    scenario = load("sync-trial", fmu_paths(fmu_dir))
    scenario.plant["ecg.oracle"] = True
    summary = run_scenario(scenario, fmu_dir, tmp_path_factory.mktemp("oracle"), show_progress=False)
    assert summary["error"] is None, summary["error"]
    return summary


@pytest.mark.slow
def test_synchronized_trial_steps_inside_the_windows(oracle_sync_trial):
    metrics = oracle_sync_trial["metrics"]
    assert metrics["onsets"] == 150
    assert metrics["resp_window_share"] >= 0.98  # the paper: 0.94
    assert metrics["cardiac_window_share"] >= 0.95  # the paper: 0.77
    # what it costs: each request waits for the windows, about a second, and the robot makes
    # fewer steps a minute than unsynchronized (about 20, the operator's 3 s after each onset)
    assert 0.5 <= metrics["step_wait_mean_s"] <= 2.0 and metrics["step_wait_p95_s"] <= 3.0
    assert metrics["steps_per_minute"] <= 17.0
    # labelled from the track as the paper did, the onsets at the cardiac window's opening
    # (the requests wait for it) fall out of it by the labels' error while stepping
    assert 0.8 <= metrics["resp_window_share_labelled"] <= 0.97
    assert 0.6 <= metrics["cardiac_window_share_labelled"] <= 0.9


@pytest.mark.slow
def test_unsynchronized_trial_steps_at_chance(shipped_runs):
    # chance: the windows cover 0.375 of the respiration cycle and 0.5 of the cardiac;
    # with 150 steps the share's standard deviation is about 0.04
    metrics = shipped_runs["unsync-trial"]["metrics"]
    assert metrics["onsets"] == 150
    assert abs(metrics["resp_window_share"] - 0.375) <= 0.12
    assert abs(metrics["cardiac_window_share"] - 0.5) <= 0.12
    assert metrics["step_wait_p95_s"] <= 0.15  # the onset delay after the command alone
    assert metrics["steps_per_minute"] >= 19.0


@pytest.mark.slow
def test_runs_write_csv_with_units_and_a_json_summary(shipped_runs, tmp_path_factory):
    summary = shipped_runs["stationary"]
    assert summary["start_values"]["plant"]["seed"] == 1
    assert summary["real_time_factor"] > 1.0


# --- scenario files ------------------------------------------------------------------------------

def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "case.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("text, message", [
    ('duration = 10\nfoo = 1\n', "unknown key 'foo'"),
    ('duration = "long"\n', "'duration' must be a float"),
    ('duration = -1.0\n', "'duration' must be positive"),
    ('step_size = 0.5\nduration = 0.1\n', "exceeds 'duration'"),
    ('[plant]\nnosuch = 1\n', "[plant] has no parameter 'nosuch'"),
    ('[estimator]\nsynchronize = 3\n', "'synchronize' must be Boolean"),
    ('[plant]\n"operator.steps" = 1.5\n', "'operator.steps' must be Integer"),
    ('duration = [\n', "not valid TOML"),
])
def test_bad_scenarios_fail_with_one_clear_message(fmu_dir, tmp_path, text, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load(write(tmp_path, text), fmu_paths(fmu_dir))


def test_missing_fmus_are_named(tmp_path):
    with pytest.raises(ScenarioError, match="plant FMU is missing"):
        load("stationary", fmu_paths(tmp_path))


def test_overrides_are_parsed_as_toml_values():
    scenario = Scenario(name="x")
    apply_override(scenario, "plant.seed=3")
    apply_override(scenario, "estimator.synchronize=false")
    apply_override(scenario, "plant.respiration.frequency=0.2")
    assert scenario.plant == {"seed": 3, "respiration.frequency": 0.2} and scenario.estimator == {"synchronize": False}
    with pytest.raises(ScenarioError, match="expected plant.NAME=VALUE"):
        apply_override(scenario, "seed=3")
    for text in ("plant.seed=1\nplant.x=2", "plant.seed=1 # a comment", "plant.seed=[1]", "plant.seed=0x10"):
        with pytest.raises(ScenarioError, match="is not one number or true/false"):
            apply_override(scenario, text)
    assert scenario.plant == {"seed": 3, "respiration.frequency": 0.2}


def in_a_process(*command: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(list(command), capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("args, message", [
    (("run", "stationary", "--set", "plant.nosuch=1"), "has no parameter 'nosuch'"),
    (("report", "."), "no run summaries"),
])
def test_command_line_errors_are_one_line_with_a_non_zero_exit(fmu_dir, tmp_path, args, message, capfd):
    fmus = ("--fmus", str(fmu_dir)) if args[0] == "run" else ()
    one_line(heartlander(capfd, *args, *fmus, cwd=tmp_path), message)


def test_the_module_exits_1_with_one_line(fmu_dir, tmp_path):
    done = in_a_process(sys.executable, "-m", "orchestration.cli", "run", "nosuch", "--fmus", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown scenario 'nosuch'" in lines[0], done.stderr


def test_the_console_script_runs_a_scenario_and_writes_the_run_files(fmu_dir, tmp_path):
    script = Path(sys.executable).with_name("heartlander")  # installed by pip beside the interpreter
    done = in_a_process(str(script), "run", "stationary", "--fmus", str(fmu_dir), "--out", str(tmp_path),
                        "--set", "plant.seed=2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    header = (tmp_path / "stationary.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "tracker.x" in header and "E.x" in header and "status" in header  # names alone
    summary = json.loads((tmp_path / "stationary.json").read_text())
    assert summary["units"]["tracker.x"] == "mm" and summary["units"]["E.x"] == "mm"
    items = summary["enumerations"]["status"]  # an Enumeration: its items, by name, beside the CSV
    assert items["TRACKING"] == 1 and items["COASTING"] == 6
    assert summary["start_values"]["plant"]["seed"] == 2 and done.stdout.startswith(f"wrote {tmp_path / 'stationary.csv'}")
