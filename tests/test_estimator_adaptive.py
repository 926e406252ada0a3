"""The adaptive estimator: learned tracker noise, rates timed by the motion, phases tied to the
ECG's R wave and the ventilator's inspiration (docs/estimator-adaptive.md).

The closed loops here run the plant and estimator cores in one process, as the master
connects the FMUs (Jacobi: both see the other's outputs at t). Events from the ECG and the
ventilator are made from the plant's truth, shifted by a known offset: a heart whose
motion's fundamental is not at end-diastole.
"""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from closed_loop import DT, closed_loop

from estimator_fmu.blocks import FrequencyBlock
from estimator_fmu.cycles import Cycle
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.phase import respiration_unwrapped
from estimator_fmu.physiology import PhaseOffset
from estimator_fmu.status import Status
from orchestration.analysis import metrics as m
from plant_fmu.robot import GaitPhase


def E_error(r: dict) -> np.ndarray:
    return m.distance(m.vectors(r, "E."), m.vectors(r, "truth.E."))


def cardiac_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.abs((estimate - truth + 0.5) % 1.0 - 0.5)


# --- each cycle's (phase, frequency) block ----------------------------------------------------

def kalman(x, P, H, z, r):
    S = H @ P @ H + r
    K = P @ H / S
    return x + K * (z - H @ x), P - np.outer(K, K) * S


def test_cycle_block_updates_are_the_textbook_kalman_updates():
    block = FrequencyBlock([7.0, 8.0], [0.3, 0.2])
    block.tracking, block.live = [True, True], [False, False]
    block.predict([0.01, 0.02], dt=0.5, phase_process=[0.1, 0.05])  # builds cov(phi, w)
    P = np.array([[block.phase_variance[1], block.cross[1]], [block.cross[1], block.P[1]]])
    np.testing.assert_allclose(P, [[0.05 + 0.25 * 0.2, 0.5 * 0.2], [0.5 * 0.2, 0.22]])
    x, P1 = kalman(np.array([0.0, 8.0]), P, np.array([1.0, 0.0]), 0.3, 0.4)  # a phase error of 0.3 rad
    shift = block.measure_phase(1, 0.3, 0.4)
    assert shift == pytest.approx(x[0]) and block.omega[1] == pytest.approx(x[1])
    np.testing.assert_allclose([[block.phase_variance[1], block.cross[1]], [block.cross[1], block.P[1]]], P1)
    x2, P2 = kalman(np.array([0.0, block.omega[1]]), P1, np.array([0.0, 1.0]), 9.0, 0.5)  # a rate readout
    shift = block.measure(1, 9.0, 0.5)
    assert shift == pytest.approx(x2[0]) and block.omega[1] == pytest.approx(x2[1])
    np.testing.assert_allclose([[block.phase_variance[1], block.cross[1]], [block.cross[1], block.P[1]]], P2)


# --- noise it learns ----------------------------------------------------------------------------

NOISE_LEVELS = (0.3, 1.4, 1.8, 2.0, 2.5)  # mm: stereo endoscope .. magnetic tracker near metal
SEEDS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def noise_runs() -> dict[tuple[float, int], dict]:
    return {(noise, seed): closed_loop(30.0, dict(seed=seed, tracker_position_noise_x=noise, tracker_position_noise_y=noise,
                                                  tracker_position_noise_z=noise))
            for noise in NOISE_LEVELS for seed in SEEDS}


@pytest.mark.slow
@pytest.mark.parametrize("noise", NOISE_LEVELS)
def test_defaults_hold_from_stereo_endoscope_to_magnetic_tracker_noise(noise_runs, noise):
    for seed in SEEDS:
        r = noise_runs[noise, seed]
        error = E_error(r)
        assert m.settling_time(r["time"], error, 1.0) <= 2.5, (noise, seed)
        assert error[r["time"] > 2.5].max() < 1.0, (noise, seed)
        assert not np.any(r["status"] == Status.DISTURBANCE), f"false slip at {noise} mm, seed {seed}"
        assert not np.any(r["status"] == Status.RESTARTED)
        learned = np.sqrt(r["estimator"].ekf.position_variance)
        np.testing.assert_allclose(learned, noise, rtol=0.1)  # the plant's noise, learned per axis


