"""Rates from the motion (estimator_fmu.motion_rates), the goals of benchmarks/motion_rates.py:
heart_rate_est without readouts on the in vivo record and the porcine test bed, never a half or a
double, and readouts fused with the motion."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import motion_rates as bench

from estimator_fmu.motion_rates import MotionRates
from estimator_fmu.parameters import EstimatorParameters


@pytest.mark.parametrize("point", range(4))
def test_in_vivo_heart_rate_without_readouts_is_within_3_percent_after_10_s(point):
    row = bench.invivo_row(point)
    assert row["distance"] <= bench.GOAL
    assert row["octave"] == 0


@pytest.mark.parametrize("point", [0, 3])
def test_in_vivo_with_readouts_the_readout_chooses_the_beats_per_period(point):
    row = bench.invivo_row(point, readouts=bench.INVIVO_READOUTS)
    assert row["distance"] <= bench.GOAL and row["octave"] == 0


def test_a_readout_the_motion_contradicts_loses_weight():
    # the in vivo heart beats at 1.66-1.73 Hz (its motion at half that); a readout of 1.5 Hz
    # pulls heart_rate_est toward itself only part of the way
    rates = [bench.invivo_row(p, readouts={**bench.INVIVO_READOUTS, "heart_rate": 1.5})["mean"] for p in range(4)]
    assert min(rates) > 1.58
    record = bench.read(bench.INVIVO)
    agreeing = bench.heart_rate_est(record.point(0), record.frame_step, bench.parameters(), bench.INVIVO_READOUTS)
    assert np.abs(agreeing[250:] / 1.695 - 1.0).max() < 0.005  # one it confirms keeps its weight


@pytest.mark.parametrize("frame_step", [0.04, pytest.param(0.01, marks=pytest.mark.slow)])
@pytest.mark.parametrize("seed", [1, 2, 3, 4, pytest.param(5, marks=pytest.mark.slow), pytest.param(6, marks=pytest.mark.slow),
                                  pytest.param(7, marks=pytest.mark.slow), pytest.param(8, marks=pytest.mark.slow)])
def test_porcine_heart_rate_without_readouts_is_within_3_percent_on_average(seed, frame_step):
    row = bench.porcine_row(seed, frame_step)
    assert row["mean"] <= bench.GOAL
    assert row["octave"] == 0
    # sample by sample it is no closer than the heart's own beat-to-beat spread allows
    assert row["sample"] <= row["spread"] + 0.02


def test_a_pitch_below_the_heart_min_rate_is_reported_as_a_beat_pair():
    rates = MotionRates(EstimatorParameters())
    rates.smoothed = 0.86
    assert rates.heart_rate(0.86, read=False) == pytest.approx(1.72)
    rates.smoothed = 1.2
    assert rates.heart_rate(1.3, read=False) == pytest.approx(1.2)
    rates.beat_ratio = 2
    assert rates.heart_rate(0.85, read=True) == pytest.approx(1.7)  # with a readout: k w


def test_heart_rate_std_is_the_pitch_peaks_half_width():
    rates = MotionRates(EstimatorParameters())
    tracker = rates.trackers[1]
    tracker.estimate, rates.smoothed = (0.86, 0.04), 0.86
    assert rates.heart_rate_std(0.001, read=False) == pytest.approx(1.72 * 0.08)  # the peak's half-width
    tracker.estimate = (0.86, 0.001)
    assert rates.heart_rate_std(0.001, read=False) == pytest.approx(1.72 * 0.01)  # the floor, pitch.precision
    rates.beat_ratio = 2
    assert rates.heart_rate_std(0.003, read=True) == pytest.approx(0.006)


def test_heart_rate_std_without_readouts_covers_the_porcine_hearts_beats():
    """Against the beat-to-beat truth after 10 s: most samples within 2 standard deviations."""
    from research.nonperiodic.records import porcine
    track = porcine(range(1, 2), 0.04)[0]
    inputs = {**{n: bench.INPUT_STARTS[n] for n in bench.INPUT_NAMES}, **bench.STILL_NO_READOUTS}
    inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track.z[0].tolist()))
    estimator = bench.Estimator(bench.parameters(), inputs)
    z = []
    for k in range(len(track.z) - 1):
        inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track.z[k].tolist()))
        estimator.step(inputs, 0.04)
        if k >= 250:
            out = estimator.outputs
            z.append(abs(out["heart_rate_est"] - track.heart_rate[k + 1]) / out["heart_rate_std"])
    assert np.mean(np.array(z) <= 2.0) >= 0.85


def test_the_in_vivo_series_fundamental_is_the_motions():
    """The filter's cardiac fundamental follows the motion's 0.86 Hz pitch, not the 1.72 Hz line."""
    record = bench.read(bench.INVIVO)
    track = record.point(1)
    inputs = {**{n: bench.INPUT_STARTS[n] for n in bench.INPUT_NAMES}, **bench.STILL_NO_READOUTS}
    inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[0].tolist()))
    estimator = bench.Estimator(bench.parameters(), inputs)
    fundamentals = []
    for k in range(len(track) - 1):
        inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[k].tolist()))
        estimator.step(inputs, record.frame_step)
        if k >= 250:
            fundamentals.append(estimator.ekf.frequencies.omega[1] / (2 * np.pi))
    assert 0.74 <= min(fundamentals) and max(fundamentals) <= 0.97
    assert estimator.motion_rates.smoothed < 1.0 < estimator.outputs["heart_rate_est"]


def test_a_step_that_differs_by_rounding_keeps_the_trackers():
    from estimator_fmu.ekf import FourierEKF
    rates = MotionRates(EstimatorParameters())
    ekf = FourierEKF(EstimatorParameters(), np.zeros(3), [1.0, 0.0, 0.0, 0.0], [0.25, 1.16])
    for k in range(10):
        rates.step(ekf, [0.1 * k, 0.0, 0.0], (0.0, 0.0, 0.0), [False, False], 0.01 + (1e-17 if k % 2 else -1e-17) + 1e-15 * k)
    cardiac = rates.trackers[1]
    assert cardiac.count == 2 and cardiac.held == 2  # ten samples in blocks of four, none forgotten
