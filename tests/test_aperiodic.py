"""The aperiodic component D of each axis (estimator_fmu.aperiodic): its transition, its row
ahead, its learned driving variance, the state that saves it, and what it does on a real heart."""
from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import closed_loop
from test_estimator_state import STEPPING, Loop, _continues_identically, _run_until

from estimator_fmu import aperiodic
from estimator_fmu.aperiodic import AperiodicComponent
from estimator_fmu.estimator import Estimator
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.prediction import ahead
from estimator_fmu.status import Status
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant
from research.nonperiodic import current, records, scoring

APERIODIC = {"aperiodic": True}


@pytest.mark.parametrize("rate_hz, dt", [(0.86, 0.04), (1.2, 0.01), (3.0, 0.01)])
def test_the_phasor_is_the_ar2_it_stands_for(rate_hz, dt):
    rho, theta = aperiodic.decay(5.6, dt), aperiodic.turn(2, rate_hz, dt)
    a1, a2 = 2.0 * rho * math.cos(theta), -rho * rho
    T = np.array([[a1, a2], [1.0, 0.0]])  # eq. (5)'s AR(2) on [D, D_prev]
    phase = 0.7 + theta * np.arange(200)
    h = np.stack((np.sin(phase), np.cos(phase)), axis=1)  # eq. (2)'s row along the steps
    g = np.stack((np.cos(phase), -np.sin(phase)), axis=1)  # eq. (3)'s kick direction
    # a kick r = 1 / sin(theta) in the step from 0 to 1 (u = 1): D m steps on is the AR(2)'s response
    kick = g[0] / math.sin(theta)
    for m in range(1, 40):
        assert h[m] @ (rho ** (m - 1) * kick) == pytest.approx(np.linalg.matrix_power(T, m - 1)[0, 0], abs=1e-9)
    assert h[0] @ kick == pytest.approx(0.0, abs=1e-12)  # a kick moves D's rate, not D
    # the covariance of the phasor: from eq. (6)'s start, h P h^T stays D's stationary variance
    q = 0.25 * dt
    var = aperiodic.stationary_variance(q, rho, theta)
    u = q * math.sin(theta) ** 2  # the AR(2)'s driving variance (eq. 5)
    lag = a1 * var / (1.0 - a2)
    assert np.allclose(T @ np.array([[var, lag], [lag, var]]) @ T.T + np.diag([u, 0.0]), [[var, lag], [lag, var]])
    # about the continuous oscillator's q_D / (4 beta) at any step (25 frames/s: 1.23 x, 100: 1.06 x)
    assert var == pytest.approx(0.25 / (4 * 5.6), rel=0.25)
    P = np.zeros((2, 2))
    for k in range(199):
        P = rho * rho * P + q * np.outer(g[k], g[k])
    assert h[199] @ P @ h[199] == pytest.approx(var, rel=1e-6)


def test_the_transition_acts_on_the_state_and_the_covariance_of_the_pair_alone():
    n, slot, dt = 6, 4, 0.04
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, n, n))
    P = A @ A.transpose(0, 2, 1)
    x = rng.standard_normal((3, n))
    M = np.concatenate((P, x[:, None, :]), axis=1)
    component = AperiodicComponent(slot, 5.6, 2, 0.25, 2.0, 5.0)
    component.dt = dt  # not the first prediction: the variance is P's
    component.phase = 0.4  # psi at the step's start, and h there (the regressor's rows)
    component.rows(np.zeros(n), np.zeros(n), 0.0, 0.0)
    component.predict(M, memoryview(M).cast("B").cast("d"), 0.86, dt)
    rho, theta = math.exp(-5.6 * dt), aperiodic.turn(2, 0.86, dt)
    F = np.eye(n)
    F[slot, slot] = F[slot + 1, slot + 1] = rho
    Q = np.zeros((n, n))
    g = np.array([math.cos(0.4), -math.sin(0.4)])
    Q[slot:, slot:] = 0.25 * dt * np.outer(g, g)
    x_now, P_now = component.physical(M[:, n], M[:, :n])  # the phasor itself (eq. 4's y / G)
    assert np.allclose(P_now, F @ P @ F.T + Q, atol=1e-12)
    assert np.allclose(x_now, x @ F.T, atol=1e-12)
    assert component.phase == pytest.approx(0.4 + theta)  # and psi turns at the resonance
    # y's transition is the identity: its row and kick carry the decay, and renormalizing keeps D
    assert component.growth == pytest.approx(1.0 / rho) and np.array_equal(M[:, n, :slot], x[:, :slot])
    for _ in range(200):
        component.rows(np.zeros(n), np.zeros(n), 0.0, 0.0)
        component.predict(M, memoryview(M).cast("B").cast("d"), 0.86, dt)
    assert 1.0 <= component.growth <= aperiodic.RENORMALIZE / rho
    before = component.physical(M[:, n], M[:, :n])
    component.renormalize(M)
    assert component.growth == 1.0 and np.allclose(M[:, n], before[0]) and np.allclose(M[:, :n], before[1])
    # the first prediction starts p and q at D's stationary variance
    fresh = AperiodicComponent(slot, 5.6, 2, 0.25, 2.0, 5.0)
    fresh.phase = 0.4
    fresh.rows(np.zeros(n), np.zeros(n), 0.0, 0.0)
    M = np.zeros((3, n + 1, n))
    fresh.predict(M, memoryview(M).cast("B").cast("d"), 0.86, dt)
    start = aperiodic.stationary_variance(0.25 * dt, rho, theta)
    assert np.allclose(fresh.physical(M[:, n], M[:, :n])[1][:, slot:, slot:], rho * rho * start * np.eye(2) + Q[slot:, slot:], rtol=1e-12)


