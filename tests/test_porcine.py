"""The porcine preset: its motion components in the plant core, and the scenario's
numbers through the FMUs."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from estimator_fmu import presets as estimator_presets
from estimator_fmu.phase import fundamental_peak
from fmu_common.phase import respiration_phase
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import SHIPPED, load
from plant_fmu import presets as plant_presets
from plant_fmu.cycles import PAUSE_LENGTH, PREMATURE_LENGTH
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01


def porcine(**changes) -> PlantParameters:
    params = PlantParameters()
    fields = {f.metadata["name"]: f.name for f in params.__dataclass_fields__.values()}
    for name, value in {**plant_presets.PORCINE, **changes}.items():
        setattr(params, fields.get(name, name), value)
    return params


def record(params: PlantParameters, seconds: float, names: list[str]) -> dict[str, np.ndarray]:
    plant = Plant(params)
    rows = []
    for _ in range(int(round(seconds / DT))):
        plant.step(DT, False)
        rows.append([float(plant.outputs[n]) for n in names])
    return dict(zip(names, np.array(rows).T))


def vectors(run: dict, prefix: str) -> np.ndarray:
    return np.column_stack([run[prefix + a] for a in "xyz"])


XYZ = [f"truth.{g}.{a}" for g in ("F", "E", "R", "C", "drift") for a in "xyz"]


def test_the_scenario_file_holds_the_presets():
    document = tomllib.loads((SHIPPED / "porcine.toml").read_text())
    assert {k: document["plant"][k] for k in plant_presets.PORCINE} == plant_presets.PORCINE
    assert {k: document["estimator"][k] for k in estimator_presets.PORCINE} == estimator_presets.PORCINE


def test_tracked_position_is_the_sum_of_its_parts():
    run = record(porcine(), 20.0, XYZ)
    total = vectors(run, "truth.E.") + vectors(run, "truth.R.") + vectors(run, "truth.C.") + vectors(run, "truth.drift.")
    np.testing.assert_allclose(vectors(run, "truth.F."), total, atol=1e-12)


def test_respiration_moves_the_heart_on_three_axes():
    params = porcine(**{"respiration.rotation": 0.0, "drift.amplitude": 0.0, "respiration.offsets": False})
    run = record(params, 10.0, ["truth.resp_phase", "truth.R.x", "truth.R.y", "truth.R.z"])
    theta = run["truth.resp_phase"]
    end_expiration, end_inspiration = np.argmin(np.abs(theta)), np.argmax(theta)
    travel = [run[f"truth.R.{a}"][end_inspiration] - run[f"truth.R.{a}"][end_expiration] for a in "xyz"]
    np.testing.assert_allclose(travel, [0.8, -3.2, 1.5], atol=0.01)


def test_respiration_turns_the_heart_and_the_sensor_by_the_set_angle():
    params = porcine(**{"drift.amplitude": 0.0, "cardiac.amplitude": 0.0})
    run = record(params, 10.0, ["truth.resp_phase", "truth.qw", "truth.qx", "truth.qy", "truth.qz", "truth.R.y"])
    q = np.column_stack([run[n] for n in ("truth.qw", "truth.qx", "truth.qy", "truth.qz")])
    theta = run["truth.resp_phase"]
    a, b = q[np.argmin(np.abs(theta))], q[np.argmax(theta)]
    assert math.degrees(2.0 * math.acos(min(1.0, abs(a @ b)))) == pytest.approx(3.5, abs=0.02)
    # on the anterior surface, 30 mm from the axis, the turn adds to the caudal travel: about 5 mm in all
    assert 4.8 <= np.ptp(run["truth.R.y"]) <= 5.2


def beat_lengths(params: PlantParameters, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Length of every complete beat [s], and whether it was ectopic."""
    run = record(params, seconds, ["truth.cardiac_phase", "truth.ectopic"])
    starts = np.nonzero(np.diff(run["truth.cardiac_phase"]) < -0.5)[0] + 1
    return np.diff(starts) * DT, run["truth.ectopic"][starts[:-1]] > 0.5


def test_ectopic_beats_are_premature_with_a_compensatory_pause():
    params = porcine(**{"cardiac.variability": 0.0, "cardiac.rsa": 0.0, "cardiac.ectopic_probability": 0.1})
    lengths, ectopic = beat_lengths(params, 300.0)
    normal = 1.0 / 1.5
    assert 0.06 <= ectopic.mean() <= 0.14
    np.testing.assert_allclose(lengths[ectopic], PREMATURE_LENGTH * normal, atol=DT)
    after = np.nonzero(ectopic[:-1])[0] + 1
    np.testing.assert_allclose(lengths[after], PAUSE_LENGTH * normal, atol=DT)


