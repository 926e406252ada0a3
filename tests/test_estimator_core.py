"""The estimator core against hand-derived cases and against the textbook dense EKF."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from dense_ekf import DenseEKF

from estimator_fmu.blocks import AxisBlocks, QuaternionBlock
from estimator_fmu.disturbance import DisturbanceDetector
from estimator_fmu.ekf import FourierEKF
from estimator_fmu.estimator import Estimator, Status
from estimator_fmu.interface import OUTPUT_NAMES
from estimator_fmu.layout import Layout, Regressor
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.phase import cycle_fraction
from estimator_fmu.prediction import ahead
from estimator_fmu.synchronizer import Arc, Synchronizer, cardiac_arc, respiration_arc
from fmu_common.phase import respiration_phase
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

PAPER = Layout((0, 1, 0), (5, 5, 5))


def measurements(outputs):
    return (np.array([outputs[f"tracker.{a}"] for a in "xyz"]), [outputs[f"tracker.q{c}"] for c in "wxyz"],
            [outputs["resp_rate"], outputs["heart_rate"]])


def test_paper_configuration_has_44_states():
    # 5 cardiac harmonics on x, y, z, one respiration harmonic on y: 30 + 2 + E, Edot, w, q
    assert PAPER.state_size == 44
    axes, slots, omega, q = PAPER.full_indices()
    assert len(axes) == 44 - 6 and (omega, q) == (38, 40)
    assert len(set(zip(axes, slots))) == len(axes)


def test_regressor_is_eq_1_to_3():
    H = Regressor(PAPER)(0.3, 1.1)
    s = PAPER.slices()
    y = H[1]
    assert y[0] == 1.0 and y[1] == 0.0
    assert y[s["a"]][0] == pytest.approx(math.sin(0.3)) and y[s["b"]][0] == pytest.approx(math.cos(0.3))
    np.testing.assert_allclose(y[s["c"]], np.sin(np.arange(1, 6) * 1.1))
    np.testing.assert_allclose(y[s["d"]], np.cos(np.arange(1, 6) * 1.1))
    assert not H[0][s["a"]].any() and not H[2][s["b"]].any()  # no respiration on x and z


def test_prediction_moves_E_by_the_drive_velocity_and_resets_Edot():
    n = PAPER.block_size
    x, P = np.zeros((3, n)), np.tile(np.eye(n), (3, 1, 1))
    P[:, 1, :] = P[:, :, 1] = 0.0
    blocks = AxisBlocks(x, P)
    blocks.predict(0.01, np.array([16.0, 0.0, -4.0]), np.full((3, n), 1e-6))
    np.testing.assert_allclose(blocks.x[:, 0], [0.16, 0.0, -0.04])
    np.testing.assert_allclose(blocks.x[:, 1], [16.0, 0.0, -4.0])
    assert blocks.P[0, 1, 1] == 1e-6 and blocks.P[0, 0, 0] == pytest.approx(1 + 1e-6)
    blocks.predict(0.01, None, np.full((3, n), 1e-6))
    assert not blocks.x[:, 1].any() and blocks.P[0, 1, 1] == 1e-6


def test_scalar_update_matches_the_textbook_kalman_update():
    rng = np.random.default_rng(3)
    n = 6
    A = rng.standard_normal((3, n, n))
    P = A @ A.transpose(0, 2, 1) + np.eye(n)
    x = rng.standard_normal((3, n))
    H = rng.standard_normal((3, n))
    z = rng.standard_normal(3)
    r = 0.7
    blocks = AxisBlocks(x.copy(), P.copy())
    blocks.update(*blocks.innovation(z, H, r))
    for j in range(3):
        h = H[j][None, :]
        S = h @ P[j] @ h.T + r
        K = P[j] @ h.T / S
        np.testing.assert_allclose(blocks.x[j], x[j] + (K * (z[j] - h @ x[j])).ravel())
        np.testing.assert_allclose(blocks.P[j], (np.eye(n) - K @ h) @ P[j] @ (np.eye(n) - K @ h).T + r * K @ K.T,
                                   atol=1e-12)
    assert np.array_equal(blocks.P, blocks.P.transpose(0, 2, 1))  # exactly symmetric


def test_the_update_takes_the_corrected_innovation_as_floats_too_and_only_its_own_product():
    rng = np.random.default_rng(4)
    n = 6
    A = rng.standard_normal((3, n, n))
    P, x, H = A @ A.transpose(0, 2, 1) + np.eye(n), rng.standard_normal((3, n)), rng.standard_normal(n)
    as_array, as_floats = AxisBlocks(x.copy(), P.copy()), AxisBlocks(x.copy(), P.copy())
    nu, S, MHt = as_array.innovation(np.zeros(3), H, 0.5)
    as_array.update(np.array(nu), np.array(S), MHt)
    nu, S, MHt = as_floats.innovation([0.0, 0.0, 0.0], H, 0.5)
    as_floats.update(tuple(nu), S, MHt)
    assert np.array_equal(as_array.M, as_floats.M)
    with pytest.raises(ValueError, match="its own last innovation"):
        as_floats.update(nu, S, MHt.copy())


def test_state_and_covariance_stay_views_of_one_matrix_through_a_copy():
    # a state restored by the FMU slave is deep-copied: x, P and the diagonal must be M's again,
    # or the prediction's process noise and the update would reach a detached array
    ekf = FourierEKF(EstimatorParameters(), np.array([1.0, 2.0, 3.0]), [1.0, 0.0, 0.0, 0.0], [0.25, 1.5])
    blocks = copy.deepcopy(ekf.axes)
    n = blocks.M.shape[2]
    for view in (blocks.x, blocks.P, blocks._diagonal, blocks._b, blocks._g_row):
        assert np.shares_memory(view, blocks.M) or np.shares_memory(view, blocks._MHt) or \
            np.shares_memory(view, blocks._g)
    blocks.predict(0.01, None, np.full((3, n), 0.5))
    assert blocks.M[0, 0, 0] == ekf.axes.M[0, 0, 0] + 0.5 and blocks.x is not ekf.axes.x
    blocks.x[:, 0] = 7.0
    assert np.all(blocks.M[:, n, 0] == 7.0)


PHASE_DIFFUSION = dict(process_cardiac_phase=0.3, process_respiration_phase=0.05, harmonics_respiration_x=2,
                       harmonics_respiration_y=3, harmonics_respiration_z=1, harmonics_cardiac_y=4)


@pytest.mark.parametrize("settings", [{}, PHASE_DIFFUSION], ids=["defaults", "phase-diffusion"])
def test_block_filter_is_the_dense_ekf_while_the_robot_steps(settings):
    # the textbook EKF takes w from the readouts alone: the same filter with rate_from_motion off
    # (and the learned variances held: the aperiodic component's driving variance as the noise's)
    # the aperiodic component D modelled: its phasor's decay is the textbook F's pair of diagonal items
    settings = dict(settings, rate_from_motion=False, noise_learning=False, aperiodic=True, aperiodic_learning_gain=0.0)
    plant = Plant(PlantParameters(operator_step_interval=1.5, operator_start_time=0.5, robot_turn_angle=10.0,
                                    operator_direct=True, ecg_oracle=True))
    o = plant.outputs
    ekf = FourierEKF(EstimatorParameters(**settings), *measurements(o))
    dense = DenseEKF(FourierEKF(EstimatorParameters(**settings), *measurements(o)))  # its own model instance
    assert bool(ekf._phase_noise) == (len(settings) > 4) and ekf.aperiodic is not None
    worst = 0.0
    for _ in range(800):
        position, quaternion, rates = measurements(o)
        ekf.update_position(*ekf.position_innovation(position))
        ekf.update_quaternion(quaternion)
        ekf.update_rates(rates)
        dense.update(position, np.array(quaternion), np.array(rates))
        speed, free = 0.5 * (o["drive.vL"] + o["drive.vR"]), not o["suction.front"]
        ekf.predict(0.01, speed, free)
        dense.predict(0.01, speed, free)
        plant.step(0.01, o["step_request"])
        worst = max(worst, np.abs(ekf.state_vector() - dense.x).max(), np.abs(ekf.covariance() - dense.P).max())
    assert o["truth.step_count"] >= 4 and ekf.turn.learned
    assert worst < 1e-9


def test_covariance_stays_symmetric_positive_definite():
    plant = Plant(PlantParameters(operator_step_interval=2.0, operator_start_time=1.0, slip_time=4.0, operator_direct=True))
    estimator = Estimator(EstimatorParameters(), dict(plant.outputs))
    for _ in range(800):
        command = estimator.outputs["step_command"]
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, command)
    P = estimator.ekf.covariance()
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0


def test_velocity_is_U_along_the_robot_x_axis_in_the_world_frame():
    # a 90 degree turn about z takes the robot's x axis onto the world's y axis (eq. 5)
    ekf = FourierEKF(EstimatorParameters(), np.zeros(3), [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], [0.25, 1.16])
    np.testing.assert_allclose(ekf.velocity(10.0, True), [0.0, 10.0, 0.0], atol=1e-12)
    assert ekf.velocity(10.0, False) is None


def test_quaternion_accepts_q_and_minus_q_and_stays_unit():
    a = QuaternionBlock([1.0, 0.0, 0.0, 0.0], 1e-3)
    b = QuaternionBlock([1.0, 0.0, 0.0, 0.0], 1e-3)
    z = np.array([0.99, 0.1, 0.0, 0.05])
    a.update(list(z), 1e-3)
    b.update(list(-z), 1e-3)
    np.testing.assert_allclose(a.q, b.q)
    assert math.isclose(sum(c * c for c in a.q), 1.0)


def test_position_residuals_do_not_rotate_the_quaternion():
    # Biased positions while stepping: the coupled EKF would turn q to explain them. (A
    # detected disturbance may widen q's variance; that is switched off here.)
    def run(bias):
        plant = Plant(PlantParameters(operator_step_interval=1.5, operator_start_time=0.5, operator_direct=True))
        estimator = Estimator(EstimatorParameters(disturbance_quaternion=0.0, synchronize=False), dict(plant.outputs))
        for k in range(400):
            inputs = dict(plant.outputs)
            if k > 100:
                inputs["tracker.x"] += bias
            command = estimator.outputs["step_command"]
            estimator.step(inputs, 0.01)
            plant.step(0.01, command)
        return np.array(estimator.ekf.quaternion.q)
    np.testing.assert_array_equal(run(0.0), run(3.0))


def test_cycle_fraction_is_zero_at_the_fundamental_peak():
    # a sin(phi) + b cos(phi) peaks at phi = atan2(a, b)
    a, b = 0.3, -0.8
    assert cycle_fraction(math.atan2(a, b), a, b) == pytest.approx(0.0, abs=1e-12)
    assert cycle_fraction(math.atan2(a, b) + math.pi / 2, a, b) == pytest.approx(0.25)


@pytest.mark.parametrize("ratio", [1.0, 0.5, 2.0])
def test_respiration_phase_follows_shechter_for_unequal_breaths(ratio):
    # the one definition plant and estimator share (fmu_common.phase): inspiration takes
    # ie / (1 + ie) of the breath and runs 0..1, expiration runs -1..0
    f_i = ratio / (1 + ratio)
    assert respiration_phase(0.5 * f_i, ratio) == pytest.approx(0.5)  # mid-inspiration
    assert respiration_phase(f_i + 0.5 * (1 - f_i), ratio) == pytest.approx(-0.5)  # mid-expiration
    assert respiration_phase(0.0, ratio) == 0.0  # end-expiration
    assert respiration_phase(ratio / (1 + ratio), ratio) == pytest.approx(-1.0)  # end-inspiration


def test_windows_as_arcs_of_the_cycle():
    resp = respiration_arc(-0.75, 0.0, 1.0)  # the last three quarters of expiration
    assert (resp.start, resp.length) == pytest.approx((0.625, 0.375))
    assert resp.contains(0.7) and resp.contains(0.0) and not resp.contains(0.3)
    card = cardiac_arc(0.17, 0.67)
    assert card.contains(0.17) and card.contains(0.5) and not card.contains(0.8)
    shrunk = card.shrunk(0.02)
    assert not shrunk.contains(0.18) and shrunk.contains(0.2)
    assert respiration_arc(-1.0, 1.0, 1.0).length == pytest.approx(1.0)


def test_an_arc_with_a_margin_is_its_shrunk_arc_away_from_the_edges():
    rng = np.random.default_rng(5)
    for start, length, margin in zip(rng.random(200), 0.9 * rng.random(200), 0.05 * rng.random(200)):
        arc, inner = Arc(start, length), Arc(start, length).shrunk(margin)
        for fraction in rng.random(50):
            from_edges = min((fraction - inner.start) % 1.0, (inner.start - fraction) % 1.0,
                             abs((fraction - inner.start) % 1.0 - inner.length))
            if from_edges > 1e-9:  # at an edge the two round differently (Arc.contains says why)
                assert arc.contains(fraction, margin) == inner.contains(fraction)


def test_a_window_over_the_whole_cycle_holds_every_fraction_whatever_the_margin():
    whole = cardiac_arc(0.0, 1.0)
    assert whole.shrunk(0.1) is whole
    assert all(whole.contains(f, margin) for f in np.linspace(0.0, 1.0, 101) for margin in (0.0, 0.05, 0.2))
    sync = Synchronizer(respiration_arc(-1.0, 0.0, 1.0), whole, 0.0, 0.0, True)
    assert all(sync.permitted(0.5, f, 0.25, 1.2, cardiac_spread=0.5) for f in np.linspace(0.0, 1.0, 41))


def make_synchronizer(enabled=True, delay=0.0):
    return Synchronizer(respiration_arc(-0.75, 0.0, 1.0), cardiac_arc(0.17, 0.67), delay, 0.0, enabled)


def test_synchronizer_judges_the_windows_at_the_predicted_onset():
    sync = make_synchronizer(delay=0.1)
    # cardiac at 0.10 now; at 1.2 Hz it is at 0.22 at the onset, inside [0.17, 0.67]
    assert sync.permitted(0.7, 0.10, 0.25, 1.2)
    # cardiac at 0.60 now is 0.72 at the onset: outside
    assert not sync.permitted(0.7, 0.60, 0.25, 1.2)
    assert make_synchronizer(delay=0.0).permitted(0.7, 0.60, 0.25, 1.2)


def test_a_request_waits_until_it_can_pass():
    sync = make_synchronizer()
    assert not sync.command(request=True, robot_idle=True, permitted=False)
    assert not sync.command(request=False, robot_idle=True, permitted=False)  # still waiting
    assert sync.command(request=False, robot_idle=True, permitted=True)       # passes when permitted
    assert not sync.command(request=False, robot_idle=True, permitted=True)   # once


def test_without_synchronization_requests_pass_at_once_but_not_mid_step():
    sync = make_synchronizer(enabled=False)
    assert not sync.command(request=True, robot_idle=False, permitted=False)
    assert sync.command(request=False, robot_idle=True, permitted=False)


def test_disturbance_detector_fires_on_a_bias_not_on_noise():
    rng = np.random.default_rng(0)
    quiet = DisturbanceDetector(0.08, 25.0, 2.0)
    alarms = sum(quiet.check(list(rng.normal(0, 1.4, 3)), [1.96] * 3, 0.01) is not None for _ in range(3000))
    assert alarms <= 3
    biased = DisturbanceDetector(0.08, 25.0, 2.0)
    fired = [biased.check(list(rng.normal(0, 1.4, 3) + [3.0, 0, 0]), [1.96] * 3, 0.01) for _ in range(30)]
    assert any(f is not None for f in fired)


def converged_estimator(**settings):
    plant = Plant(PlantParameters())
    estimator = Estimator(EstimatorParameters(**settings), dict(plant.outputs))
    for _ in range(500):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, False)
    return plant, estimator


def test_a_jump_is_rejected_and_a_lasting_one_is_followed_as_unmodelled_motion():
    plant, estimator = converged_estimator()
    jumped = dict(plant.outputs, **{"tracker.x": plant.outputs["tracker.x"] + 40.0})
    estimator.step(jumped, 0.01)
    assert estimator.status == Status.REJECTED
    statuses = []
    for _ in range(30):
        estimator.step(jumped, 0.01)
        statuses.append(Status(estimator.outputs["status"]))
    assert Status.DISTURBANCE in statuses and Status.RESTARTED not in statuses
    assert estimator.outputs["E.x"] == pytest.approx(jumped["tracker.x"], abs=1.0)  # within 0.3 s


def test_a_run_of_rejections_restarts_the_filter():
    plant, estimator = converged_estimator(disturbance_threshold=1e9)  # no disturbance detection
    jumped = dict(plant.outputs, **{"tracker.x": plant.outputs["tracker.x"] + 40.0})
    estimator.step(jumped, 0.01)
    statuses = []
    for _ in range(30):
        estimator.step(jumped, 0.01)
        statuses.append(estimator.outputs["status"])
    restart = statuses.index(Status.RESTARTED)  # after gate.reinit_time (0.25 s) of rejections
    assert 23 <= restart <= 24 and all(s == Status.REJECTED for s in statuses[:restart])  # 25 samples at 100 Hz
    assert estimator.outputs["E.x"] == pytest.approx(jumped["tracker.x"])  # restarted at the new position


@pytest.mark.parametrize("change, message", [
    (dict(harmonics_cardiac_x=0, harmonics_cardiac_y=0, harmonics_cardiac_z=0, harmonics_respiration_y=0), "harmonics"),
    (dict(window_cardiac_lower=0.7), "window.cardiac.lower"),
    (dict(measurement_position=-1.0), "measurement.position"),
    (dict(process_cardiac=-1e-3), "process.cardiac"),
    (dict(phase_axis_respiration=0), "phase_axis.respiration"),
])
def test_bad_parameters_name_the_parameter(change, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        EstimatorParameters(**change).validate()


def test_the_papers_settings_keep_q_on_track_while_stepping():
    # the plain coupled filter with these settings turns q 20 to 30 degrees off while stepping
    plant = Plant(PlantParameters(operator_step_interval=3.0, operator_start_time=5.0, operator_direct=False))
    estimator = Estimator(EstimatorParameters(noise_preset=1, synchronize=False), dict(plant.outputs))
    worst, E_error = 0.0, []
    for k in range(3000):
        command = estimator.outputs["step_command"]
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, command)
        q = np.array([estimator.outputs[f"q.{c}"] for c in "wxyz"])
        truth = np.array([plant.outputs[f"truth.q{c}"] for c in "wxyz"])
        if plant.outputs["truth.stepping"]:
            worst = max(worst, math.degrees(2 * math.acos(min(1.0, abs(q @ truth)))))
        if k > 1000:
            E_error.append(np.linalg.norm([estimator.outputs[f"E.{a}"] - plant.outputs[f"truth.E.{a}"] for a in "xyz"]))
    assert plant.outputs["truth.step_count"] >= 7
    assert worst <= 2.0
    assert max(E_error) <= 1.0 and Status(estimator.outputs["status"]) != Status.RESTARTED


def test_a_non_finite_state_restarts_the_filter_and_no_output_is_nan():
    plant = Plant(PlantParameters())
    estimator = Estimator(EstimatorParameters(), dict(plant.outputs))
    for _ in range(300):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, False)
    estimator.ekf.axes.P[1, 3, 3] = float("nan")  # the covariance turns non-finite
    estimator.step(dict(plant.outputs), 0.01)
    assert Status(estimator.outputs["status"]) == Status.RESTARTED
    assert all(math.isfinite(v) for v in estimator.outputs.values() if isinstance(v, float))
    assert estimator.outputs["E.x"] == pytest.approx(plant.outputs["tracker.x"])  # from the measurement


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_slip_too_fast_for_the_gate_is_absorbed_without_a_restart(seed):
    # 8 mm in 0.1 s: its first positions are beyond the gate, and they still count as evidence
    plant = Plant(PlantParameters(seed=seed, slip_time=10.0, slip_distance=8.0, slip_duration=0.1))
    estimator = Estimator(EstimatorParameters(), dict(plant.outputs))
    statuses, errors = [], []
    for _ in range(1300):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, False)
        statuses.append(estimator.outputs["status"])
        errors.append(math.dist([estimator.outputs[f"E.{a}"] for a in "xyz"],
                                [plant.outputs[f"truth.E.{a}"] for a in "xyz"]))
    assert Status.RESTARTED not in statuses and Status.REJECTED in statuses[1000:1020]
    assert max(errors[1030:]) <= 1.0  # within 1 mm by 0.2 s after the slip ends (a restart takes 1.7 s)


def _tracking(**settings) -> tuple[Estimator, Plant]:
    plant = Plant(PlantParameters(operator_start_time=2.0, operator_steps=1))
    estimator = Estimator(EstimatorParameters(**settings), dict(plant.outputs))
    for _ in range(250):
        estimator.step(dict(plant.outputs), 0.01)
        plant.step(0.01, bool(estimator.outputs["step_command"]))
    return estimator, plant


def test_every_vector_output_is_its_named_source_in_the_filter():
    estimator, _ = _tracking(prediction_direct=False)  # F and F_ahead the model's (tests/test_direct.py: the blend)
    out, ekf = estimator.outputs, estimator.ekf
    assert estimator.converged and list(out) == list(OUTPUT_NAMES)  # no name but the interface's written
    F, R = ekf.position_and_respiration()
    sources = {"E": ekf.E, "F": F, "R": R, "C": F - ekf.E - R, "Edot": ekf.Edot,
               "F_ahead": ahead(ekf, estimator.params.prediction_horizon)}
    for vector, values in sources.items():
        assert [out[f"{vector}.{a}"] for a in "xyz"] == list(values), vector
    assert [out[f"q.{c}"] for c in "wxyz"] == ekf.quaternion.q
    assert out["resp_rate_est"] == ekf.frequencies.omega[0] / (2 * math.pi)
    assert out["status"] == estimator.status


def test_the_outputs_do_not_depend_on_the_interface_s_order(monkeypatch):
    # the core imported anew from an interface whose outputs are in another order
    import importlib

    import estimator_fmu.estimator as core
    import estimator_fmu.interface as interface
    reference, _ = _tracking()
    permuted = tuple(OUTPUT_NAMES[i] for i in np.random.default_rng(0).permutation(len(OUTPUT_NAMES)))
    monkeypatch.setattr(interface, "OUTPUT_NAMES", permuted)
    try:
        importlib.reload(core)
        plant = Plant(PlantParameters(operator_start_time=2.0, operator_steps=1))
        shuffled = core.Estimator(EstimatorParameters(), dict(plant.outputs))
        for _ in range(250):
            shuffled.step(dict(plant.outputs), 0.01)
            plant.step(0.01, bool(shuffled.outputs["step_command"]))
    finally:
        monkeypatch.undo()
        importlib.reload(core)
    assert list(shuffled.outputs) == list(permuted) and shuffled.outputs == reference.outputs
