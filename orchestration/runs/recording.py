"""The recorded tracker run shipped in orchestration/runs/data: a closed loop of the two FMUs whose
estimator inputs (and the plant's truth, for scoring) drive the estimator FMU alone. It is in
the convention of a run's CSV (`Record.write_csv`): names alone in the header, Integer, Boolean
and Enumeration columns as integers, the units and items in `stepping_tracker.json` beside it;
its Reals are rounded to 5 decimals (10 nm, far below the tracker's noise):

    fmpy simulate fmus/HeartLanderEstimator.fmu --input-file orchestration/runs/data/stepping_tracker.csv \\
        --stop-time 20 --output-interval 0.01

Regenerate it with `python -m orchestration.runs.recording` (after `heartlander build`).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from ..cosim.record import Record, sidecar_path
from .simulation import simulate

DATA = Path(__file__).parent / "data" / "stepping_tracker.csv"
TRUTH = ("truth.E.x", "truth.E.y", "truth.E.z", "truth.F.x", "truth.F.y", "truth.F.z",
         "truth.qw", "truth.qx", "truth.qy", "truth.qz", "truth.resp_phase", "truth.cardiac_phase", "truth.gait_phase")
PLANT_START = {"operator.start_time": 8.0, "operator.step_interval": 6.0}


def record(fmu_dir: Path, stop_time: float = 20.0) -> Record:
    return simulate(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu", stop_time,
                    plant_start=PLANT_START)


def write_inputs(result: Record, path: Path, fmu_dir: Path) -> None:
    """CSV with `time` and the estimator's inputs (fmpy's input-file format), then the truth;
    Integer, Enumeration and Boolean columns as integers; their units and items beside it."""
    inputs = [v for v in read_model_description(str(fmu_dir / "HeartLanderEstimator.fmu")).modelVariables
              if v.causality == "input" and v.name in result.columns]  # the events may lack a source
    plant = {v.name: v for v in read_model_description(str(fmu_dir / "HeartLanderPlant.fmu")).modelVariables}
    columns = ("time",) + tuple(v.name for v in inputs) + TRUTH
    table = np.column_stack([result[c] for c in columns])
    path.parent.mkdir(parents=True, exist_ok=True)
    discrete = {v.name for v in inputs if v.type != "Real"} | {c for c in TRUTH if plant[c].type != "Real"}
    formats = ["%.2f"] + ["%d" if c in discrete else "%.5f" for c in columns[1:]]
    np.savetxt(path, table, delimiter=",", header=",".join(columns), comments="", fmt=formats)
    kept = Record.from_columns({c: result[c] for c in columns}, result.units, result.enumerations)
    sidecar_path(path).write_text(json.dumps(kept.sidecar(), indent=1) + "\n")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else DATA
    write_inputs(record(Path("fmus")), out, Path("fmus"))
    print(f"wrote {out}")
