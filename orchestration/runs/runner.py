"""Run a scenario through the FMUs and write its CSV and JSON summary."""
from __future__ import annotations

import time
from pathlib import Path

from fmpy import read_model_description

from ..analysis import results
from ..analysis.evaluate import evaluate, phase_windows
from ..cosim.master import simulate
from ..progress import progress_bar
from . import replay
from .scenarios import Scenario

PLANT_FMU, ESTIMATOR_FMU = "HeartLanderPlant.fmu", "HeartLanderEstimator.fmu"


def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    return {"plant": Path(fmu_dir) / PLANT_FMU, "estimator": Path(fmu_dir) / ESTIMATOR_FMU}


def run_scenario(scenario: Scenario, fmu_dir: Path, out_dir: Path, show_progress: bool = True) -> dict:
    """Simulate, write <out>/<name>.csv and <name>.json; returns the summary (error included)."""
    if scenario.kind == "replay":
        return run_replay(scenario, fmu_dir, out_dir)
    fmus = fmu_paths(fmu_dir)
    started = time.perf_counter()
    with progress_bar(scenario.name, scenario.duration, "s", show_progress) as bar:
        result = simulate(fmus["plant"], fmus["estimator"], scenario.duration, scenario.step_size,
                          plant_start=scenario.start_values("plant"),
                          estimator_start=scenario.start_values("estimator"),
                          progress=lambda t: bar.update(t - bar.n))
    wall = time.perf_counter() - started
    windows = phase_windows(read_model_description(str(fmus["estimator"])), scenario.estimator)
    out_dir = Path(out_dir)
    result.write_csv(out_dir / f"{scenario.name}.csv")
    simulated = float(result.time[-1]) if len(result.data) else 0.0
    summary = {
        "scenario": scenario.name, "description": scenario.description,
        "duration_s": scenario.duration, "step_size_s": scenario.step_size, "seed": scenario.seed,
        "start_values": {"plant": scenario.start_values("plant"), "estimator": scenario.start_values("estimator")},
        "wall_time_s": wall, "real_time_factor": simulated / wall if wall > 0 else None,
        "error": result.error, "fmu_messages": result.messages,
        "windows": windows,
        "metrics": evaluate(result, windows) if len(result.data) > 1 else {},
    }
    results.write_summary(summary, out_dir / f"{scenario.name}.json")
    return summary


def run_replay(scenario: Scenario, fmu_dir: Path, out_dir: Path) -> dict:
    """A replay scenario through the estimator FMU alone, written as a closed-loop run is."""
    estimator_fmu = fmu_paths(fmu_dir)["estimator"]
    names = [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]
    frames = replay.replay_inputs(scenario, names)
    started = time.perf_counter()
    result = replay.simulate(estimator_fmu, frames, scenario.step_size, scenario.start_values("estimator"))
    wall = time.perf_counter() - started
    out_dir = Path(out_dir)
    result.write_csv(out_dir / f"{scenario.name}.csv")
    simulated = float(result.time[-1]) if len(result.data) else 0.0
    summary = {
        "scenario": scenario.name, "kind": scenario.kind, "description": scenario.description,
        "duration_s": simulated, "step_size_s": scenario.step_size,
        "replay": dict(scenario.replay), "inputs": dict(scenario.inputs),
        "start_values": {"estimator": scenario.start_values("estimator")},
        "wall_time_s": wall, "real_time_factor": simulated / wall if wall > 0 else None,
        "error": result.error, "fmu_messages": result.messages,
        "metrics": replay.evaluate(result, replay.horizon_of(scenario, estimator_fmu))
        if len(result.data) > 20 else {},
    }
    results.write_summary(summary, out_dir / f"{scenario.name}.json")
    return summary
