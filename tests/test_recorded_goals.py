"""Issue 22's yardstick: the scores by lead on synthetic signals whose answer is known, the in
vivo record as shipped, the porcine test bed's 25 fps track, and, slow, the goals themselves as
benchmarks/recorded_motion.py measures them through the estimator FMU."""
from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestration.analysis import predictors as p
from orchestration.analysis import recorded_goals as scoring
from orchestration.runs import plant_record, replay
from orchestration.runs.recorded_motion import DATA, convert, read
from orchestration.runs.scenarios import Scenario

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import recorded_motion as bench  # noqa: E402 - the benchmark, from its folder

INVIVO = DATA.parent / "heart-invivo-stereo-600.csv"
INVIVO_MAT = ROOT.parent / "shared" / "data" / "heart-invivo-stereo-600.mat"


def sinusoid_track(n: int = 600) -> np.ndarray:
    k = np.arange(n)
    return np.column_stack([50 + 2 * np.sin(0.37 * k + 0.4), -3 + np.cos(0.21 * k), 1 + 0.5 * np.sin(0.9 * k)])


def noisy_track(n: int = 600, seed: int = 5) -> np.ndarray:
    return sinusoid_track(n) + np.random.default_rng(seed).normal(0.0, 0.2, (n, 3))


# --- scores by lead ----------------------------------------------------------------------------

def test_hold_at_a_lead_is_the_frame_that_many_before():
    z = noisy_track(50)
    for lead in (1, 3, 5):
        held = p.hold_lead(z, lead)
        assert np.array_equal(held[lead:], z[:-lead]) and np.array_equal(held[:lead], np.tile(z[0], (lead, 1)))
    assert np.array_equal(p.hold_lead(z, 1)[40:], p.hold_one_frame(z, 40))


@pytest.mark.parametrize("lead", [1, 3, 5])
def test_ar_fitted_directly_for_a_lead_predicts_a_sinusoid_exactly(lead):
    # a sinusoid is a linear function of any two of its past samples: an AR(2) fitted for the lead
    z = sinusoid_track()
    assert p.lead_rms(z, p.ar_direct(z, lead, 480, order=2), 480) < 1e-8
    assert p.lead_rms(z, p.hold_lead(z, lead), 480) > 0.1


@pytest.mark.parametrize("lead", [1, 3])
def test_ar_direct_is_the_least_squares_fit_written_out(lead):
    z, order, split = noisy_track(), 4, 480
    for j in range(3):
        x = z[:, j]
        targets = range(lead + order - 1, len(x))
        rows = np.array([[x[k - lead - i] for i in range(order)] + [1.0] for k in targets])
        fitted = np.array([k < split for k in targets])
        a = np.linalg.lstsq(rows[fitted], x[lead + order - 1:][fitted], rcond=None)[0]
        assert np.allclose(p.ar_direct(z, lead, split, order)[lead + order - 1:, j], rows @ a, rtol=0, atol=1e-9)


def test_ar_direct_is_fitted_on_the_frames_before_the_split_only():
    z = noisy_track()
    changed = z.copy()
    changed[520:] += np.random.default_rng(9).normal(0.0, 3.0, changed[520:].shape)
    for lead in (1, 3, 5):
        # rows whose lags all lie before frame 520 predict the same: the coefficients did not move
        assert np.array_equal(p.ar_direct(z, lead, 480)[:520 + lead], p.ar_direct(changed, lead, 480)[:520 + lead])
        assert not np.allclose(p.ar_direct(z, lead, 560)[:520], p.ar_direct(changed, lead, 560)[:520])


@pytest.mark.parametrize("lead", [1, 3, 5])
def test_a_predictor_one_frame_late_scores_exactly_as_hold(lead):
    """Replay row k has seen frames up to k - 1: a 'filter' that outputs the last frame it saw, at
    any horizon, scores as holding the last frame L frames; one that outputs the frame its horizon
    names scores zero. A one-frame slip in the alignment would fail both."""
    z = noisy_track()
    last_seen = np.vstack([z[:1], z[:-1]])  # replay row k: frame k - 1
    assert p.lead_rms(z, p.from_replay(last_seen, lead), 480) == p.lead_rms(z, p.hold_lead(z, lead), 480)
    oracle = np.vstack([z[lead - 1:], np.tile(z[-1], (lead - 1, 1))])  # row k: frame k + lead - 1
    assert p.lead_rms(z, p.from_replay(oracle, lead), 480) == 0.0


