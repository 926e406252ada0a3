"""The metric functions on constructed signals with known answers."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from orchestration.analysis import baseline
from orchestration.analysis import metrics as m
from orchestration.cosim.record import Record


def extension(t, *starts, duration=0.5):
    """The extension phases of steps starting at `starts` [s], each `duration` long."""
    return np.any([(t >= s) & (t < s + duration) for s in starts], axis=0)


def ramp_step(t, start, duration, length):
    return np.clip((t - start) / duration, 0.0, 1.0) * length


@pytest.mark.parametrize("delay", [0.0, 0.013, 0.25, 0.6])
def test_a_pure_delay_gives_its_lag(delay):
    t = np.arange(0.0, 10.0, 0.01)
    extending = extension(t, 2.0, 6.0)
    truth = np.zeros((len(t), 3))
    truth[:, 0] = ramp_step(t, 2.0, 0.5, 8.0) + ramp_step(t, 6.0, 0.5, 8.0)
    truth[:, 1] = 0.5 * truth[:, 0]
    estimate = np.zeros_like(truth)
    for j in range(3):
        estimate[:, j] = np.interp(t - delay, t, truth[:, j])
    assert m.step_lags(t, estimate, truth, extending) == pytest.approx([delay, delay], abs=1e-9)


def test_a_step_with_a_slip_in_its_window_has_no_lag_of_its_own():
    t = np.arange(0.0, 10.0, 0.01)
    extending = extension(t, 2.0, 6.0)
    truth = np.zeros((len(t), 3))
    truth[:, 0] = ramp_step(t, 2.0, 0.5, 8.0) + ramp_step(t, 6.0, 0.5, 8.0)
    estimate = np.zeros_like(truth)
    estimate[:, 0] = np.interp(t - 0.05, t, truth[:, 0])
    slipping = (t >= 6.2) & (t < 6.45)  # during the second step, before it is half done
    assert m.step_lags(t, estimate, truth, extending, excluded=slipping) == pytest.approx([0.05], abs=1e-9)
    assert len(m.step_lags(t, estimate, truth, extending)) == 2
    later = (t >= 6.6) & (t < 6.85)  # after both have passed half of it: the lag stands
    assert m.step_lags(t, estimate, truth, extending, excluded=later) == pytest.approx([0.05, 0.05], abs=1e-9)


def test_a_step_the_estimate_never_half_reaches_is_a_failed_step():
    t = np.arange(0.0, 10.0, 0.01)
    extending = extension(t, 2.0, 6.0)
    truth = np.zeros((len(t), 3))
    truth[:, 0] = ramp_step(t, 2.0, 0.5, 8.0) + ramp_step(t, 6.0, 0.5, 8.0)
    estimate = truth.copy()
    estimate[t >= 6.0, 0] = 8.0 + 0.3 * (truth[t >= 6.0, 0] - 8.0)  # the second step only 30 % of the way
    lags = m.step_lags(t, estimate, truth, extending)
    assert len(lags) == 2 and lags[0] == pytest.approx(0.0, abs=1e-9) and lags[1] == float("inf")
    assert m.failed_steps(lags) == 1 and max(abs(v) for v in lags) == float("inf"), "max() keeps the failure"
    cut = t < 7.0  # the record ends inside the second step's window: not judged
    assert m.step_lags(t[cut], estimate[cut], truth[cut], extending[cut]) == pytest.approx([0.0], abs=1e-9)


def test_the_baseline_is_notched_at_the_ventilator_readout():
    from orchestration.analysis.signals import respiration_rate
    table = {"resp_rate": np.array([0.3, 0.31, 0.29, 0.3, 0.9]), "ventilator.valid": np.array([1, 1, 1, 1, 0])}
    assert respiration_rate(table) == pytest.approx(0.3)
    (_, _), (b1, a1), _ = baseline.design(100.0, 0.3)
    _, response = signal.freqz(b1, a1, worN=[0.3, 0.25], fs=100.0)
    assert abs(response[0]) < 1e-6 < 0.3 < abs(response[1]), "the notch sits at the run's rate, not at 0.25 Hz"


def test_widened_extends_each_run():
    mask = np.array([0, 1, 1, 0, 0, 0, 1, 0, 0], dtype=bool)
    np.testing.assert_array_equal(m.widened(mask, 2), [0, 1, 1, 1, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(m.widened(mask, 0), mask)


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
    extending = np.array([0, 1, 1, 0, 0, 1, 0, 1], dtype=bool)
    assert m.runs(extending) == [(1, 3), (5, 6), (7, 8)]
    assert list(m.onsets(extending)) == [1, 5, 7]


def test_the_extension_is_read_by_its_item_name_and_without_items_by_the_unrecorded_ones():
    extend = m.UNRECORDED_ITEMS[m.GAIT_PHASE]["EXTEND"]
    other = extend + 3
    phases = np.array([0, extend, extend, other, extend, other], dtype=float)
    renumbered = Record.from_columns({"time": np.arange(6.0), m.GAIT_PHASE: phases},
                                     enumerations={m.GAIT_PHASE: {"IDLE": 0, "EXTEND": other}})
    assert list(m.onsets(m.extending(renumbered))) == [3, 5], "the record's own items, not a number"
    unrecorded = {"time": np.arange(6.0), m.GAIT_PHASE: phases}
    assert list(m.onsets(m.extending(unrecorded))) == [1, 4]


def test_baseline_is_the_papers_cascade():
    from orchestration.analysis import baseline
    fs = 100.0
    (b, a), notch1, notch2 = baseline.design(fs)
    w, h = signal.freqz(b, a, worN=[0.0, 0.5, 1.0, 2.0], fs=fs)
    gain = 20 * np.log10(np.abs(h))
    assert gain[0] == pytest.approx(0.0, abs=1e-9) and gain[2] <= -20.0 + 1e-6 and gain[3] <= -20.0 + 1e-6
    for (bn, an), f in ((notch1, 0.25), (notch2, 0.5)):
        _, hn = signal.freqz(bn, an, worN=[f, 0.0], fs=fs)
        assert abs(hn[0]) < 1e-6 and abs(hn[1]) == pytest.approx(1.0)


def test_baseline_lags_a_step_by_more_than_half_a_second_and_is_causal():
    from orchestration.analysis import baseline
    t = np.arange(0.0, 12.0, 0.01)
    step = np.column_stack([ramp_step(t, 2.0, 0.5, 8.0)] * 3)
    filtered = baseline.apply(step, 100.0)
    extending = extension(t, 2.0)
    lag = m.step_lags(t, filtered, step, extending, after=5.0)
    assert lag[0] >= 0.5
    # causal: changing the future does not change the past
    later = step.copy()
    later[t > 6.0] += 5.0
    np.testing.assert_array_equal(baseline.apply(later, 100.0)[t <= 6.0], filtered[t <= 6.0])


def test_each_request_waits_for_the_onset_of_its_step():
    """Requests at 1, 4 and 9 s (the last never served), onsets at 1.1 and 5.5 s: waits 0.1 and
    1.5 s; two steps from the first request at 1 s to the last onset at 5.5 s, 26.7 a minute."""
    t = np.arange(0.0, 10.0, 0.01)
    pending = ((t >= 1.0) & (t < 1.05)) | ((t >= 4.0) & (t < 5.4)) | (t >= 9.0)
    requests = m.requests(pending)
    onsets = m.onsets(extension(t, 1.1, 5.5))
    assert list(t[requests]) == pytest.approx([1.0, 4.0, 9.0])
    assert m.request_waits(t, requests, onsets) == pytest.approx([0.1, 1.5])
    assert m.steps_per_minute(t, requests, onsets) == pytest.approx(60.0 * 2 / 4.5)
    assert np.isnan(m.steps_per_minute(t, requests[2:], onsets)), "no onset after the request"
