"""The motion's pitch (estimator_fmu.pitch): the fundamental, at any sample rate, with no octave error."""
from __future__ import annotations

import math

import numpy as np
import pytest

from estimator_fmu.motion_rates import cardiac_tracker, respiration_tracker
from estimator_fmu.pitch import PitchTracker, octave_apart


def motion(f: float, amplitudes: list[float], dt: float, seconds: float = 10.0, noise: float = 0.05,
           seed: int = 1) -> np.ndarray:
    """Three axes of a periodic motion at fundamental f [Hz] with the harmonics' amplitudes, a drift
    and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(seconds / dt))) * dt
    wave = sum(a * np.cos(2 * math.pi * (h + 1) * f * t + h) for h, a in enumerate(amplitudes))
    axes = np.column_stack([wave, 0.6 * np.roll(wave, 3), -0.3 * wave]) + 0.1 * t[:, None]
    return axes + rng.normal(0.0, noise, axes.shape)


def pitch(tracker: PitchTracker, y: np.ndarray, dt: float) -> tuple[float, float]:
    tracker.start(dt)
    for row in y:
        tracker.add(row.tolist())
    assert tracker.estimate is not None
    return tracker.estimate


@pytest.mark.parametrize("dt", [0.04, 0.01, 1 / 68])
def test_a_heartbeat_is_found_at_any_sample_rate(dt):
    f, precision = pitch(cardiac_tracker(), motion(1.49, [1.0, 0.5, 0.3, 0.1], dt), dt)
    assert f == pytest.approx(1.49, rel=0.01)
    assert 0.005 <= precision <= 0.1


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_a_strong_second_harmonic_is_not_taken_for_the_fundamental(dt):
    # the in vivo motion's shape: a 0.86 Hz fundamental with a strong second harmonic
    f, _ = pitch(cardiac_tracker(), motion(0.86, [1.0, 0.8, 0.3, 0.2], dt), dt)
    assert f == pytest.approx(0.86, rel=0.01)


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_a_motion_with_even_lines_only_is_not_taken_at_half_its_rate(dt):
    # a 1.5 Hz heartbeat: the 0.75 Hz candidate's odd lines hold only noise
    f, _ = pitch(cardiac_tracker(), motion(1.5, [1.0, 0.05, 0.4], dt), dt)
    assert f == pytest.approx(1.5, rel=0.01)


def test_respiration_waits_for_six_agreeing_searches():
    dt = 0.04
    tracker = respiration_tracker()
    tracker.start(dt)
    y = motion(0.25, [2.0, 0.3], dt, seconds=30.0)
    taken = [k for k, row in enumerate(y) if tracker.add(row.tolist())]
    first = tracker.minimum - 1 + 5 * tracker.every  # the first window's search, then five more
    assert taken and taken[0] == first
    assert tracker.estimate[0] == pytest.approx(0.25, rel=0.02)


def test_an_octave_jump_is_taken_only_once_it_persists():
    dt = 0.04
    tracker = cardiac_tracker()
    y = np.vstack([motion(0.8, [1.0, 0.2], dt, seconds=10.0), motion(1.6, [1.0, 0.2], dt, seconds=10.0, seed=2)])
    tracker.start(dt)
    seen = []
    for k, row in enumerate(y):
        if tracker.add(row.tolist()):
            seen.append((k * dt, tracker.estimate[0]))
    jumped = [t for t, f in seen if f > 1.2]
    before = [f for t, f in seen if t < 10.0]
    assert before[-1] == pytest.approx(0.8, rel=0.01) and jumped
    # a jump is taken on the fourth search in a row that finds it
    assert tracker.jumps == 0 and jumped[0] - max(t for t, f in seen if f < 1.2) >= 4 * tracker.every * dt - 1e-9


def test_the_searched_step_is_a_block_mean_of_at_most_0_04_s():
    tracker = cardiac_tracker()
    tracker.start(0.01)
    assert (tracker.stride, tracker.size, tracker.every) == (4, 200, 12)
    tracker.start(0.04)
    assert (tracker.stride, tracker.size) == (1, 200)
    tracker.start(0.001)
    assert tracker.stride == 40


def test_octave_apart():
    assert octave_apart(0.86, 1.72) and octave_apart(1.72, 0.86) and not octave_apart(1.0, 1.5)