def test_the_fmus_row_k_has_seen_frames_up_to_k_minus_1(estimator_fmu):
    """The layout from_replay assumes, through FMI: a frame changed at k first shows in row k + 1."""
    scenario = Scenario(name="point 0", kind="replay", duration=2.36, step_size=0.04,
                        replay={"file": INVIVO.name, "point": 0})
    inputs = replay.replay_inputs(scenario, bench.input_names(estimator_fmu))
    changed = replay.ReplayInputs(inputs.time, dict(inputs.columns))
    changed.columns["tracker.x"] = inputs.columns["tracker.x"].copy()
    changed.columns["tracker.x"][40] += 1.0
    runs = [bench.run_replay(estimator_fmu, i, 0.08) for i in (inputs, changed)]
    for output in ("F", "F_ahead"):
        same, moved = runs[0][output], runs[1][output]
        assert np.array_equal(same[:41], moved[:41]) and not np.allclose(same[41], moved[41]), output


def test_rates_are_scored_against_an_interval_and_a_truth():
    rate = np.full(600, 1.70)
    assert scoring.rate_scores(rate, (1.66, 1.73))["error"] == 0.0
    assert scoring.rate_scores(np.full(600, 1.60), (1.66, 1.73))["error"] == pytest.approx(0.06 / 1.66)
    truth = np.linspace(1.4, 1.6, 600)
    scored = scoring.rate_scores(truth * 1.02, truth)
    assert scored["error"] == pytest.approx(0.02) and not scored["octave"]


def test_a_half_rate_held_is_an_octave_error_and_a_beat_late_is_not():
    truth = np.full(750, 1.5)
    assert scoring.rate_scores(np.full(750, 0.76), truth)["octave"]      # a half, nearer 0.75 than 1.5
    assert not scoring.rate_scores(np.full(750, 1.07), truth)["octave"]  # low, but nearer 1.5 than 0.75
    assert scoring.rate_scores(np.full(750, 3.1), (1.66, 1.73))["octave"]
    beat_late = truth.copy()
    beat_late[400:415] = 3.0  # 0.6 s: one beat
    assert not scoring.rate_scores(beat_late, truth)["octave"]
    beat_late[400:430] = 3.0  # 1.2 s
    assert scoring.rate_scores(beat_late, truth)["octave"]


# --- the goals' verdicts read the scores -------------------------------------------------------

def passing_scores() -> list[dict]:
    def run(ratio):
        return {"F": {}, "to_hold": {1: 0.5, 3: 0.5, 5: 0.5}, "to_ar": {1: ratio, 3: ratio, 5: ratio},
                "rate": {"error": 0.01, "min_hz": 1.6, "max_hz": 1.7, "octave": False, "truth_spread": 0.05}, "rejected": 0.005, "E_rms": 0.05}
    return [{"record": record, "track": f"{record} {k}", "no readouts": run(0.8), "readouts": run(0.8)}
            for record in ("phantom", "in vivo", "porcine") for k in range(2)]


def verdicts(scores) -> dict[str, bool]:
    return {g["id"]: g["pass"] for g in scoring.goals(scores)}


def test_every_goal_passes_on_passing_scores_and_fails_on_its_own_number():
    assert all(verdicts(passing_scores()).values())
    changes = {  # (record, case, path, value) -> the goal that must fail
        ("in vivo", "no readouts", ("to_hold", 1), 1.0): "invivo_one_frame",
        ("in vivo", "readouts", ("to_ar", 1), 1.11): "invivo_readouts_one_frame",
        ("in vivo", "no readouts", ("to_ar", 3), 1.01): "invivo_ahead_0.12",
        ("in vivo", "readouts", ("to_ar", 5), 1.01): "invivo_readouts_ahead_0.2",
        ("porcine", "no readouts", ("rate", "error"), 0.031): "porcine_rate",
        ("porcine", "no readouts", ("to_ar", 1), 1.11): "porcine_one_frame",
        ("in vivo", "no readouts", ("rate", "error"), 0.031): "invivo_rate",
        ("porcine", "readouts", ("rate", "octave"), True): "no_octave",
        ("in vivo", "readouts", ("rejected",), 0.011): "invivo_rejected",
        ("phantom", "readouts", ("rejected",), 0.011): "phantom_rejected",
        ("phantom", "no readouts", ("to_hold", 1), 0.91): "phantom_one_frame",
        ("in vivo", "readouts", ("E_rms",), 0.11): "invivo_E",
    }
    for (record, case, path, value), goal in changes.items():
        scores = copy.deepcopy(passing_scores())
        target = next(s for s in scores if s["record"] == record)[case]
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
        failed = {name for name, ok in verdicts(scores).items() if not ok}
        assert failed == {goal}, (goal, failed)


# --- the records -------------------------------------------------------------------------------

