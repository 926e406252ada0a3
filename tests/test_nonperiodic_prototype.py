"""The research prototype of research/nonperiodic: its pitch tracker's octave test, its motion
filter's E on a still heart, and its direct predictor on a process it can learn."""
from __future__ import annotations

import math

import numpy as np
import pytest

from research.nonperiodic.direct import DirectPredictor
from research.nonperiodic.motion import MotionFilter, Settings
from research.nonperiodic.pitch import PitchTracker


def track(dt: float, seconds: float, lines: dict[float, float], noise: float = 0.05, seed: int = 1) -> np.ndarray:
    """(N, 3) motion: sum of amplitude * sin(2 pi f t + axis offset) over `lines` {f: amplitude}, plus noise."""
    t = np.arange(int(round(seconds / dt))) * dt
    rng = np.random.default_rng(seed)
    z = np.zeros((len(t), 3))
    for j in range(3):
        for f, a in lines.items():
            z[:, j] += a * np.sin(2 * math.pi * f * t + 0.7 * j + f)
    return z + rng.normal(0.0, noise, z.shape)


def pitch_of(z: np.ndarray, dt: float) -> float:
    tracker = PitchTracker(dt)
    for sample in z:
        tracker.add(sample)
    return tracker.estimate[0]


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_a_strong_second_harmonic_is_not_taken_for_the_rate(dt):
    z = track(dt, 12.0, {1.3: 1.0, 2.6: 1.5, 3.9: 0.5})
    assert pitch_of(z, dt) == pytest.approx(1.3, rel=0.01)


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_a_series_without_its_fundamental_is_never_locked_below_its_lines(dt):
    # 1.3 Hz's harmonics 2-4 without a 1.3 Hz line: the odd lines of 1.3 Hz are too weak for the
    # octave test to go down to it, so the tracker reports 2.6 Hz, its strongest family; never lower
    z = track(dt, 12.0, {2.6: 1.0, 3.9: 0.6, 5.2: 0.3})
    assert pitch_of(z, dt) == pytest.approx(2.6, rel=0.01)


def test_motion_that_repeats_over_two_periods_is_found_at_the_half():
    z = track(0.04, 12.0, {0.85: 1.0, 1.7: 0.5, 2.55: 0.3})
    assert pitch_of(z, 0.04) == pytest.approx(0.85, rel=0.01)


def test_a_still_robots_E_stays_at_the_mean_of_a_beating_heart():
    dt = 0.04
    z = track(dt, 30.0, {0.25: 2.0, 1.4: 1.5, 2.8: 0.7}) + np.array([5.0, -3.0, 2.0])
    f = MotionFilter(Settings(), z[0], dt)
    E = []
    for sample in z:
        f.step(sample, dt)
        E.append(f.E)
    late = np.array(E[int(10.0 / dt):])
    assert np.max(np.abs(late.mean(axis=0) - [5.0, -3.0, 2.0])) < 0.2
    assert np.sqrt(np.mean(np.sum((late - late.mean(axis=0)) ** 2, axis=1))) < 0.1


def test_the_direct_predictor_learns_an_ar2_process_that_the_model_does_not_know():
    dt, n = 0.04, 3000
    rng = np.random.default_rng(3)
    x = np.zeros((n, 3))
    for k in range(2, n):
        x[k] = 1.6 * x[k - 1] - 0.8 * x[k - 2] + rng.normal(0.0, 0.1, 3)
    p = DirectPredictor(1, dt, blend=False)
    errors = []
    for k in range(n - 1):
        forecast = p.add(x[k], np.zeros(3), np.zeros(3))  # the model forecasts nothing
        errors.append(x[k + 1] - forecast)
    late = np.array(errors[n // 2:])
    assert np.sqrt(np.mean(late ** 2)) < 0.11  # the innovation's 0.1, within a tenth
