"""The porcine goals on the test bed's porcine preset (the shipped `porcine` scenario:
physiological heartbeat, per-axis offsets, R-R readout, R-wave events, 7 % variability,
a tracker noisier than the estimator assumes, synchronized steps), and the beat clock that
meets them (estimator_fmu.beat_clock; docs/estimator-adaptive.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import DT, shipped_run, shipped_scenario

from estimator_fmu.beat_clock import BeatClock
from estimator_fmu.synchronizer import Arc, Synchronizer
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import load

DELAY = 0.06


def porcine_scenario(seconds: float, seed: int, estimator: dict | None = None) -> dict:
    return shipped_scenario("porcine", seconds, seed, estimator)


@pytest.fixture(scope="module")
def core_records() -> dict[int, tuple[dict, dict]]:
    return {seed: shipped_run("porcine", 60.0, seed) for seed in (1, 2, 3)}


@pytest.fixture(scope="module")
def core_runs(core_records) -> dict[int, dict]:
    return {seed: metrics for seed, (_, metrics) in core_records.items()}


@pytest.mark.slow
def test_porcine_phases_meet_the_goals_in_the_core_loop(core_runs):
    for seed, metrics in core_runs.items():
        assert metrics["cardiac_phase_error"] <= 0.03, (seed, metrics["cardiac_phase_error"])
        assert metrics["resp_phase_error"] <= 0.02, (seed, metrics["resp_phase_error"])


@pytest.mark.slow
def test_porcine_onsets_land_in_both_windows_in_the_core_loop(core_runs):
    onsets = sum(metrics["onsets"] for metrics in core_runs.values())
    assert onsets >= 40
    for seed, metrics in core_runs.items():
        assert metrics["resp_window_share"] >= 0.95, (seed, metrics["resp_window_share"])
        assert metrics["cardiac_window_share"] >= 0.93, (seed, metrics["cardiac_window_share"])


@pytest.mark.slow
def test_E_is_within_1_mm_after_2_5_s_on_every_seed_in_the_core_loop(core_runs):
    """Until the robot first moves; seeds 4-8 over the first 6 s (the first step starts later)."""
    settling = {seed: metrics["E_settling_1mm_s"] for seed, metrics in core_runs.items()}
    settling.update({seed: porcine_scenario(6.0, seed)["E_settling_1mm_s"] for seed in range(4, 9)})
    assert all(s is not None and s <= 2.5 for s in settling.values()), settling


@pytest.mark.slow
def test_heart_rate_est_is_the_current_beats_rate_on_the_porcine_heart(core_records):
    """With the R-R readout the filter's rate is the last beat's, 9.1-9.8 % off the current
    one (seeds 1-3, after 10 s); the beat clock's is 5.1-6.7 % off."""
    for seed, (r, _) in core_records.items():
        late = r["time"] > 10.0
        error = np.abs(r["heart_rate_est"][late] / r["truth.heart_rate"][late] - 1.0).mean()
        assert error <= 0.075, (seed, error)


@pytest.mark.slow
def test_the_beat_clock_beats_the_offset_of_the_fourier_phase():
    """The same loop with the cardiac phase from the Fourier phase less the offset learned at
    the R waves (`beat_clock` off): the clock is what meets the goal."""
    before = porcine_scenario(30.0, 1, {"beat_clock": False})
    after = porcine_scenario(30.0, 1)
    assert before["cardiac_phase_error"] > 0.03 and before["cardiac_window_share"] < 0.93
    assert after["cardiac_phase_error"] < 0.7 * before["cardiac_phase_error"]
    assert after["cardiac_window_share"] >= 0.93


@pytest.fixture(scope="module")
def fmu_run(fmu_dir, tmp_path_factory) -> dict:
    summary = run_scenario(load("porcine", fmu_paths(fmu_dir)), fmu_dir, tmp_path_factory.mktemp("porcine-goals"),
                           show_progress=False)
    assert summary["error"] is None, summary["error"]
    return summary["metrics"]


@pytest.mark.slow
def test_the_shipped_porcine_scenario_meets_the_goals_through_the_fmus(fmu_run):
    assert fmu_run["duration_s"] >= 119.0 and fmu_run["onsets"] >= 30
    assert fmu_run["cardiac_phase_error"] <= 0.03
    assert fmu_run["resp_phase_error"] <= 0.02
    assert fmu_run["resp_window_share"] >= 0.95
    assert fmu_run["cardiac_window_share"] >= 0.93
    assert fmu_run["E_settling_1mm_s"] is not None and fmu_run["E_settling_1mm_s"] <= 2.5


# --- the beat clock ---------------------------------------------------------------------------

def drive(clock: BeatClock, r_waves: list[float], until: float, readout: float = 0.0) -> list[tuple[float, float]]:
    """Step the clock at DT with R waves at the given times; (output time, phase) per step."""
    phases, k = [], 0
    for i in range(int(round(until / DT))):
        t = i * DT  # the sample: R waves in (t - DT, t]
        level = any(t - DT < r <= t for r in r_waves)
        clock.step(level, True, DT, DT, readout)
        k += level
        if clock.live:
            phases.append((t + DT, clock.phase(lag=DT)))
    return phases


def truth(t: float, r_waves: list[float]) -> float:
    """theta_c: 0 at R + DELAY, uniform in time to the next R + DELAY."""
    ends = [r + DELAY for r in r_waves]
    start = max(e for e in ends if e <= t)
    following = min(e for e in ends if e > t)
    return (t - start) / (following - start)