def test_the_in_vivo_record_ships_with_its_notice():
    record = read(INVIVO)
    assert record.points.shape == (4, 600, 3) and np.allclose(np.diff(record.time), 0.04, atol=1e-9)
    notice = (DATA.parent / "LICENSE-heart-invivo-stereo").read_text()
    assert notice.startswith("MIT License") and "Copyright (c) 2022 oww-file" in notice
    readme = (DATA.parent / "README-heart-invivo-stereo.md").read_text()
    assert all(word in readme for word in ("oww-file/ST-GRU", "MIT", "LICENSE-heart-invivo-stereo", "600 frames"))
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert {"data/*.csv", "data/*.md", "data/LICENSE-*"} <= set(patterns["orchestration.runs"])


@pytest.mark.skipif(not INVIVO_MAT.exists(), reason="the original MATLAB file is not on this machine")
def test_the_in_vivo_conversion_regenerates_the_shipped_file(tmp_path):
    assert convert(INVIVO_MAT, tmp_path / "again.csv").read_bytes() == INVIVO.read_bytes()


def test_the_in_vivo_baselines_are_the_data_readmes():
    # ../shared/data/README.md: one frame ahead on frames 480-599, hold 0.654, 0.557, 0.584, 0.497
    # and AR(12) fitted on 0-479 0.629, 0.514, 0.532, 0.449 mm
    record = read(INVIVO)
    for k, (hold, ar) in enumerate([(0.654, 0.629), (0.557, 0.514), (0.584, 0.532), (0.497, 0.449)]):
        z = record.point(k)
        assert p.lead_rms(z, p.hold_lead(z, 1), 480) == pytest.approx(hold, abs=5e-4)
        assert p.lead_rms(z, p.ar_direct(z, 1, 480), 480) == pytest.approx(ar, abs=5e-4)


def test_the_in_vivo_direct_ar_ahead_is_what_the_issue_says_of_it():
    # issue 22: on frames 480-599, AR(12) fitted directly for 0.12 and 0.2 s is 0.75-0.9 x holding
    # the last frame as long (measured 0.744-0.863: the issue's range, rounded)
    record = read(INVIVO)
    ratios = [p.lead_rms(z, p.ar_direct(z, lead, 480), 480) / p.lead_rms(z, p.hold_lead(z, lead), 480)
              for z in record.points for lead in (3, 5)]
    assert 0.74 <= min(ratios) and max(ratios) <= 0.90, ratios


@pytest.fixture(scope="module")
def porcine_seed1(plant_fmu):
    return plant_record.sample(plant_fmu, 1)


def test_the_porcine_track_is_seeded_and_reproducible(plant_fmu, porcine_seed1):
    track = porcine_seed1
    assert track.z.shape == (750, 3) and np.allclose(np.diff(track.time), 0.04, atol=1e-12)
    again = plant_record.sample(plant_fmu, 1)
    assert np.array_equal(again.z, track.z) and np.array_equal(again.heart_rate, track.heart_rate)
    other = plant_record.sample(plant_fmu, 2, seconds=4.0)
    assert not np.allclose(other.truth_F, track.truth_F[:100])
    noise = track.z - track.truth_F
    assert 0.09 < noise.std() < 0.11 and abs(noise.mean()) < 0.01


def test_the_porcine_track_is_the_plant_at_25_fps_with_every_event(plant_fmu, porcine_seed1):
    fine = plant_record.sample(plant_fmu, 1, seconds=30.0, frame_step=0.01, noise=0.0)
    assert np.array_equal(fine.truth_F[::4], porcine_seed1.truth_F)  # the same plant, read every 4th step
    assert np.array_equal(fine.heart_rate[::4], porcine_seed1.heart_rate)
    for event in plant_record.EVENTS:
        # frame k (k >= 1) reports the plant steps that ended at its samples 4k - 3 .. 4k
        per_frame = fine.readouts[event][1:4 * 749 + 1].reshape(749, 4).any(axis=1)
        assert per_frame.sum() > 5 and np.array_equal(porcine_seed1.readouts[event][1:], per_frame), event
    assert 1.45 < np.median(porcine_seed1.heart_rate) < 1.55  # porcine.toml's 1.5 Hz heart
    assert plant_record.still_settings()["cardiac.frequency"] == 1.5
    assert not any(name.startswith("operator.") for name in plant_record.still_settings())


