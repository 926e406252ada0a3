"""The estimator's standard deviations (estimator_fmu.uncertainty): the mechanics, and, slow,
the coverage figures of benchmarks/uncertainty.py."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from closed_loop import DT

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS, OUTPUT_NAMES
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from estimator_fmu.uncertainty import (
    PREDICTIVE_TIME,
    UNIFORM_STD,
    AheadError,
    ModelError,
    WalkShare,
    phase_std,
    projected,
    shrunk,
)
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

DEVIATIONS = [f"{q}_std.{a}" for q in ("E", "F", "F_ahead", "F_ahead_predictive") for a in "xyz"] + [
    "resp_phase_std", "cardiac_phase_std", "resp_rate_std", "heart_rate_std"]


def test_every_deviation_is_an_output():
    assert set(DEVIATIONS) <= set(OUTPUT_NAMES)


def test_the_model_error_is_zero_for_white_innovations_and_the_shared_errors_variance_else():
    rng = np.random.default_rng(1)
    white, biased = ModelError(), ModelError()
    slow = 0.0
    for _ in range(20000):
        noise = rng.normal(0.0, 1.0, 3)
        slow = 0.98 * slow + math.sqrt(1 - 0.98**2) * rng.normal(0.0, 0.7)  # an error of variance 0.49 over 0.5 s
        white.add(noise.tolist(), [1.0] * 3, DT)
        biased.add((noise + slow).tolist(), [1.5] * 3, DT)
    assert max(white.variances()) < 0.05
    assert all(0.3 < u < 0.65 for u in biased.variances()), biased.variances()


def test_a_skip_breaks_the_pairs():
    error = ModelError()
    error.add([1.0, 1.0, 1.0], [1.0] * 3, DT)
    error.skip()
    error.add([1.0, 1.0, 1.0], [1.0] * 3, DT)
    assert error.mean == [0.0, 0.0, 0.0]
    error.add([1.0, -1.0, 100.0], [1.0] * 3, DT)
    a = DT / 5.0
    assert error.mean == pytest.approx([a, -a, 9.0 * a])  # the product clipped to 9 S
    assert error.variances() == pytest.approx([a, 0.0, 9.0 * a])


def test_a_variance_counts_by_its_evidence_beyond_its_sampling_noise():
    assert shrunk(0.5, -0.2, 0.1, 0.04, 0.04, 0.04) == pytest.approx((0.5 - 0.04 / 0.5, 0.0, 0.0))
    # the positive part of a null average's noise: its mean falls from 0.40 sigma to about 0.13 sigma
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 1.0, 30000)
    kept = [sum(shrunk(v, v, v, 1.0, 1.0, 1.0)) / 3 for v in noise]
    assert np.mean(np.maximum(noise, 0.0)) == pytest.approx(0.40, abs=0.02)
    assert np.mean(kept) == pytest.approx(0.13, abs=0.02)


def test_the_model_errors_sampling_variance_is_its_averages():
    error = ModelError()
    error.add([0.0] * 3, [1.0] * 3, DT)
    a = DT / 5.0
    assert error.sampling == pytest.approx(a / (2 - a))
    rng = np.random.default_rng(4)
    means = []
    for _ in range(40000):
        error.add(rng.normal(0.0, 1.0, 3).tolist(), [1.0] * 3, DT)
        means.append(error.mean[0])
    assert np.var(means[2000::50]) == pytest.approx(error.sampling, rel=0.25)  # white innovations: var = a / (2 - a) S^2


class _StillFilter:
    """E alone, still, under the tracker's noise r: the scalar Kalman filter of a random walk q."""
    _process_dt = DT

    def __init__(self, q: float) -> None:
        self.q = q

    def process_terms(self, dt, wire_speed, front_free):
        from types import SimpleNamespace
        return SimpleNamespace(axes=np.full((3, 2), self.q))


def test_the_walk_share_is_the_walks_part_of_a_scalar_filters_variance():
    """A random walk q under noise r: the steady P- splits into the noise's K r / (2 - K) / (1 - K)
    and the walk's share, q / (1 - (1 - K)^2) of the prior, which eq. (9) follows."""
    q, r = 1e-6, 2.0
    share, ekf, P = WalkShare(), _StillFilter(q), 100.0
    for _ in range(200000):
        P += q  # the prediction
        share.step(P, P, P, ekf)
        K = P / (P + r)
        P *= 1.0 - K  # the update
    P += q
    a = share.step(P, P, P, ekf)[0]
    K = (P - q) / (P - q + r)  # the steady gain, of P- = P
    assert a == pytest.approx(q / (1 - (1 - K) ** 2), rel=0.01)
    assert a / P == pytest.approx(0.5, abs=0.01)  # about half for E's small gain
    share.clear()
    assert share.step(P, P, P, ekf) == pytest.approx((q, q, q))


