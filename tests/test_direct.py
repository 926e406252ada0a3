"""The direct predictor of F and F_ahead (estimator_fmu.direct) and its place in the estimator."""
from __future__ import annotations

import math

import numpy as np
import pytest

from estimator_fmu.direct import SEEN, DirectPredictor
from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.prediction import ahead
from fmu_common.state import StateError

DEFAULTS = dict(lags=12, spacing=0.04, fit_spacing=0.12, memory=60.0, prior=1.0, blend_time=5.0)
STILL = {"tracker.qw": 1.0, "tracker.qx": 0.0, "tracker.qy": 0.0, "tracker.qz": 0.0, "drive.vL": 0.0,
         "drive.vR": 0.0, "suction.front": True, "suction.back": True, "step_request": False,
         "tracker.valid": True, "ventilator.valid": False, "ecg.valid": False}


def _motion(t: float) -> list[float]:
    """A beat whose shape a model held at zero does not know: two lines, 1.7 and 3.1 Hz."""
    a, b = math.sin(2 * math.pi * 1.7 * t), math.sin(2 * math.pi * 3.1 * t + 1.0)
    return [a + 0.3 * b, 0.5 * a - 0.4 * b, 0.2 * a]


def _run(dt: float, seconds: float, horizon: float = 0.08) -> tuple[DirectPredictor, np.ndarray, np.ndarray]:
    """The predictor on _motion with the model's forecast fixed at E = 0: the last 10 s's
    squared misses of the blend and of the model, per lead and axis."""
    direct = DirectPredictor(**DEFAULTS)
    direct.configure(dt, horizon)
    lead = direct.lead
    n = int(round(seconds / dt))
    z = np.array([_motion(k * dt) for k in range(n + lead)])
    out = np.array([direct.forecast(z[k].tolist(), [0.0] * 6, [0.0] * 3) for k in range(n)])
    scored = slice(n - int(round(10.0 / dt)), n)
    targets = np.concatenate([z[1:n + 1], z[lead:n + lead]], axis=1)[scored]
    return direct, np.mean((out[scored] - targets) ** 2, axis=0), np.mean(targets ** 2, axis=0)


def test_it_starts_as_the_model_s_forecast_and_fits_once_the_ring_is_full():
    direct = DirectPredictor(**DEFAULTS)
    direct.configure(0.04, 0.08)
    model = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    start = direct.beta.copy()
    for k in range(direct.size):  # the first fit comes with the sample that fills the ring
        assert np.array_equal(direct.beta, start)
        out = direct.forecast([0.1 * k, 0.0, -0.1 * k], model, [0.5, 0.5, 0.5])
        assert out == pytest.approx(model, abs=1e-12)  # the blend's weight starts at 0: the model's
    assert not np.array_equal(direct.beta, start)
    assert direct.size == 11 + 3 + 1  # 12 lags 0.04 s apart and the lead of 0.08 + 0.04 s


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_it_learns_motion_the_model_misses_at_25_fps_and_100_hz(dt):
    direct, blended, model = _run(dt, 40.0)
    assert np.all(blended < 0.1 * model), (blended, model)
    assert direct.step == round(0.04 / dt)  # blended once per lag spacing: every 4th sample at 100 Hz
    assert direct.every == round(0.12 / dt)  # fitted once per fit spacing
    assert np.all(np.array(direct.scales) < 0.3)  # the deviations scale with the blend's misses


def test_a_sample_not_given_enters_the_lags_as_its_prediction_and_is_no_target():
    direct = DirectPredictor(**DEFAULTS)
    direct.configure(0.04, 0.0)
    for k in range(40):
        direct.forecast(_motion(0.04 * k), [0.0] * 6, [0.0] * 3)
    predicted = direct.forecast(_motion(0.04 * 40), [0.0] * 6, [0.0] * 3)[:3]  # F: this sample's successor
    before = direct.beta.copy()
    direct.forecast(None, [0.0] * 6, [0.0] * 3)
    assert np.array_equal(direct.beta, before)  # no fit
    rows = direct.samples()
    assert rows[-1, :3].tolist() == predicted
    assert rows[-1, SEEN] == 0.0 and rows[-2, SEEN] == 1.0


def _estimator(settings: dict | None = None) -> tuple[Estimator, dict]:
    inputs = dict(INPUT_STARTS) | STILL
    inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), _motion(0.0)))
    return Estimator(EstimatorParameters(**(settings or {})), inputs), inputs


def _step(e: Estimator, inputs: dict, k: int, dt: float) -> None:
    inputs["tracker.valid"] = k % 37 != 5  # now and then a sample missing
    inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), _motion(k * dt)))
    e.step(inputs, dt)


@pytest.mark.parametrize("settings", [dict(noise_preset=1), dict(prediction_direct=False)])
def test_the_paper_s_filter_and_a_switched_off_one_output_the_model_s_F(settings):
    e, inputs = _estimator(settings)
    assert e.direct is None
    for k in range(1, 100):
        _step(e, inputs, k, 0.04)
        assert [e.outputs[f"F.{a}"] for a in "xyz"] == list(e.ekf.readout[0])


