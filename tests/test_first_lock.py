"""A heart whose rate no readout ever gave: the first rate found relearns the waveform.

The recorded phantom (orchestration/data/heart-phantom-stereo.csv) beats at 1.49 Hz; with no
ECG the filter starts at 1.16 Hz and learns its coefficients at that rate until the motion's
pitch finds the heart (estimator_fmu.motion_rates). The goal on the record,
default settings, no readouts: F one frame ahead at most 0.9 x holding the last frame and at
most 1.1 x an AR(12) predictor on every point. benchmarks/recorded_motion.py measures it
through the FMU; here the core runs the same frames.
"""
from __future__ import annotations

import numpy as np
import pytest

from estimator_fmu.cycles import Cycle
from estimator_fmu.ekf import FourierEKF
from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from orchestration.analysis import predictors as p
from orchestration.runs.recorded_motion import read
from orchestration.runs.replay import STILL_NO_READOUTS

MAX_TO_HOLD, MAX_TO_AR = 0.9, 1.1  # the goal


def replayed_F(track: np.ndarray, frame_step: float) -> np.ndarray:
    """F in row k: frame k predicted from the frames before it, as the replay scores it."""
    def inputs(k: int) -> dict:
        values = {**{name: INPUT_STARTS[name] for name in INPUT_NAMES}, **STILL_NO_READOUTS}
        values.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[k].tolist()))
        return values
    estimator = Estimator(EstimatorParameters(), inputs(0))
    rows = [[estimator.outputs[f"F.{a}"] for a in "xyz"]]
    for k in range(len(track) - 1):
        estimator.step(inputs(k), frame_step)
        rows.append([estimator.outputs[f"F.{a}"] for a in "xyz"])
    return np.array(rows)


@pytest.mark.parametrize("point", range(4))
def test_the_record_is_predicted_one_frame_ahead_within_the_goal(point):
    record = read()
    track = record.point(point)
    split = p.split_index(len(track))
    F = p.rms3(replayed_F(track, record.frame_step)[split:] - track[split:])
    assert F <= MAX_TO_HOLD * p.rms3(p.hold_one_frame(track, split) - track[split:])
    assert F <= MAX_TO_AR * p.rms3(p.ar_one_frame(track, split) - track[split:])


def test_reopen_sends_one_cycles_coefficients_back_to_their_prior():
    ekf = FourierEKF(EstimatorParameters(), np.zeros(3), [1.0, 0.0, 0.0, 0.0], [0.25, 1.16])
    prior = ekf.axes.P.copy()
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, ekf.layout.block_size, ekf.layout.block_size))
    ekf.axes.P[:] = 1e-3 * A @ A.transpose(0, 2, 1)  # learned: small and correlated
    learned, values = ekf.axes.P.copy(), ekf.axes.x.copy()
    ekf.reopen(Cycle.CARDIAC)
    c, r = ekf.layout.cardiac_slots, np.r_[:ekf.layout.cardiac_slots.start]
    np.testing.assert_array_equal(ekf.axes.P[:, c, c], prior[:, c, c])
    assert not ekf.axes.P[:, c][:, :, r].any() and not ekf.axes.P[:, r][:, :, c].any()
    np.testing.assert_array_equal(ekf.axes.P[:, r][:, :, r], learned[:, r][:, :, r])  # the rest as learned
    np.testing.assert_array_equal(ekf.axes.x, values)
    assert ekf.axes.P[0, 0, 0] == ekf.axes._diagonal[0, 0]  # AxisBlocks' view of the diagonal still holds


def test_the_first_pitch_resets_the_rate_and_sends_the_coefficients_back_to_their_prior():
    # no readout: the filter starts at 1.16 Hz; the phantom's pitch (1.49 Hz) is more than
    # pitch.change away, so the rate is set to it and the waveform is relearned
    track = read().point(0)
    values = {**{name: INPUT_STARTS[name] for name in INPUT_NAMES}, **STILL_NO_READOUTS}
    values.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[0].tolist()))
    estimator = Estimator(EstimatorParameters(), values)
    slots = estimator.ekf.layout.cardiac_slots
    prior = estimator.ekf.axes.P[:, slots, slots].copy()
    k = 0
    while estimator.motion_rates.trackers[Cycle.CARDIAC].estimate is None:
        learned = estimator.ekf.axes.P[:, slots, slots].copy()
        values.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[k].tolist()))
        estimator.step(values, 0.04)
        k += 1
    assert np.trace(learned, axis1=1, axis2=2).max() < 0.5 * np.trace(prior, axis1=1, axis2=2).min()
    assert abs(estimator.ekf.frequencies.omega[Cycle.CARDIAC] / (2 * np.pi) - 1.49) < 0.03
    # one prediction after the reset: the prior variances plus one step's random walk
    np.testing.assert_allclose(estimator.ekf.axes.P[:, slots, slots], prior, rtol=0.02, atol=1e-3)
