"""The metric functions on constructed signals with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from orchestration import metrics as m


def ramp_step(t, start, duration, length):
    return np.clip((t - start) / duration, 0.0, 1.0) * length


@pytest.mark.parametrize("delay", [0.0, 0.013, 0.25, 0.6])
def test_a_pure_delay_gives_its_lag(delay):
    t = np.arange(0.0, 10.0, 0.01)
    gait = np.where((t >= 2.0) & (t < 2.5), m.EXTEND, 0) + np.where((t >= 6.0) & (t < 6.5), m.EXTEND, 0)
    truth = np.zeros((len(t), 3))
    truth[:, 0] = ramp_step(t, 2.0, 0.5, 8.0) + ramp_step(t, 6.0, 0.5, 8.0)
    truth[:, 1] = 0.5 * truth[:, 0]
    estimate = np.zeros_like(truth)
    for j in range(3):
        estimate[:, j] = np.interp(t - delay, t, truth[:, j])
    assert m.step_lags(t, estimate, truth, gait) == pytest.approx([delay, delay], abs=1e-9)


def test_a_known_phase_sequence_gives_its_window_share():
    phases = np.array([-0.9, -0.75, -0.5, 0.0, 0.3, 0.9, -0.2, -0.8])
    assert m.window_share(phases, -0.75, 0.0) == pytest.approx(4 / 8)
    assert m.window_share(np.linspace(0.0, 1.0, 100001), 0.17, 0.67) == pytest.approx(0.5, abs=1e-4)


def test_settling_and_recovery_times():
    t = np.arange(0.0, 5.0, 0.01)
    error = np.where(t < 1.5, 2.0, 0.2)
    error[np.searchsorted(t, 3.0)] = 1.2  # one late excursion
    assert m.settling_time(t, error, 1.0) == pytest.approx(3.01)
    assert m.settling_time(t, error, 0.1) == float("inf")
    slipping = (t >= 1.0) & (t < 1.25)
    assert m.recovery_time(t, error, slipping, 1.0) == pytest.approx(3.01 - 1.25)


def test_phase_errors_wrap_around_the_cycle():
    assert m.respiration_phase_error(np.array([0.98]), np.array([-0.98])) == pytest.approx([-0.02])
    assert m.cardiac_phase_error(np.array([0.01]), np.array([0.99])) == pytest.approx([0.02])


def test_quaternion_angle_treats_q_and_minus_q_alike():
    q = np.array([[1.0, 0.0, 0.0, 0.0]])
    turned = np.array([[np.cos(np.radians(5)), 0.0, 0.0, np.sin(np.radians(5))]])
    assert m.quaternion_angle(q, turned) == pytest.approx([10.0])
    assert m.quaternion_angle(q, -turned) == pytest.approx([10.0])


def test_runs_and_onsets():
    gait = np.array([0, 2, 2, 0, 5, 2, 0, 2])
    assert m.runs(gait == 2) == [(1, 3), (5, 6), (7, 8)]
    assert list(m.onsets(gait)) == [1, 5, 7]
