"""The shipped recorded heart motion, its reference predictors and the replay scenario kind."""
from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from orchestration.analysis import predictors as p
from orchestration.runs import replay
from orchestration.runs.recorded_motion import DATA, FRAME_RATE, convert, read
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import ScenarioError, apply_override, load, shipped

ROOT = Path(__file__).resolve().parents[1]
MAT = ROOT.parent / "shared" / "data" / "heart-phantom-stereo.mat"  # the shared data beside the checkout


@pytest.fixture(scope="module")
def record():
    return read()


# --- the shipped data ---------------------------------------------------------------------------

def test_the_record_is_four_points_at_25_fps_with_its_notice(record):
    assert record.points.shape == (4, 750, 3)
    assert np.allclose(np.diff(record.time), 1.0 / FRAME_RATE, atol=1e-9) and record.time[0] == 0.0
    notice = (DATA.parent / "LICENSE-heart-phantom-stereo").read_text()
    assert notice.startswith("MIT License") and "Copyright (c) 2022 oww-file" in notice
    readme = (DATA.parent / "README-heart-phantom-stereo.md").read_text()
    assert "oww-file/ST-GRU" in readme and "MIT" in readme and "25 frames per second" in readme
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["orchestration.runs"]
    assert {"data/*.csv", "data/*.md", "data/LICENSE-*"} <= set(patterns)


@pytest.mark.skipif(not MAT.exists(), reason="the original MATLAB file is not on this machine")
def test_the_conversion_regenerates_the_shipped_file(tmp_path):
    assert convert(MAT, tmp_path / "again.csv").read_bytes() == DATA.read_bytes()


# --- reference predictors against the data README ------------------------------------------------

def test_baselines_reproduce_the_data_readme(record):
    split = p.split_index(len(record.time))
    assert split == 600
    hold, ar, residual = [], [], []
    for k in range(4):
        track, truth = record.point(k), record.point(k)[split:]
        hold.append(p.rms3(p.hold_one_frame(track, split) - truth))
        ar.append(p.rms3(p.ar_one_frame(track, split) - truth))
        fit = p.fit_fourier(record.time, track)
        assert abs(fit.cardiac_hz - 1.49) < 0.005  # the README's heartbeat
        residual.append(p.rms3(track - fit(record.time)))
    # README: hold 0.82-1.19 mm, AR(12) 0.35-0.57 mm (over the four points)
    assert min(hold) == pytest.approx(0.82, abs=0.01) and max(hold) == pytest.approx(1.19, abs=0.01)
    assert min(ar) == pytest.approx(0.35, abs=0.01) and max(ar) == pytest.approx(0.57, abs=0.01)
    # README: Fourier residual 0.36-0.80 mm. With both frequencies fitted the residual can only
    # be lower than at any other frequencies: at most the README's, and above the noise of a
    # frame that the AR(12) leaves (0.35-0.57 mm one frame ahead, noise counted twice there).
    assert all(0.25 <= r <= 0.80 for r in residual), residual
    assert all(r < h for r, h in zip(residual, hold))


def test_ar_predicts_a_pure_ar_process_exactly():
    x = 50.0 + 2.0 * np.sin(0.37 * np.arange(400) + 0.4)  # x_k = 2 cos(0.37) x_(k-1) - x_(k-2) + c
    track = np.column_stack([x, x, x])
    assert p.rms3(p.ar_one_frame(track, 300, order=2) - track[300:]) < 1e-9
    assert p.rms3(p.hold_one_frame(track, 300) - track[300:]) > 1e-6


def test_fourier_fit_finds_known_frequencies():
    t = np.arange(750) / 25.0
    signal = 3 + np.sin(2 * np.pi * 0.27 * t) + 0.8 * np.cos(2 * np.pi * 1.41 * t) + 0.2 * np.sin(4 * np.pi * 1.41 * t)
    fit = p.fit_fourier(t, np.column_stack([signal, -signal, 2 * signal]))
    assert fit.respiration_hz == pytest.approx(0.27, abs=1e-5) and fit.cardiac_hz == pytest.approx(1.41, abs=1e-6)


# --- the replay scenario kind --------------------------------------------------------------------