def test_a_porcine_replay_carries_the_plants_readouts_or_none(estimator_fmu, porcine_seed1):
    names = bench.input_names(estimator_fmu)
    with_readouts = plant_record.replay_inputs(porcine_seed1, names, True).columns
    without = plant_record.replay_inputs(porcine_seed1, names, False).columns
    assert np.array_equal(with_readouts["ecg.r_wave"], porcine_seed1.readouts["ecg.r_wave"])
    assert np.all(without["ecg.valid"] == 0) and np.all(without["ventilator.valid"] == 0)
    assert "ecg.r_wave" not in without  # the FMU's start value: false
    assert np.array_equal(with_readouts["tracker.y"], porcine_seed1.z[:, 1])


# --- the goals, through the estimator FMU ------------------------------------------------------

# Goals today's estimator misses, with what the benchmark measured on it (benchmarks/recorded_motion.py).
MISSED = {
    "invivo_one_frame": "x hold 1.854-2.782, x AR(12) 1.945-3.053",
    "invivo_ahead_0.12": "x AR(12) 1.317-1.944",
    "invivo_ahead_0.2": "x AR(12) 1.137-1.594",
    "invivo_readouts_one_frame": "x hold 2.056-2.556, x AR(12) 2.139-2.804",
    "invivo_readouts_ahead_0.12": "x AR(12) 1.475-1.621",
    "invivo_readouts_ahead_0.2": "x AR(12) 1.255-1.357",
    "porcine_rate": "14.4-23.8 % from truth.heart_rate, heart_rate_est 1.072-1.572 Hz (1.16 Hz start)",
    "porcine_one_frame": "x AR(12) 1.635-2.945",
    "invivo_rate": "43.9-54.4 % from 1.66-1.73 Hz, 0.697-1.160 Hz (half the rate)",
    "no_octave": "9 of 32 runs: in vivo points 0-3 and porcine seeds 2, 4, 6, 7, 8, without readouts",
    "invivo_rejected": "0.00-2.33 % of frames",
    "phantom_rejected": "0.00-1.07 % of frames",
    "invivo_E": "0.075-0.494 mm (0.494 on point 1 without readouts, 0.075-0.093 elsewhere)",
}
GOALS = [*MISSED, "phantom_one_frame"]


@pytest.fixture(scope="module")
def measured(fmu_dir) -> dict[str, dict]:
    result = bench.records(fmu_dir, bench.PORCINE_SEEDS, jobs=2)
    return {g["id"]: g for g in result["goals"]}


@pytest.mark.slow
@pytest.mark.parametrize("goal", [
    pytest.param(g, marks=pytest.mark.xfail(strict=True, reason=f"today's estimator: {MISSED[g]}")) if g in MISSED
    else g for g in GOALS])
def test_goal(measured, goal):
    assert set(measured) == set(GOALS)
    assert measured[goal]["pass"], f"{measured[goal]['goal']}: {measured[goal]['measured']}"


@pytest.mark.slow
def test_the_benchmark_quick_writes_its_json_and_strict_fails_on_a_goal(fmu_dir, tmp_path):
    def run(*extra):
        return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "recorded_motion.py"), "--fmus", str(fmu_dir),
                               "--quick", "--json", str(tmp_path / "r.json"), *extra], capture_output=True, text=True)
    done = run()
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["quick"] and result["records"]["porcine_seeds"] == [1, 2]
    failing = [g for g in result["records"]["goals"] if not g["pass"]]
    assert ("FAIL" in done.stdout) == bool(failing) == (not result["passed"])
    assert run("--strict").returncode == (1 if failing else 0)
    bad = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "recorded_motion.py"), "--jobs", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--jobs must be at least 1" in bad.stderr


# --- the docs' tables read the benchmark's JSON ------------------------------------------------

def test_the_docs_tables_show_each_goal_and_track_as_measured(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "docs" / "tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    record = json.loads((tables.RESULTS / "recorded_motion.json").read_text())
    first = record["records"]["goals"][0]
    assert f"| {first['goal']} | {'PASS' if first['pass'] else '**FAIL**'} | {first['measured']} |" \
        in tables.recorded_goals(tables.RESULTS)
    results = tmp_path / "results"
    shutil.copytree(tables.RESULTS, results)
    first["pass"], first["measured"] = not first["pass"], "x AR(12) 0.5-0.6"
    record["records"]["tracks"][0]["no readouts"]["F"]["1"] = 9.876
    (results / "recorded_motion.json").write_text(json.dumps(record))
    assert f"| {first['goal']} | {'PASS' if first['pass'] else '**FAIL**'} | x AR(12) 0.5-0.6 |" \
        in tables.recorded_goals(results)
    assert "| phantom | point 0 | no readouts | 9.876 |" in tables.recorded_records(results)
    assert tables.stale(tables.DOCS, results) == ["recorded-motion.md"]