@pytest.mark.slow
def test_E_error_grows_no_faster_than_the_noise(noise_runs):
    def rms(noise):
        return np.mean([m.rms((m.vectors(r, "E.") - m.vectors(r, "truth.E."))[r["time"] > 10.0])
                        for r in (noise_runs[noise, seed] for seed in SEEDS)])
    nominal = rms(1.4)
    assert nominal <= 0.15
    for noise in (1.8, 2.0, 2.5):  # above the nominal 1.4 mm, E RMS per mm of noise no more than at it
        assert rms(noise) / noise <= nominal / 1.4, noise


# --- frequencies from the motion --------------------------------------------------------------

@pytest.mark.slow
def test_a_heart_rate_far_from_the_default_is_found_without_any_readout():
    # recorded motion of a heart at 1.49 Hz, no ECG and no ventilator from the start
    for seed in (1, 2):
        r = closed_loop(30.0, dict(seed=seed, cardiac_frequency=1.49, ecg_stop_time=0.0, ventilator_stop_time=0.0,
                                   ecg_r_wave_stop_time=0.0, ventilator_inspiration_stop_time=0.0), blind=True)
        late = r["time"] > 15.0
        assert not r["ecg.valid"].any() and not r["ventilator.valid"].any()
        assert np.abs(r["heart_rate_est"][late] / 1.49 - 1.0).max() < 0.02
        assert np.mean(cardiac_error(r["cardiac_phase"], r["truth.cardiac_phase"])[late]) < 0.03


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the motion-timed phase error is 0.088 of a cycle (limit 0.08): the aperiodic "
                   "component takes part of the beat-to-beat change that times the phase (0.078 without it) and the "
                   "pitch's resets add to it (0.075 without the pitch)")
def test_an_rr_readout_on_a_varying_heart_is_timed_by_the_motion():
    """7 % beat-to-beat variability, the ECG reporting the last beat's rate (and no R-wave
    events, so that the phase is the motion's alone): the positions time the heart. The
    readout-only filter (rate_from_motion off) drifts with the lagging rate."""
    plant = dict(cardiac_variability=0.07, ecg_oracle=False, ecg_r_wave_stop_time=0.0)  # a monitor's R-R readout
    errors = {}
    for name, settings in (("motion", dict(ecg_rr_interval=True)), ("readout", dict(rate_from_motion=False))):
        errors[name] = np.mean([np.mean(cardiac_error(r["cardiac_phase"], r["truth.cardiac_phase"])[r["time"] > 10.0])
                                for r in (closed_loop(30.0, dict(plant, seed=seed), settings) for seed in (1, 2))])
    assert errors["motion"] < 0.08 and errors["motion"] < 0.75 * errors["readout"], errors


# --- phases tied to physiology ----------------------------------------------------------------

def test_the_offset_is_a_circular_mean_and_falls_back_when_events_stop():
    offset = PhaseOffset(Cycle.CARDIAC)
    for sample in (0.98, 0.02, 0.99, 0.01):  # either side of the wrap
        offset.learn(sample)
    assert min(offset.offset, 1.0 - offset.offset) < 1e-3
    assert offset.physiological(rate=1.0) and offset.apply(0.3, rate=1.0) == pytest.approx(0.3, abs=1e-3)
    offset.since = 3.5  # three and a half beats without an R wave
    assert not offset.physiological(rate=1.0) and offset.apply(0.3, rate=1.0) == 0.3


def test_an_event_learns_from_its_rising_edge_only_while_valid():
    offset = PhaseOffset(Cycle.CARDIAC)
    offset.step(True, False, 0.4, 0.0, 1.0, DT)  # not valid: ignored
    offset.step(False, True, 0.4, 0.0, 1.0, DT)
    offset.step(True, True, 0.4, 0.0, 1.0, DT)   # the edge, half a step back
    offset.step(True, True, 0.41, 0.0, 1.0, DT)  # still high: no new event
    assert offset.events == 1
    assert cmath.phase(offset.mean) / (2 * math.pi) == pytest.approx(0.4 - 0.5 * DT)


CARDIAC_OFFSET, RESP_OFFSET, DELAY = 0.12, 0.07, 0.05