def test_the_ahead_error_compares_a_position_with_the_prediction_written_one_horizon_earlier():
    error = AheadError()
    error.pace(0.03, DT)  # three steps
    assert error.lag == 3
    error.add([9.0, 9.0, 9.0], DT, 0.03)  # nothing written yet: nothing learned
    for k in range(4):
        error.write((float(k), 0.0, 0.0, 0.25, 0.25, 0.25))
    error.add([2.0, 1.0, -1.0], DT, 0.03)  # against the oldest write, (0, 0, 0): d = (2, 1, -1)
    a = DT / PREDICTIVE_TIME
    assert error.predictive == pytest.approx([a * (4.0 - 0.25), a * 0.75, a * 0.75])
    error.write((4.0, 0.0, 0.0, 0.25, 0.25, 0.25))  # the oldest drops out: the oldest is now the write of 1
    assert [row[0] for row in error.rows()] == [1.0, 2.0, 3.0, 4.0]
    before = list(error.predictive)
    error.add([1.0, 0.0, 0.0], DT, 0.03)  # d = (0, 0, 0)
    assert error.predictive == pytest.approx([w - a * (0.25 + w) for w in before])
    error.clear()
    error.add([5.0, 5.0, 5.0], DT, 0.03)  # a restarted filter's predictions start afresh
    assert error.rows() == []


def test_the_ahead_error_learns_the_mean_square_miss_beyond_the_covariance():
    rng = np.random.default_rng(5)
    error = AheadError()
    error.pace(0.05, DT)
    learned = []
    for _ in range(20000):
        error.write((0.0, 0.0, 0.0, 0.5, 0.5, 0.5))
        error.add(rng.normal(0.0, [1.0, 2.0, 0.5]).tolist(), DT, 0.05)
        learned.append(list(error.predictive))
    # misses of variances 1, 4, 0.25 beyond the covariance's 0.5, averaged over the run
    assert np.mean(learned[500:], axis=0) == pytest.approx([0.5, 3.5, -0.25], abs=0.1)


def test_the_projected_variance_is_each_axis():
    rng = np.random.default_rng(2)
    L = rng.normal(size=(3, 6, 6))
    P, H = L @ L.transpose(0, 2, 1), rng.normal(size=6)
    assert np.allclose(projected(P, H), np.einsum("i,aij,j->a", H, P, H))


def test_the_phase_deviation_is_the_linearized_angles_and_the_phase_states():
    s, c, cov = 0.8, -1.3, np.array([[0.02, 0.005], [0.005, 0.03]])
    gradient = np.array([c, -s]) / (s * s + c * c)  # d atan2(s, c) / d(s, c)
    expected = math.sqrt(gradient @ cov @ gradient + 0.01) / (2 * math.pi)
    assert phase_std(cov[0, 0], cov[0, 1], cov[1, 1], s, c, 0.01) == pytest.approx(expected)
    assert phase_std(1.0, 0.0, 1.0, 0.0, 0.0, 0.0) == UNIFORM_STD  # no fundamental: no phase
    assert phase_std(1e9, 0.0, 1e9, 0.1, 0.1, 0.0) == UNIFORM_STD == pytest.approx(math.sqrt(1.0 / 12.0))


def _loop(seconds: float, plant: dict, estimator: dict | None = None, valid=lambda t: True):
    p = Plant(PlantParameters(**plant, operator_direct=False))

    def inputs(t: float) -> dict:
        values = {n: p.outputs.get(n, INPUT_STARTS[n]) for n in INPUT_NAMES}
        values["tracker.valid"] = values["tracker.valid"] and valid(t)
        return values
    e = Estimator(EstimatorParameters(**(estimator or {})), inputs(0.0))
    rows = []
    for i in range(int(round(seconds / DT))):
        e.step(inputs(i * DT), DT)
        p.step(DT, False)
        rows.append((i * DT, int(e.status), [e.outputs[n] for n in DEVIATIONS]))
    return rows