def test_the_driving_variance_grows_on_correlated_innovations_and_shrinks_on_white_or_alternating_ones():
    dt = 0.04
    lagging, chasing, white = (AperiodicComponent(6, 5.6, 2.0, 0.25, 2.0, 5.0) for _ in range(3))
    lagging.dt = chasing.dt = white.dt = dt
    rng = np.random.default_rng(4)
    for k in range(100):  # 4 s
        lagging.learn([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
        sign = 1.0 if k % 2 else -1.0
        chasing.learn([sign, sign, sign], [1.0, 1.0, 1.0])
        white.learn(list(rng.standard_normal(3)), [1.0, 1.0, 1.0])
    # log q moves by g dt / tau per unit product less the floor: 2 x 0.04 / 5 x 99 products over 4 s
    floor = aperiodic.CORRELATION_FLOOR
    assert lagging.rate[0] == pytest.approx(0.25 * math.exp(2.0 * dt / 5.0 * (99 * (1.0 - floor) - floor)), rel=1e-9)
    assert chasing.rate[0] == pytest.approx(0.25 * math.exp(2.0 * dt / 5.0 * (99 * (-1.0 - floor) - floor)), rel=1e-9)
    assert max(white.rate) < 0.25  # white innovations: q_D fades
    for _ in range(5000):
        lagging.learn([5.0, 5.0, 5.0], [1.0, 1.0, 1.0])
    assert lagging.rate == [aperiodic.HIGH] * 3  # bounded


def test_the_state_saves_the_aperiodic_slots_and_the_learned_driving_variance():
    loop = Loop(STEPPING, APERIODIC)
    _run_until(loop, 3.0)
    core = loop.estimator
    assert core.ekf.aperiodic.rate != [2.0] * 3 and {"ekf.aperiodic.rate", "ekf.aperiodic.last"} <= set(core.state())
    fresh = _continues_identically(loop, 200)
    assert fresh.ekf.aperiodic.rate == core.ekf.aperiodic.rate


def test_f_ahead_carries_d_over_the_horizon():
    loop = Loop({"seed": 2}, APERIODIC)
    _run_until(loop, 3.0)
    ekf = loop.estimator.ekf
    slot, h = ekf.aperiodic.slot, 0.12
    G = ekf.aperiodic.growth  # the blocks hold G times the phasor (aperiodic, eq. 4)
    ekf.axes.x[:, slot:slot + 2] += G  # the phasor at (1, 1) mm: D ahead is its row there, decayed (eq. 7)
    with_d = np.array(ahead(ekf, h))
    ekf.axes.x[:, slot:slot + 2] -= G
    advanced = ekf.aperiodic.phase + 2.0 * ekf.frequencies.omega[1] * h
    expected = math.exp(-5.6 * h) * (math.sin(advanced) + math.cos(advanced))  # aperiodic.damping 5.6 /s
    assert np.allclose(with_d - np.array(ahead(ekf, h)), expected, rtol=0, atol=1e-12)
    # and F_ahead at the filter's own horizon is the same row's
    horizon = loop.estimator.params.prediction_horizon
    assert ekf.regressor.ahead[slot:slot + 2].tolist() == list(ekf.aperiodic.row_ahead(ekf.frequencies.omega[1], horizon))


@pytest.fixture(scope="module")
def invivo() -> list:
    if not records.INVIVO.exists():
        pytest.skip(f"{records.INVIVO} is not here")
    pytest.importorskip("scipy")
    return records.invivo()


def test_on_the_in_vivo_record_d_cuts_the_one_frame_miss_by_a_third_or_more_and_a_still_robots_e_stays(invivo):
    for track in invivo:
        # the model's own forecast: the direct predictor (estimator_fmu.direct), which blends in the
        # recent motion, would narrow the gap it measures
        periodic = current.replay(track.z, track.dt, estimator={"aperiodic": False, "prediction.direct": False})
        with_d = current.replay(track.z, track.dt, estimator={"aperiodic": True, "prediction.direct": False})
        miss = {name: scoring.score(track.z, run["predictions"], track.split)[1]
                for name, run in (("periodic", periodic), ("D", with_d))}
        assert miss["D"] < 0.7 * miss["periodic"], track.name  # measured 0.52-0.65 x
        E = with_d["E"][int(10.0 / track.dt):]
        assert math.sqrt(np.mean(np.sum((E - E.mean(axis=0)) ** 2, axis=1))) <= 0.08, track.name  # 0.045-0.063 mm (without D: up to 0.49)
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
