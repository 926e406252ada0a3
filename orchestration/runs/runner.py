"""Run a scenario through the FMUs and write its CSV and JSON summary.

`<out>/<name>.csv` is the record in the hosts' convention (`Record.write_csv`: names alone
in the header) and `<out>/<name>.json` the run's summary, which also holds the CSV's units
and Enumeration items ("units", "enumerations"), so that `Record.read_csv` finds them beside
the CSV. A run that an FMU stopped still writes both (the summary with its "error"), then
raises RunError carrying the partial record, unless the caller passes `raise_on_error=False`.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path

from ..analysis import results
from ..analysis.evaluate import evaluate, phase_windows
from ..cosim.record import Record
from ..progress import progress_bar
from . import replay
from .scenarios import Scenario, model_description
from .simulation import RunError, simulate

PLANT_FMU, ESTIMATOR_FMU = "HeartLanderPlant.fmu", "HeartLanderEstimator.fmu"
log = logging.getLogger("heartlander")


def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    return {"plant": Path(fmu_dir) / PLANT_FMU, "estimator": Path(fmu_dir) / ESTIMATOR_FMU}


def run_scenario(scenario: Scenario, fmu_dir: Path, out_dir: Path, show_progress: bool = True,
                 raise_on_error: bool = True) -> dict:
    """Simulate, write <out>/<name>.csv and <name>.json; returns the summary. A failed run
    writes both and raises RunError (its `summary` and `record` attached), or with
    `raise_on_error` false returns the summary with its "error"."""
    if scenario.kind == "replay":
        return run_replay(scenario, fmu_dir, out_dir, raise_on_error)
    fmus = fmu_paths(fmu_dir)
    model_description(fmus["plant"])  # both bounded and readable before a run starts
    estimator = model_description(fmus["estimator"])
    started = time.perf_counter()
    with progress_bar(scenario.name, scenario.duration, "s", show_progress) as bar:
        result = simulate(fmus["plant"], fmus["estimator"], scenario.duration, scenario.step_size,
                          plant_start=scenario.start_values("plant"),
                          estimator_start=scenario.start_values("estimator"),
                          progress=lambda t: bar.to(int(t)),
                          raise_on_error=False)
    wall = time.perf_counter() - started
    windows = phase_windows(estimator, scenario.estimator)
    summary = {
        "scenario": scenario.name, "description": scenario.description,
        "duration_s": scenario.duration, "step_size_s": scenario.step_size, "seed": scenario.seed,
        "start_values": {"plant": scenario.start_values("plant"), "estimator": scenario.start_values("estimator")},
        **_timing(result, wall),
        "windows": windows,
        "metrics": evaluate(result, windows) if len(result.data) > 1 else {},
    }
    return _written(result, summary, Path(out_dir), raise_on_error)


def run_replay(scenario: Scenario, fmu_dir: Path, out_dir: Path, raise_on_error: bool = True) -> dict:
    """A replay scenario through the estimator FMU alone, written as a closed-loop run is."""
    estimator_fmu = fmu_paths(fmu_dir)["estimator"]
    names = [v.name for v in model_description(estimator_fmu).modelVariables if v.causality == "input"]
    frames = replay.replay_inputs(scenario, names)
    started = time.perf_counter()
    result = replay.simulate(estimator_fmu, frames, scenario.step_size, scenario.start_values("estimator"),
                             raise_on_error=False)
    wall = time.perf_counter() - started
    simulated = float(result.time[-1]) if len(result.data) else 0.0
    summary = {
        "scenario": scenario.name, "kind": scenario.kind, "description": scenario.description,
        "duration_s": simulated, "step_size_s": scenario.step_size,
        "replay": dict(scenario.replay), "inputs": dict(scenario.inputs),
        "start_values": {"estimator": scenario.start_values("estimator")},
        **_timing(result, wall),
        "metrics": replay.evaluate(result, replay.horizon_of(scenario, estimator_fmu))
        if len(result.data) > 20 else {},
    }
    return _written(result, summary, Path(out_dir), raise_on_error)


def _timing(result: Record, wall: float) -> dict:
    simulated = float(result.time[-1]) if len(result.data) else 0.0
    return {"wall_time_s": wall, "real_time_factor": simulated / wall if wall > 0 else None,
            "error": result.error, "fmu_messages": result.messages}


def _written(result: Record, summary: dict, out_dir: Path, raise_on_error: bool) -> dict:
    """Write the run's CSV and its summary (with the CSV's units and items); RunError if it failed."""
    name = summary["scenario"]
    result.write_csv(out_dir / f"{name}.csv", sidecar=False)
    results.write_summary(summary | result.sidecar(), out_dir / f"{name}.json")
    log.debug("wrote %s and %s", out_dir / f"{name}.csv", out_dir / f"{name}.json")
    if result.error is not None:
        log.info("%s failed: %s", name, result.error)
        if raise_on_error:
            error = RunError(result.error, result)
            error.summary = summary
            raise error
    return summary
