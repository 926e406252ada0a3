"""The aperiodic component D of each axis (estimator_fmu.aperiodic): its transition, its row
ahead, its learned driving variance, the state that saves it, and what it does on a real heart."""
from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import closed_loop
from test_estimator_state import STEPPING, Loop, _continues_identically, _run_until

from estimator_fmu import aperiodic
from estimator_fmu.aperiodic import AperiodicComponent, ahead_row, coefficients, stationary_variance
from estimator_fmu.estimator import Estimator
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.prediction import ahead
from estimator_fmu.status import Status
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant
from research.nonperiodic import current, records, scoring

APERIODIC = {"aperiodic": True}


def _transition(rate_hz: float, dt: float) -> np.ndarray:
    a1, a2, _, _ = coefficients(5.6, 2.0, rate_hz, dt)
    return np.array([[a1, a2], [1.0, 0.0]])


@pytest.mark.parametrize("rate_hz, dt", [(0.86, 0.04), (1.5, 0.01), (3.0, 0.04)])
def test_the_row_ahead_is_the_transitions_power_and_the_start_its_stationary_variance(rate_hz, dt):
    T = _transition(rate_hz, dt)
    _, _, rho, theta = coefficients(5.6, 2.0, rate_hz, dt)
    for steps in range(6):
        assert np.allclose(ahead_row(rho, theta, steps), np.linalg.matrix_power(T, steps)[0], rtol=0, atol=1e-12)
    # between whole steps the row moves smoothly from one to the next
    a, b = np.array(ahead_row(rho, theta, 2.0)), np.array(ahead_row(rho, theta, 3.0))
    assert np.all(np.abs(np.array(ahead_row(rho, theta, 2.5)) - 0.5 * (a + b)) < np.abs(b - a).max())
    # eq. (2): the variance that T P T^T + diag(q, 0) keeps
    q = 0.25 * dt
    var = stationary_variance(q, T[0, 0], T[0, 1])
    lag = T[0, 0] * var / (1.0 - T[0, 1])  # the lag-one covariance of the stationary AR(2)
    P = np.array([[var, lag], [lag, var]])
    assert np.allclose(T @ P @ T.T + np.diag([q, 0.0]), P, rtol=1e-12)


def test_the_transition_acts_on_the_state_and_the_covariance_of_the_pair_alone():
    n, slot, dt = 6, 4, 0.04
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, n, n))
    P = A @ A.transpose(0, 2, 1)
    x = rng.standard_normal((3, n))
    M = np.concatenate((P, x[:, None, :]), axis=1)
    component = AperiodicComponent(slot, 5.6, 2.0, 0.25, 2.0, 5.0)
    component.dt = dt  # not the first prediction: the variance is P's
    component.predict(M, memoryview(M).cast("B").cast("d"), 0.86, dt)
    F = np.eye(n)
    F[slot:, slot:] = _transition(0.86, dt)
    Q = np.zeros((n, n))
    Q[slot, slot] = 0.25 * dt
    assert np.allclose(M[:, :n], F @ P @ F.T + Q, atol=1e-12)
    assert np.allclose(M[:, n], x @ F.T, atol=1e-12)