@pytest.mark.slow
def test_heart_rate_varies_from_beat_to_beat_with_the_set_spread_and_correlation():
    params = porcine(**{"cardiac.rsa": 0.0, "cardiac.ectopic_probability": 0.0,
                        "cardiac.variability_correlation": 0.8})
    lengths, _ = beat_lengths(params, 600.0)
    rates = 1.0 / lengths
    assert np.std(rates) / np.mean(rates) == pytest.approx(0.07, rel=0.25)
    assert np.corrcoef(rates[:-1], rates[1:])[0, 1] == pytest.approx(0.8, abs=0.1)


def test_sinus_arrhythmia_modulates_the_rate_with_respiration():
    params = porcine(**{"cardiac.variability": 0.0, "cardiac.ectopic_probability": 0.0})
    plant = Plant(params)
    fractions, rates = [], []
    for _ in range(2000):
        plant.step(DT, False)
        fractions.append(plant.respiration.fraction)
        rates.append(plant.outputs["truth.heart_rate"])
    modulation = np.asarray(rates) / 1.5 - 1.0
    np.testing.assert_allclose(modulation, 0.03 * np.sin(2 * np.pi * np.asarray(fractions)), atol=2e-3)


@pytest.mark.slow
def test_drift_is_slow_with_the_set_spread():
    params = porcine(**{"drift.time_constant": 5.0})
    run = record(params, 600.0, ["truth.drift.x", "truth.drift.y", "truth.drift.z"])
    drift = vectors(run, "truth.drift.")
    assert np.std(drift[500:], axis=0) == pytest.approx([0.5] * 3, rel=0.3)
    lag = int(5.0 / DT)  # one time constant: correlation 1/e
    correlation = np.mean([np.corrcoef(drift[:-lag, j], drift[lag:, j])[0, 1] for j in range(3)])
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.15)


def test_the_ecg_reads_the_last_completed_r_r_interval():
    params = porcine(**{"ecg.rate_noise": 0.0, "cardiac.rsa": 0.0})
    run = record(params, 30.0, ["ecg.r_wave", "heart_rate"])
    r_waves = np.nonzero(run["ecg.r_wave"])[0]
    for previous, start, following in zip(r_waves, r_waves[1:], r_waves[2:]):
        readout = run["heart_rate"][start:following]
        np.testing.assert_allclose(readout, 1.0 / ((start - previous) * DT), rtol=0.02)


@pytest.mark.parametrize("ratio", [0.25, 0.5, 1.0, 2.0, 3.0])
def test_the_breath_fundamental_peaks_where_the_phase_map_expects(ratio):
    psi = (np.arange(4096) + 0.5) / 4096
    shape = np.cos(np.pi * np.array([respiration_phase(p, ratio) for p in psi]))
    fundamental = np.sum(shape * np.exp(-2j * np.pi * psi))
    assert (-np.angle(fundamental) / (2 * np.pi)) == pytest.approx(fundamental_peak(ratio), abs=1e-6)


# --- the scenario through the FMUs --------------------------------------------------------------
# The estimator's porcine limits asserted on the phantom's heart with the porcine preset (the
# five-harmonic heartbeat, axes in phase, the oracle heart rate, the tracker noise the
# estimator assumes); the test bed's porcine scenario is tests/test_porcine_goals.py's.
ESTIMATOR_ASSUMPTIONS = {"cardiac.template": False, "respiration.offsets": False, "ecg.oracle": True,
                         "tracker.position_noise.x": 1.4, "tracker.position_noise.y": 1.4,
                         "tracker.position_noise.z": 1.4, "tracker.noise_dof": 0.0}


@pytest.fixture(scope="module")
def porcine_runs(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("porcine")
    runs = []
    for seed in (1, 2, 3):
        scenario = load("porcine", fmu_paths(fmu_dir))
        scenario.plant.update(ESTIMATOR_ASSUMPTIONS)
        scenario.seed, scenario.name = seed, f"porcine-{seed}"
        summary = run_scenario(scenario, fmu_dir, out, show_progress=False)
        assert summary["error"] is None, summary["error"]
        runs.append(summary["metrics"])
    return runs


@pytest.mark.slow
def test_porcine_phases_hold_within_their_limits(porcine_runs):
    for metrics in porcine_runs:
        assert metrics["resp_phase_error"] <= 0.02
        assert metrics["cardiac_phase_error"] <= 0.04


@pytest.mark.slow
def test_porcine_synchronized_steps_land_in_the_windows(porcine_runs):
    for metrics in porcine_runs:
        assert metrics["onsets"] >= 30
        assert metrics["resp_window_share"] >= 0.95
        assert metrics["cardiac_window_share"] >= 0.90


@pytest.mark.slow
def test_porcine_position_converges_within_2_5_s(porcine_runs):
    for metrics in porcine_runs:
        assert metrics["E_settling_1mm_s"] is not None and metrics["E_settling_1mm_s"] <= 2.5