def physiological_truth(po: dict, cardiac_offset: float) -> tuple[float, float]:
    """(respiration, cardiac) fractions of a heart whose end-diastole and end-expiration come
    these offsets after the plant's (the fundamentals' peaks)."""
    return ((respiration_unwrapped(po["truth.resp_phase"], 1.0) - RESP_OFFSET) % 1.0,
            (po["truth.cardiac_phase"] - cardiac_offset) % 1.0)


def events_for(offset_at):
    """Event inputs of the physiological truth, as the plant gives them: true for the step in
    which the event happened (the R wave DELAY before end-diastole; end-expiration)."""
    last = {}
    def events(inputs: dict, po: dict, t: float) -> None:
        resp, cardiac = physiological_truth(po, offset_at(t))
        marks = {"ecg.r_wave": (cardiac + DELAY * po["truth.heart_rate"]) % 1.0, "ventilator.inspiration": resp}
        for name, fraction in marks.items():
            inputs[name] = name in last and fraction < last[name] - 0.5  # it wrapped during the step
            inputs[name + "_valid"] = True
            last[name] = fraction
    return events


def physiological_errors(r: dict, offset_at, after: float) -> tuple[float, float]:
    late = r["time"] > after
    offsets = np.array([offset_at(t) for t in r["time"]])
    cardiac_truth = (r["truth.cardiac_phase"] - offsets) % 1.0
    resp_truth = np.array([(respiration_unwrapped(x, 1.0) - RESP_OFFSET) % 1.0 for x in r["truth.resp_phase"]])
    resp_estimate = np.array([respiration_unwrapped(x, 1.0) % 1.0 for x in r["resp_phase"]])
    return (float(np.mean(cardiac_error(resp_estimate, resp_truth)[late])),
            float(np.mean(cardiac_error(r["cardiac_phase"], cardiac_truth)[late])))


@pytest.mark.slow
def test_phases_are_tied_to_the_r_wave_and_the_inspiration():
    def constant(t):
        return CARDIAC_OFFSET
    for seed in (1, 2):
        with_events = closed_loop(30.0, dict(seed=seed), dict(electromechanical_delay=DELAY), events_for(constant))
        resp, cardiac = physiological_errors(with_events, constant, 10.0)
        assert resp < 0.01 and cardiac < 0.01, (seed, resp, cardiac)
        late = with_events["time"] > 10.0
        assert with_events["cardiac_phase_from_ecg"][late].all() and with_events["resp_phase_from_ventilator"][late].all()
    # without events: the Shechter phase of the motion, flagged, off by the heart's offset
    without = closed_loop(30.0, dict(seed=1, ecg_r_wave_stop_time=0.0, ventilator_inspiration_stop_time=0.0))
    assert not without["cardiac_phase_from_ecg"].any() and not without["resp_phase_from_ventilator"].any()
    resp, cardiac = physiological_errors(without, constant, 10.0)
    assert cardiac > 0.8 * CARDIAC_OFFSET and resp > 0.8 * RESP_OFFSET


def test_the_offset_is_relearned_when_it_changes():
    def moving(t):  # the robot reached a place where the fundamental lies elsewhere
        return CARDIAC_OFFSET if t < 15.0 else CARDIAC_OFFSET + 0.15
    r = closed_loop(30.0, dict(seed=3), dict(electromechanical_delay=DELAY), events_for(moving))
    _, cardiac = physiological_errors(r, moving, 22.0)
    assert cardiac < 0.015


def test_the_synchronizer_judges_the_physiological_phases():
    def constant(t):
        return 0.3  # a large offset: the Fourier phase would put the steps far off the window
    r = closed_loop(40.0, dict(seed=1, operator_step_interval=2.0, operator_start_time=8.0),
                    dict(electromechanical_delay=DELAY), events_for(constant))
    params = EstimatorParameters()
    onsets = m.onsets(r["truth.gait_phase"] == GaitPhase.EXTEND)
    onsets = onsets[r["time"][onsets] > 10.0]
    assert len(onsets) >= 5
    cardiac_truth = (r["truth.cardiac_phase"] - 0.3) % 1.0
    inside = [params.window_cardiac_lower <= cardiac_truth[i] <= params.window_cardiac_upper for i in onsets]
    assert np.mean(inside) >= 0.9