def test_the_deviations_are_finite_and_positive_and_every_position_deviation_grows_while_the_filter_coasts():
    rows = _loop(14.0, {"seed": 3}, valid=lambda t: not 12.0 <= t < 13.0)
    values = np.array([r[2] for r in rows])
    assert np.all(np.isfinite(values)) and np.all(values > 0.0)
    index = np.nonzero([r[1] == Status.COASTING for r in rows])[0]
    assert len(index) >= 99 and np.all(np.diff(index) == 1)
    coasted = values[index, :12]  # E, F, F_ahead, F_ahead_predictive (x, y, z each)
    assert np.all(np.diff(coasted, axis=0) > 0.0), "a position deviation froze or fell while coasting"
    # the growth is the covariance's (eq. 8): F's by about its beat-averaged process noise, not a swing
    assert np.all(coasted[-1] < 1.5 * coasted[0])
    after = values[index[-1] + 1:index[-1] + 400, 3:6]  # positions again: F's deviation swings with the phase
    assert np.any(np.diff(after, axis=0) < 0.0)


def test_the_position_deviations_grow_through_an_outage_and_its_restart():
    """An outage beyond gate.cold_start_time: coasting, then the restart on the next position."""
    rows = _loop(14.0, {"seed": 4}, {"gate_cold_start_time": 0.5}, valid=lambda t: not 12.0 <= t < 13.0)
    values = np.array([r[2] for r in rows])[:, :12]
    coasting = [i for i, r in enumerate(rows) if r[1] == Status.COASTING]
    restart = coasting[-1] + 1
    assert rows[restart][1] == Status.RESTARTED
    assert np.all(np.diff(values[coasting[0]:restart + 1], axis=0) > 0.0), "a deviation froze or fell"


def test_a_restart_widens_every_position_deviation():
    rows = _loop(14.0, {"seed": 4}, {"gate_cold_start_time": 0.5}, valid=lambda t: not 12.0 <= t < 13.0)
    restarted = [i for i, r in enumerate(rows) if r[1] == Status.RESTARTED and r[0] > 11.0]
    assert restarted, "no restart"
    before, after = np.array(rows[restarted[0] - 1][2]), np.array(rows[restarted[0]][2])
    assert np.all(after[:9] > 5.0 * before[:9]), (before[:9], after[:9])
    assert after[0] == EstimatorParameters().init_position_std  # E holds the first position again


@pytest.fixture(scope="module")
def coverage(estimator_fmu) -> dict[str, bool]:
    """benchmarks/uncertainty.py's verdicts, each goal by name."""
    import uncertainty as u
    bed = {name: u.testbed(name, 8) for name in u.SCENARIOS}
    records = {name: u.recorded(estimator_fmu, name) for name in u.RECORDS}
    return u.verdicts(bed, records)


@pytest.mark.slow
def test_the_deviations_cover_the_truth_on_the_test_bed_and_the_recorded_frames(coverage):
    """Every goal of benchmarks/uncertainty.py: the coverage of E, F and F_ahead per axis and E's
    NEES on the test bed, F_ahead's predictive coverage on the recorded tracks."""
    assert len(coverage) == 10 and all(coverage.values()), {goal: ok for goal, ok in coverage.items() if not ok}


def test_a_loaded_core_whose_first_step_rejects_its_position_writes_the_same_deviations():
    from estimator_fmu.estimator import Estimator
    from estimator_fmu.parameters import EstimatorParameters

    def inputs(k: int, jump: float = 0.0) -> dict:
        t = k * DT
        x = 3.0 * math.sin(2 * math.pi * 1.2 * t) + jump
        return {"tracker.x": x, "tracker.y": 0.5 * x, "tracker.z": 0.0, "tracker.qw": 1.0, "tracker.qx": 0.0,
                "tracker.qy": 0.0, "tracker.qz": 0.0, "tracker.valid": True, "drive.vL": 0.0, "drive.vR": 0.0,
                "suction.front": True, "suction.back": True, "step_request": False, "resp_rate": 0.25,
                "heart_rate": 1.2, "ventilator.valid": True, "ecg.valid": True}

    core = Estimator(EstimatorParameters(), inputs(0))
    for k in range(1, 1500):
        core.step(inputs(k), DT)
    fresh = Estimator(EstimatorParameters(), inputs(0))
    fresh.load_state(core.state())
    for k in range(1500, 1510):  # an outlier first: the gate rejects it in both
        step_inputs = inputs(k, jump=80.0 if k == 1500 else 0.0)
        core.step(step_inputs, DT)
        fresh.step(dict(step_inputs), DT)
        assert fresh.outputs == core.outputs, k
