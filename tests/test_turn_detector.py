"""The turn in a slip: q follows it from its own innovations (estimator_fmu.disturbance.TurnDetector)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import DT, closed_loop

from estimator_fmu.blocks import exp_map, multiply
from estimator_fmu.disturbance import TurnDetector
from orchestration.analysis import metrics as m

QUATERNION_LIMIT = 2.0  # deg: q's error in a slip and the second after it
SLIP = dict(operator_start_time=10.0, operator_step_interval=8.0, slip_time=15.0, slip_distance=3.0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_q_stays_within_2_deg_in_a_slip_and_the_second_after(seed):
    # the accuracy benchmark's slip: 3 mm backward in 0.25 s turns the robot about 4 deg
    r = closed_loop(25.0, dict(SLIP, seed=seed))
    q, truth = np.stack([r[f"q.{c}"] for c in "wxyz"], 1), np.stack([r[f"truth.q{c}"] for c in "wxyz"], 1)
    slipping = r["truth.slipping"] > 0.5
    window = m.widened(slipping, round(1.0 / DT))
    first = np.flatnonzero(slipping)[0]
    turned = m.quaternion_angle(truth[window], truth[first:first + 1])
    assert turned.max() > 3.0  # the slip does turn the robot, by more than the limit
    assert m.quaternion_angle(q[window], truth[window]).max() <= QUATERNION_LIMIT


def test_noise_adds_next_to_nothing_and_a_turn_adds_its_size():
    rng = np.random.default_rng(5)
    S, dt = 2e-5, 0.01  # the filter's innovation variance per component, robot still
    q = [1.0, 0.0, 0.0, 0.0]
    noise = TurnDetector(0.08)
    added = [noise.check(q, exp_map(list(2.0 * math.sqrt(S) * rng.standard_normal(3))), S, dt) for _ in range(3000)]
    assert sum(a > 0.0 for a in added) < 0.02 * len(added)  # about the level's 1 %
    assert sum(added) < 2.0 * S  # over 30 s: about what q's process noise adds in that time (1.5 S)
    turned = multiply(q, exp_map([0.0, 0.0, math.radians(2.0)]))  # 2 deg about z, left unmodelled
    turn = TurnDetector(0.08)
    added = [turn.check(q, turned, S, dt) for _ in range(30)]
    assert added[0] == 0.0 and added[-1] > 0.5 * math.radians(1.0) ** 2  # about the half-angle squared
    # q and -q are the same rotation
    assert TurnDetector(0.08).check(q, [-c for c in turned], S, dt) == TurnDetector(0.08).check(q, turned, S, dt)
