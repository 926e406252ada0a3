"""Run a scenario through the FMUs and write its CSV and JSON summary."""
from __future__ import annotations

import time
from pathlib import Path

from fmpy import read_model_description

from . import results
from .evaluate import DEFAULT_WINDOWS, evaluate
from .master import simulate
from .progress import progress_bar
from .scenarios import Scenario

PLANT_FMU, ESTIMATOR_FMU = "HeartLanderPlant.fmu", "HeartLanderEstimator.fmu"


def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    return {"plant": Path(fmu_dir) / PLANT_FMU, "estimator": Path(fmu_dir) / ESTIMATOR_FMU}


def windows_of(scenario: Scenario, estimator_fmu: Path) -> dict[str, float]:
    """The phase windows the run used: the scenario's start values, else the FMU's defaults."""
    starts = {v.name: v.start for v in read_model_description(str(estimator_fmu)).modelVariables if v.name in DEFAULT_WINDOWS}
    return {name: float(scenario.estimator.get(name, starts.get(name, default)))
            for name, default in DEFAULT_WINDOWS.items()}


def run_scenario(scenario: Scenario, fmu_dir: Path, out_dir: Path, show_progress: bool = True) -> dict:
    """Simulate, write <out>/<name>.csv and <name>.json; returns the summary (error included)."""
    fmus = fmu_paths(fmu_dir)
    started = time.perf_counter()
    with progress_bar(scenario.name, scenario.duration, "s", show_progress) as bar:
        result = simulate(fmus["plant"], fmus["estimator"], scenario.duration, scenario.step_size,
                          plant_start=scenario.start_values("plant"),
                          estimator_start=scenario.start_values("estimator"),
                          progress=lambda t: bar.update(t - bar.n))
    wall = time.perf_counter() - started
    out_dir = Path(out_dir)
    result.write_csv(out_dir / f"{scenario.name}.csv")
    simulated = float(result.time[-1]) if len(result.data) else 0.0
    summary = {
        "scenario": scenario.name, "description": scenario.description,
        "duration_s": scenario.duration, "step_size_s": scenario.step_size, "seed": scenario.seed,
        "start_values": {"plant": scenario.start_values("plant"), "estimator": scenario.start_values("estimator")},
        "wall_time_s": wall, "real_time_factor": simulated / wall if wall > 0 else None,
        "error": result.error, "fmu_messages": result.messages,
        "metrics": evaluate(result, windows_of(scenario, fmus["estimator"])) if len(result.data) > 1 else {},
    }
    results.write_summary(summary, out_dir / f"{scenario.name}.json")
    return summary
