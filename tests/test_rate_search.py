"""The rate search that stands in for a stopped readout, on signals with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from estimator_fmu.rate_search import SPAN, RateSearch

DT = 0.01
# a heartbeat-like waveform: complex amplitudes per axis (3) and harmonic (5), displacement
# sum_h Re(A_h e^(i h theta))
AMPLITUDES = np.array([[0.3 - 0.2j, 0.12 + 0.05j, 0.07 - 0.02j, 0.04j, 0.02],
                       [0.6, 0.27 - 0.1j, 0.18 + 0.04j, 0.12 - 0.03j, 0.07j],
                       [0.4 + 0.3j, -0.15j, 0.1, 0.05 + 0.04j, 0.03 - 0.01j]])


def waveform(theta: np.ndarray) -> np.ndarray:
    h = np.arange(1, 6)
    return np.real(np.exp(1j * np.outer(theta, h)) @ AMPLITUDES.T)  # (samples, 3)


def fill(search: RateSearch, frequency: float, start_phase: float, noise: float, seed: int) -> float:
    """Feed a window of the waveform at `frequency`; returns the true phase at the newest sample."""
    rng = np.random.default_rng(seed)
    theta = start_phase + 2 * math.pi * frequency * DT * np.arange(search.window)
    for row in waveform(theta) + noise * rng.standard_normal((search.window, 3)):
        search.add(row.tolist())
    return float(theta[-1] % (2 * math.pi))


@pytest.mark.parametrize("true_rate", [0.9, 1.16, 1.39, 1.6])
def test_the_search_finds_the_rate_and_the_phase_of_a_known_waveform(true_rate):
    search = RateSearch(5, DT)
    search.start(1.16)
    phase = fill(search, true_rate, 0.7, noise=0.3, seed=1)
    assert search.due()
    found, relative_std, found_phase = search.estimate(AMPLITUDES)
    assert found == pytest.approx(true_rate, rel=0.005)
    assert relative_std > 0.0
    # the phase now carries the rate's error over the window: 0.5 % of 4 periods is 0.13 rad
    assert abs((found_phase - phase + math.pi) % (2 * math.pi) - math.pi) < 0.15


def test_the_search_waits_for_a_full_window_and_between_searches():
    search = RateSearch(5, DT)
    search.start(1.16)
    for _ in range(search.window - 1):
        search.add([0.0, 0.0, 0.0])
    assert not search.due()
    search.add([0.0, 0.0, 0.0])
    assert search.due()
    search.estimate(AMPLITUDES)
    assert not search.due()


def test_the_half_rate_is_out_of_the_grid():
    search = RateSearch(5, DT)
    search.start(1.16)
    assert search.grid.min() > 1.16 / 2 and search.grid.max() < 1.16 * 2
    assert search.grid.min() == pytest.approx(1.16 / SPAN, rel=0.01)


def test_a_restart_keeps_the_newest_samples_in_order():
    search = RateSearch(1, DT)
    search.start(1.0)
    old_window = search.window
    for k in range(old_window + 37):  # wrap around the ring buffer
        search.add([float(k), 0.0, 0.0])
    newest = search.recent(0.25)
    search.start(1.2, keep=0.25)
    kept = search.recent(1.0)[:, 0]
    assert len(kept) == int(0.25 * old_window) and search.window < old_window
    np.testing.assert_array_equal(kept, newest[:, 0])
    assert np.all(np.diff(kept) == 1.0) and kept[-1] == old_window + 36


def test_samples_that_do_not_count_have_no_weight():
    rng = np.random.default_rng(2)
    found = []
    for garbage in (0.0, 1e3):
        search = RateSearch(5, DT)
        search.start(1.16)
        theta = 0.3 + 2 * math.pi * 1.3 * DT * np.arange(search.window)
        y = waveform(theta) + 0.3 * np.random.default_rng(2).standard_normal((search.window, 3))
        moving = (np.arange(search.window) % 300) < 50  # the robot moving, every 3 s
        y[moving] = garbage * rng.standard_normal((moving.sum(), 3))
        for row, move in zip(y, moving):
            search.add(row.tolist(), counts=not move)
        found.append(search.estimate(AMPLITUDES))
    assert found[0] == found[1]  # what the left-out samples held does not matter
    assert found[0][0] == pytest.approx(1.3, rel=0.01)