@pytest.fixture(scope="module")
def replayed(fmu_dir, tmp_path_factory):
    scenario = load("recorded-phantom", fmu_paths(fmu_dir))
    apply_override(scenario, "replay.point=2")
    out = tmp_path_factory.mktemp("replay")
    summary = run_scenario(scenario, fmu_dir, out)
    assert summary["error"] is None, summary["error"]
    from orchestration.cosim.record import Record
    return summary, Record.read_csv(out / "recorded-phantom.csv")


def test_replay_inputs_are_the_recorded_track_frame_by_frame(replayed, record):
    _, run = replayed
    assert len(run.time) == 750
    assert np.allclose(run.time, record.time, atol=1e-9)
    tracker = np.column_stack([run[f"tracker.{a}"] for a in "xyz"])
    assert np.allclose(tracker, record.point(2), rtol=0, atol=1e-6)  # as the FMU reads them back
    still = {"tracker.qw": 1, "tracker.qx": 0, "tracker.qy": 0, "tracker.qz": 0, "drive.vL": 0, "drive.vR": 0,
             "suction.front": 1, "suction.back": 1, "step_request": 0, "tracker.valid": 1,
             "ventilator.valid": 0, "ecg.valid": 0}
    for name, value in still.items():
        assert np.all(run[name] == value), name


def test_replay_scores_one_frame_ahead_against_the_record(replayed, record):
    summary, run = replayed
    metrics = summary["metrics"]
    split = p.split_index(750)
    F = np.column_stack([run[f"F.{a}"] for a in "xyz"])
    assert metrics["F_one_frame_rms_mm"] == pytest.approx(p.rms3(F[split:] - record.point(2)[split:]), rel=1e-6)
    assert metrics["hold_one_frame_rms_mm"] == pytest.approx(1.062, abs=0.001)
    assert metrics["ar12_one_frame_rms_mm"] == pytest.approx(0.490, abs=0.001)
    # F in row k predicts frame k from the frames before it: the filter does better than the
    # last frame, which it would not if the rows were a frame off
    assert metrics["F_one_frame_rms_mm"] < metrics["hold_one_frame_rms_mm"]
    assert summary["kind"] == "replay" and summary["replay"] == {"file": "heart-phantom-stereo.csv", "point": 2}


def test_replay_runs_as_fmpy_simulate_with_an_input_file_does(estimator_fmu, record, tmp_path):
    names = [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]
    scenario = load("recorded-phantom")
    scenario.duration = 4.0
    frames = replay.replay_inputs(scenario, names)
    ours = replay.simulate(estimator_fmu, frames, 0.04)
    booleans = {v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.type == "Boolean"}
    signals = np.zeros(len(frames.time), dtype=[("time", float)] + [(n, bool if n in booleans else float)
                                                                   for n in frames.columns])
    signals["time"] = frames.time
    for name, values in frames.columns.items():
        signals[name] = values
    theirs = simulate_fmu(str(estimator_fmu), stop_time=float(frames.time[-1]), output_interval=0.04, input=signals,
                          output=["F.x", "F.y", "F.z", "status"])
    assert len(theirs) == len(ours.time)
    for name in ("F.x", "F.y", "F.z", "status"):
        assert np.allclose(theirs[name], ours[name], rtol=0, atol=1e-9), name


def test_replay_prediction_ahead_is_scored_against_the_record_later(replayed, record):
    summary, run = replayed
    metrics = summary["metrics"]
    assert metrics["prediction_horizon_s"] == pytest.approx(0.15)
    t, track = record.time, record.point(2)
    ahead = np.column_stack([run[f"F_ahead.{a}"] for a in "xyz"])
    # 0.16 s is four frames: scored against the frame itself
    assert replay.ahead_error(t, track, ahead, 0.16, 600) == pytest.approx(p.rms3(ahead[600:746] - track[604:]))
    assert metrics["F_ahead_rms_mm"] < metrics["hold_ahead_rms_mm"]


# --- scenario checks -----------------------------------------------------------------------------

def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "case.toml"
    path.write_text(text)
    return str(path)


REPLAY = 'kind = "replay"\nstep_size = 0.04\n'


