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
from estimator_fmu.uncertainty import UNIFORM_STD, ModelError, phase_std, projected
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

DEVIATIONS = [f"{q}_std.{a}" for q in ("E", "F", "F_ahead") for a in "xyz"] + [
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


def test_the_deviations_are_finite_and_positive_and_do_not_freeze_while_the_filter_coasts():
    rows = _loop(14.0, {"seed": 3}, valid=lambda t: not 12.0 <= t < 13.0)
    values = np.array([r[2] for r in rows])
    assert np.all(np.isfinite(values)) and np.all(values > 0.0)
    coasting = np.array([r[1] == Status.COASTING for r in rows])
    assert coasting.sum() >= 99
    index = np.nonzero(coasting)[0]
    E = values[index[0] - 1:index[-1] + 1, :3]  # from the last update on
    assert np.all(np.diff(E, axis=0) > 0.0), "E's deviation froze or fell while coasting"
    # F's swing with the phase (H P H^T at the phase now) and grow by the process noise alone
    F = values[index[0] - 1:index[-1] + 1, 3:9]
    assert np.all(np.diff(F, axis=0) != 0.0), "a deviation of F froze while coasting"


def test_a_restart_widens_every_position_deviation():
    rows = _loop(14.0, {"seed": 4}, {"gate_cold_start_time": 0.5}, valid=lambda t: not 12.0 <= t < 13.0)
    restarted = [i for i, r in enumerate(rows) if r[1] == Status.RESTARTED and r[0] > 11.0]
    assert restarted, "no restart"
    before, after = np.array(rows[restarted[0] - 1][2]), np.array(rows[restarted[0]][2])
    assert np.all(after[:9] > 5.0 * before[:9]), (before[:9], after[:9])
    assert after[0] == EstimatorParameters().init_position_std  # E holds the first position again


@pytest.mark.slow
def test_the_deviations_cover_the_truth_on_the_test_bed():
    """benchmarks/uncertainty.py's test-bed goals that hold (the rest: the strict xfail below)."""
    import uncertainty as u
    porcine = u.testbed("porcine", 8)
    assert all(0.90 <= c <= 0.98 for q in ("E", "F") for c in porcine[q]), porcine
    phantom = u.testbed("phantom", 8)
    assert all(0.90 <= c <= 0.995 for q in ("E", "F", "F_ahead") for c in phantom[q]), phantom
    assert 2.0 <= phantom["E NEES"] <= 3.5 and 2.0 <= porcine["E NEES"] <= 3.5


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="porcine F_ahead z covers 89.1 %, the phantom's E y 99.4 % and F and F_ahead z 99 %, "
                   "E NEES 2.36 and 2.47 (docs/validation.md)")
def test_every_test_bed_goal_holds():
    import uncertainty as u
    rows = {name: u.testbed(name, 8) for name in u.SCENARIOS}
    assert all(u.verdicts(rows, {}).values())