def test_the_defaults_blend_F_and_F_ahead_and_leave_E_R_C_the_filter_s():
    e, inputs = _estimator()
    for k in range(1, 400):
        _step(e, inputs, k, 0.04)
    out, ekf = e.outputs, e.ekf
    model_F, model_A = list(ekf.readout[0]), ahead(ekf, e.params.prediction_horizon)
    blend = [m + c for m, c in zip(model_F + model_A, e.direct.correction)]
    assert [out[f"F.{a}"] for a in "xyz"] + [out[f"F_ahead.{a}"] for a in "xyz"] == blend
    assert blend != model_F + model_A  # the direct forecast has a weight
    F, R = ekf.position_and_respiration()
    assert [out[f"C.{a}"] for a in "xyz"] == list(F - ekf.E - R)
    assert [out[f"E.{a}"] for a in "xyz"] == list(ekf.E) and [out[f"R.{a}"] for a in "xyz"] == list(R)


@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_its_state_is_saved_and_a_loaded_core_steps_on_bit_identically(dt):
    e, inputs = _estimator()
    k = 0
    while k < 3.0 / dt or not (0 < e.direct.since and (0 < e.direct.since_blend or dt == 0.04)):
        k += 1  # on to a moment between two fits (and at 100 Hz between two blends)
        _step(e, inputs, k, dt)
    assert e.direct.pending  # fits noted, not yet taken
    fresh, _ = _estimator()
    fresh.load_state(e.state())
    assert fresh.direct.pending_backs() == e.direct.pending_backs()
    for j in range(k + 1, k + 150):
        _step(e, inputs, j, dt)
        _step(fresh, dict(inputs), j, dt)
        assert fresh.outputs == e.outputs
    assert np.array_equal(fresh.direct.normal, e.direct.normal) and np.array_equal(fresh.direct.samples(), e.direct.samples())
    assert fresh.direct.correction == e.direct.correction


def test_a_state_with_more_samples_than_the_ring_keeps_is_refused():
    e, inputs = _estimator()
    for k in range(1, 60):
        _step(e, inputs, k, 0.04)
    state = e.state()
    state["direct.samples"] = np.zeros((e.direct.rows + 1, state["direct.samples"].shape[1]))
    with pytest.raises(StateError, match="direct.samples"):
        _estimator()[0].load_state(state)


def test_a_state_with_a_pending_fit_whose_rows_are_not_saved_is_refused():
    e, inputs = _estimator()
    for k in range(1, 60):
        _step(e, inputs, k, 0.04)
    state = e.state()
    state["direct.samples"] = state["direct.samples"][-e.direct.size:]  # the newest fit's rows alone
    state["direct.pending"] = np.array([e.direct.size], dtype=np.int64)  # one row older than those
    with pytest.raises(StateError, match="direct.pending"):
        _estimator()[0].load_state(state)


def test_a_memory_no_longer_than_the_fit_spacing_is_refused():
    with pytest.raises(ValueError, match="prediction.direct_memory"):
        EstimatorParameters(prediction_direct_memory=0.1).validate()


@pytest.mark.parametrize("case", ["in vivo", "in vivo + readouts"])
def test_in_vivo_F_beats_hold_and_F_ahead_the_direct_AR12_on_every_point(case):
    """Issue 22's in vivo goals on frames 480-599 (benchmarks/direct_prediction.py): F one frame
    below hold and at most 1.1 x AR(12); F_ahead 0.12 and 0.2 s at most 1.0 x AR(12) for its lead."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import direct_prediction as bench

    readouts = bench.READOUTS if "readouts" in case else None
    for name, z in bench.tracks("in vivo"):
        s = bench.score_track(z, {}, readouts)
        assert s[1]["x_hold"] < 1.0 and s[1]["x_ar"] <= 1.1, (name, s[1])
        assert s[3]["x_ar"] <= 1.0 and s[5]["x_ar"] <= 1.0, (name, s[3], s[5])


def test_a_step_that_differs_in_its_last_bits_keeps_the_ring_and_a_new_horizon_empties_it():
    direct = DirectPredictor(**DEFAULTS)
    direct.configure(0.04, 0.08)
    for k in range(20):
        direct.configure(0.04 * (1.0 + 1e-15 * (k % 3)), 0.08)  # as t1 - t0 of a host's clock
        direct.forecast(_motion(0.04 * k), [0.0] * 6, [0.0] * 3)
    assert direct.count == 20  # the ring keeps its samples
    direct.configure(0.04, 0.12)
    assert direct.count == 0 and direct.lead == 4


def test_a_step_too_short_for_a_ring_leaves_it_and_outputs_the_model_s_forecasts():
    direct = DirectPredictor(**DEFAULTS)
    assert direct.configure(0.04, 0.08)
    for k in range(20):
        direct.forecast(_motion(0.04 * k), [0.0] * 6, [0.0] * 3)
    assert not direct.configure(1e-9, 0.08)  # 4e7 samples a lag: no ring
    assert direct.dt == 0.04 and direct.count == 20
    e, inputs = _estimator()
    _step(e, inputs, 1, 1e-9)
    assert [e.outputs[f"F.{a}"] for a in "xyz"] == list(e.ekf.readout[0]) and e.direct.dt == 0.0