def test_the_driving_variance_grows_on_correlated_innovations_and_shrinks_on_alternating_ones():
    dt = 0.04
    lagging, chasing = (AperiodicComponent(6, 5.6, 2.0, 0.25, 2.0, 5.0) for _ in range(2))
    lagging.dt = chasing.dt = dt
    for k in range(100):  # 4 s
        lagging.learn([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
        sign = 1.0 if k % 2 else -1.0
        chasing.learn([sign, sign, sign], [1.0, 1.0, 1.0])
    # log q moves by g dt / tau per unit product: 2 x 0.04 / 5 x 99 products over 4 s
    assert lagging.rate[0] == pytest.approx(0.25 * math.exp(2.0 * dt / 5.0 * 99), rel=1e-9)
    assert chasing.rate[0] == pytest.approx(0.25 * math.exp(-2.0 * dt / 5.0 * 99), rel=1e-9)
    for _ in range(5000):
        lagging.learn([5.0, 5.0, 5.0], [1.0, 1.0, 1.0])
    assert lagging.rate == [aperiodic.HIGH] * 3  # bounded


def test_the_state_saves_the_aperiodic_slots_and_the_learned_driving_variance():
    loop = Loop(STEPPING, APERIODIC)
    _run_until(loop, 3.0)
    core = loop.estimator
    assert core.ekf.aperiodic.rate != [0.25] * 3 and {"ekf.aperiodic.rate", "ekf.aperiodic.last"} <= set(core.state())
    fresh = _continues_identically(loop, 200)
    assert fresh.ekf.aperiodic.rate == core.ekf.aperiodic.rate


def test_f_ahead_carries_d_over_the_horizon():
    loop = Loop({"seed": 2}, APERIODIC)
    _run_until(loop, 3.0)
    ekf = loop.estimator.ekf
    slot = ekf.aperiodic.slot
    ekf.axes.x[:, slot:slot + 2] += 1.0  # D at 1 mm and at rest: 0.12 s on it has decayed to its row's share
    t0, t1 = ekf.aperiodic.row_ahead(0.12)
    with_d = np.array(ahead(ekf, 0.12))
    ekf.axes.x[:, slot:slot + 2] -= 1.0
    assert np.allclose(with_d - np.array(ahead(ekf, 0.12)), t0 + t1) and 0.0 < t0 + t1 < 0.8


@pytest.fixture(scope="module")
def invivo() -> list:
    if not records.INVIVO.exists():
        pytest.skip(f"{records.INVIVO} is not here")
    pytest.importorskip("scipy")
    return records.invivo()


def test_on_the_in_vivo_record_d_halves_the_one_frame_miss_and_a_still_robots_e_stays(invivo):
    for track in invivo:
        periodic = current.replay(track.z, track.dt, estimator={"aperiodic": False})
        with_d = current.replay(track.z, track.dt, estimator={"aperiodic": True})
        miss = {name: scoring.score(track.z, run["predictions"], track.split)[1]
                for name, run in (("periodic", periodic), ("D", with_d))}
        assert miss["D"] < 0.6 * miss["periodic"], track.name  # measured 0.35-0.55 x
        E = with_d["E"][int(10.0 / track.dt):]
        assert math.sqrt(np.mean(np.sum((E - E.mean(axis=0)) ** 2, axis=1))) <= 0.05, track.name  # 0.018-0.042 mm
        # the gate (gate.position 12) takes out the video's frame glitches, no more (without D: up to 2.3 %)
        assert np.mean(with_d["status"] == current.REJECTED) <= 0.01, track.name  # 0-0.67 %


def test_on_the_phantom_record_the_gate_rejects_at_most_one_frame_in_a_hundred_with_d():
    for track in records.phantom():
        run = current.replay(track.z, track.dt, estimator={"aperiodic": True})
        assert np.mean(run["status"] == current.REJECTED) <= 0.01, track.name  # 0-0.27 % (without D: up to 1.07 %)


def test_d_is_not_in_the_papers_filter():
    core = Estimator(EstimatorParameters(aperiodic=True, noise_preset=1), dict(Loop({"seed": 1}).inputs()))
    assert core.ekf.aperiodic is None and core.ekf.layout.aperiodic_slot is None


@pytest.mark.parametrize("seed", [1, 2])
def test_a_slip_goes_to_e_not_to_d(seed):
    # 8 mm in 0.1 s: D takes the first positions of the slip; once it is detected they are E's
    plant = Plant(PlantParameters(seed=seed, slip_time=10.0, slip_distance=8.0, slip_duration=0.1))
    estimator = Estimator(EstimatorParameters(aperiodic=True), dict(plant.outputs))
    errors = []
    for _ in range(1300):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, False)
        errors.append(math.dist([estimator.outputs[f"E.{a}"] for a in "xyz"],
                                [plant.outputs[f"truth.E.{a}"] for a in "xyz"]))
    assert max(errors[1030:]) <= 1.0  # measured 0.52, 0.88 mm (with D's share left in D: 0.73, 1.37)


@pytest.mark.parametrize("noise", [0.3, 2.5])
def test_with_d_no_false_slip_from_stereo_endoscope_to_magnetic_tracker_noise(noise):
    for seed in (1, 2, 3, 4):
        r = closed_loop(30.0, dict(seed=seed, tracker_position_noise_x=noise, tracker_position_noise_y=noise,
                                   tracker_position_noise_z=noise), APERIODIC)
        assert not np.any(r["status"] == Status.DISTURBANCE), f"false slip at {noise} mm, seed {seed}"
        assert not np.any(r["status"] == Status.RESTARTED)
        np.testing.assert_allclose(np.sqrt(r["estimator"].ekf.position_variance), noise, rtol=0.1)  # learned
