"""The paper's labelling of the true phases from the track (orchestration/analysis/phase_labels.py),
against the plant's truth on the test bed's phantom and against phases drawn by hand."""
from __future__ import annotations

import numpy as np
import pytest

from orchestration.analysis import metrics as m
from orchestration.analysis import phase_labels
from orchestration.analysis.signals import Run
from orchestration.cosim.master import simulate

TOLERANCE = 0.02  # of a cycle: the labels' mean absolute error on the phantom


def mean_abs(labelled: np.ndarray, truth: np.ndarray, cycle: str) -> float:
    error = m.respiration_phase_error if cycle == "resp" else m.cardiac_phase_error
    inside = np.isfinite(labelled)
    return float(np.mean(np.abs(error(labelled[inside], truth[inside]))))


def test_phases_drawn_by_hand_are_found_again():
    """The phantom's slide, cos(pi theta_r) at 0.25 Hz and I:E 1:1, and a 1.2 Hz heartbeat of five
    harmonics whose fundamental peaks at theta_c = 0, no noise: the labels are the drawn phases."""
    t = np.arange(0.0, 60.0, 0.01)
    fraction = (0.25 * t) % 1.0
    inspiration = 0.5  # I:E 1:1
    theta_r = np.where(fraction < inspiration, fraction / inspiration, -1.0 + (fraction - inspiration) / (1 - inspiration))
    theta_c = (1.2 * t + 0.3) % 1.0
    heart = sum(w * np.cos(2 * np.pi * h * theta_c + phi) for h, w, phi in
                ((1, 1.0, 0.0), (2, 0.45, -0.6), (3, 0.3, -1.4), (4, 0.2, -2.2), (5, 0.12, -3.0)))
    labels = phase_labels.label(t, 2.0 * np.cos(np.pi * theta_r) + heart)
    assert labels.resp_rate == pytest.approx(0.25, rel=0.01) and labels.heart_rate == pytest.approx(1.2, rel=0.01)
    assert mean_abs(labels.resp_phase, theta_r, "resp") < 0.005
    assert mean_abs(labels.cardiac_phase, theta_c, "cardiac") < 0.005
    assert np.isnan(labels.cardiac_phase[0]), "before the first end-diastole: no label"


def test_a_heartbeat_labelled_from_its_trough_is_half_a_cycle_off():
    """The check can fail: the same heartbeat upside down puts end-diastole half a beat away."""
    t = np.arange(0.0, 40.0, 0.01)
    theta_c = (1.2 * t) % 1.0
    labels = phase_labels.label(t, -np.cos(2 * np.pi * theta_c) + 2.0 * np.cos(2 * np.pi * 0.25 * t))
    assert mean_abs(labels.cardiac_phase, theta_c, "cardiac") > 0.4


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_labels_from_the_tracker_are_within_2_percent_of_the_plants_truth_on_the_phantom(fmu_dir, seed):
    """The robot still on the test bed's phantom (its five harmonics, the tracker's 1.4 mm noise),
    60 s through the FMUs: the phases labelled from tracker.y alone, as the paper labelled its
    trials, against truth.resp_phase and truth.cardiac_phase."""
    record = simulate(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu", 60.0, 0.01,
                      plant_start={"seed": seed, "cardiac.template": False})
    labels = phase_labels.label(record["time"], record["tracker.y"])
    resp = mean_abs(labels.resp_phase, record["truth.resp_phase"], "resp")
    cardiac = mean_abs(labels.cardiac_phase, record["truth.cardiac_phase"], "cardiac")
    assert resp < TOLERANCE, resp
    assert cardiac < TOLERANCE, cardiac
    assert len(labels.end_diastole) > 60 and len(labels.end_expiration) >= 13


def test_a_record_too_short_or_without_a_heart_rate_is_refused_in_one_line():
    t = np.arange(0.0, 5.0, 0.01)
    with pytest.raises(ValueError, match="shorter than two breaths"):
        phase_labels.label(t, np.cos(2 * np.pi * 0.25 * t), 0.25, 1.2)
    with pytest.raises(ValueError, match="must be positive"):
        phase_labels.label(np.arange(0.0, 20.0, 0.01), np.zeros(2000), 0.25, 0.0)


def test_a_short_run_has_no_labelled_share_and_its_share_by_the_truth_stands():
    """Two seconds with a step: too short to label; the share by the truth stands."""
    t = np.arange(0.0, 2.0, 0.01)
    table = {"time": t, "truth.gait_phase": np.where((t > 1.0) & (t < 1.5), 2, 0), "heart_rate": np.full_like(t, 1.2),
             "resp_rate": np.full_like(t, 0.25), "truth.resp_phase": np.zeros_like(t), "truth.cardiac_phase": np.zeros_like(t),
             **{f"tracker.{a}": np.zeros_like(t) for a in "xyz"}}
    windows = {"window.resp.lower": -0.75, "window.resp.upper": 0.0, "window.cardiac.lower": 0.17, "window.cardiac.upper": 0.67}
    run = Run(table, windows)
    assert run.labels is None and np.isnan(run.labelled_window_share("cardiac"))
    assert run.window_share("resp") == 1.0