def test_a_steady_heart_is_timed_to_within_the_step():
    r_waves = [0.3 + k / 1.3 + 0.004 for k in range(40)]  # within a step, not on its edge
    phases = drive(BeatClock(DELAY), r_waves, 25.0)
    # after WINDOW / 2 beats, when the first beats' prior spread has faded
    errors = [abs((p - truth(t, r_waves) + 0.5) % 1.0 - 0.5) for t, p in phases if t > 15.0]
    assert np.mean(errors) < 0.5 * DT * 1.3  # the R wave's place within its step: half a step at most
    assert max(errors) < 0.015


def test_a_long_beat_approaches_its_end_without_wrapping():
    clock = BeatClock(DELAY)
    r_waves = [0.3 + 0.6 * k for k in range(12)]
    drive(clock, r_waves, r_waves[-1] + 0.05)
    late = []
    for _ in range(int(0.6 / DT)):  # the next R wave is late: a beat twice as long
        clock.step(False, True, DT, DT)
        late.append(clock.phase(lag=DT))
    assert all(b >= a for a, b in zip(late, late[1:])), "the phase runs on"
    assert 0.9 < late[-1] < 1.0


def test_a_premature_beat_predicts_its_compensatory_pause_and_a_spurious_r_wave_is_no_beat():
    clock = BeatClock(DELAY)
    r_waves = [0.3 + 0.6 * k for k in range(20)]
    drive(clock, r_waves + [r_waves[-1] + 0.39], r_waves[-1] + 0.45)  # a premature beat: 0.65 of one
    assert clock.predicted == pytest.approx(2 * 0.6 - 0.39, abs=0.02)
    spurious = BeatClock(DELAY)
    drive(spurious, r_waves + [r_waves[-1] + 0.2], r_waves[-1] + 0.3)  # a T wave a third into the beat
    assert spurious.last_length == pytest.approx(0.6, abs=DT) and spurious.since > 0.2


def test_the_clock_starts_from_the_first_r_wave_with_the_readout_and_stops_without_r_waves():
    clock = BeatClock(DELAY)
    phases = drive(clock, [0.5], 0.9, readout=1.25)
    assert phases and phases[0][0] == pytest.approx(0.5 + DT)  # live from the output after the R wave
    assert phases[-1][1] == pytest.approx((0.9 - 0.495 - DELAY) * 1.25, abs=0.01)
    drive(clock, [], 2.0)
    assert not clock.live


def test_the_synchronizer_keeps_the_phase_spread_inside_the_cardiac_window():
    sync = Synchronizer(Arc(0.0, 1.0), Arc(0.17, 0.5), 0.0, 0.03, True)
    assert sync.permitted(0.5, 0.6, 0.3, 1.5) and not sync.permitted(0.5, 0.6, 0.3, 1.5, cardiac_spread=0.07)
    assert sync.permitted(0.5, 0.25, 0.3, 1.5, cardiac_spread=0.07)
    assert math.isclose(sync.cardiac.start, 0.2) and math.isclose(sync.cardiac.length, 0.44)


def test_a_step_of_the_rate_is_a_new_rhythm_after_three_beats():
    clock = BeatClock(DELAY)
    r_waves = [0.3 + 0.6 * k for k in range(20)]
    r_waves += [r_waves[-1] + 0.8 * k for k in range(1, 5)]  # the rate falls by a quarter
    drive(clock, r_waves, r_waves[-1] + 0.05)
    assert clock.predicted == pytest.approx(0.8, abs=0.02)


def test_the_clocks_rate_is_the_last_beats_until_its_end_diastole_then_this_ones():
    clock = BeatClock(DELAY)
    r_waves = [0.3 + 0.6 * k for k in range(20)] + [0.3 + 0.6 * 19 + 0.7]  # the last beat is long
    drive(clock, r_waves, r_waves[-1] + 0.03)  # within the delay: the long beat ends at R + DELAY
    assert clock.since < DELAY and clock.rate() == pytest.approx(1.0 / clock.last_length)
    assert clock.last_length == pytest.approx(0.7, abs=DT)
    drive(clock, [], 0.2)  # past end-diastole: the new beat, predicted from the beats before
    assert clock.since > DELAY and clock.rate() == pytest.approx(1.0 / clock.predicted)
    assert 1.0 / 0.7 < clock.rate() < 1.0 / 0.6 + 0.01
    drive(clock, [], 0.6)  # beyond its predicted length: at most 1 / the time since its R wave
    assert clock.rate() == pytest.approx(1.0 / clock.since)


def test_a_steady_hearts_smaller_step_of_the_rate_is_a_new_rhythm_after_three_beats():
    """A 20 % rise of a steady heart's rate shortens its beats by 17 %, within OUTLIER: far
    beyond its spread, it is a new rhythm all the same; on a heart whose beats vary by 7 % it
    is not (those beats are a run of short ones)."""
    steady = BeatClock(DELAY)
    r_waves = [0.3 + 0.6 * k for k in range(20)]
    r_waves += [r_waves[-1] + 0.5 * k for k in range(1, 5)]
    drive(steady, r_waves, r_waves[-1] + 0.05)
    assert steady.predicted == pytest.approx(0.5, abs=0.01)
    varied = BeatClock(DELAY)
    rng = np.random.default_rng(3)
    lengths = 0.6 * (1.0 + 0.07 * rng.standard_normal(24))
    r_waves = list(0.3 + np.concatenate([[0.0], np.cumsum(lengths)]))
    r_waves += [r_waves[-1] + 0.5 * k for k in range(1, 4)]
    drive(varied, r_waves, r_waves[-1] + 0.05)
    assert len(varied.lengths) > 20  # the older beats are kept