@pytest.mark.parametrize("text, message", [
    ('kind = "open"\n', "'kind' must be one of"),
    ('[replay]\nfile = "x.csv"\n', "[replay] is for kind = \"replay\" only"),
    (REPLAY + '[replay]\npoint = 0\n', "needs 'file'"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\npoint = "one"\n', "'point' must be an int"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\nframes = 3\n', "[replay] has no key 'frames'"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\n[plant]\nseed = 2\n', "a replay has no plant"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\n[inputs]\nnosuch = 1.0\n', "'nosuch' is not an input"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\n[inputs]\n"tracker.x" = 1.0\n', "comes from the recorded file"),
    (REPLAY + '[replay]\nfile = "heart-phantom-stereo.csv"\n[inputs]\n"ecg.valid" = 1.0\n', "'ecg.valid' must be Boolean"),
])
def test_bad_replay_scenarios_fail_with_one_clear_message(fmu_dir, tmp_path, text, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load(write(tmp_path, text), fmu_paths(fmu_dir))


@pytest.mark.parametrize("replay_table, step, message", [
    ('file = "nosuch.csv"\npoint = 0', 0.04, "replay file not found"),
    ('file = "heart-phantom-stereo.csv"\npoint = 7', 0.04, "no columns point7.x/y/z"),
    ('file = "heart-phantom-stereo.csv"', 0.04, "name a [replay] 'point'"),
    ('file = "heart-phantom-stereo.csv"\npoint = 0', 0.01, "is not the frame step"),
])
def test_replay_files_are_checked(fmu_dir, tmp_path, replay_table, step, message):
    scenario = load(write(tmp_path, f'kind = "replay"\nstep_size = {step}\n[replay]\n{replay_table}\n'))
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        run_scenario(scenario, fmu_dir, tmp_path)


def test_scenario_inputs_override_the_defaults(fmu_dir, tmp_path):
    path = write(tmp_path, REPLAY + 'duration = 2.0\n[replay]\nfile = "heart-phantom-stereo.csv"\npoint = 1\n'
                 '[inputs]\n"ecg.valid" = true\nheart_rate = 1.49\n')
    names = [v.name for v in read_model_description(str(fmu_paths(fmu_dir)["estimator"])).modelVariables
             if v.causality == "input"]
    frames = replay.replay_inputs(load(path, fmu_paths(fmu_dir)), names)
    assert len(frames.time) == 51  # 0 .. 2.0 s
    assert np.all(frames.columns["ecg.valid"] == 1.0) and np.all(frames.columns["heart_rate"] == 1.49)
    assert np.all(frames.columns["ventilator.valid"] == 0.0) and "resp_rate" not in frames.columns


def test_overrides_of_a_replay_are_checked():
    scenario = load("recorded-phantom")
    apply_override(scenario, "inputs.ecg.valid=true")
    apply_override(scenario, "estimator.prediction.horizon=0.1")
    assert scenario.inputs == {"ecg.valid": True} and scenario.estimator == {"prediction.horizon": 0.1}
    with pytest.raises(ScenarioError, match="a replay has no plant"):
        apply_override(scenario, "plant.seed=3")
    with pytest.raises(ScenarioError, match=r"\[replay\] 'point' must be an int"):
        apply_override(load("recorded-phantom"), "replay.point=1.5")


def test_replays_are_not_closed_loops():
    assert "recorded-phantom" in shipped("replay") and "recorded-phantom" not in shipped("closed-loop")
    assert set(shipped("closed-loop")) | set(shipped("replay")) == set(shipped())


@pytest.mark.slow
def test_command_line_runs_a_replay_and_rejects_a_bad_point(fmu_dir, tmp_path):
    def heartlander(*args):
        return subprocess.run([sys.executable, "-m", "orchestration.cli", *args, "--fmus", str(fmu_dir)],
                              capture_output=True, text=True, cwd=tmp_path)
    done = heartlander("run", "recorded-phantom", "--out", str(tmp_path), "--set", "replay.point=3")
    assert done.returncode == 0, done.stderr
    assert "F_one_frame_rms_mm" in done.stdout and "F_ahead_rms_mm" in done.stdout
    bad = heartlander("run", "recorded-phantom", "--set", "replay.point=9")
    assert bad.returncode == 1
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "no columns point9.x/y/z" in lines[0], bad.stderr
