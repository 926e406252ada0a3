"""Replay: a recorded tracker CSV through the estimator FMU alone, as `fmpy simulate
--input-file` does (inputs of frame k set at t_k, then a step from t_k to t_k + h).

The record gives the tracker position: columns `point<k>.x/y/z` of the chosen point, else the
file's own `tracker.x/y/z`. Every other estimator input is the scenario's [inputs] value if it
sets one, else the file's column of that name, else that of a still robot with no readouts:
quaternion (1, 0, 0, 0), both feet attached, drive wires 0, no step request, tracker.valid
true, ventilator.valid and ecg.valid false; any other input keeps the FMU's start value.

Row k of the result holds t_k, the inputs of frame k as the FMU reads them back, and the
outputs after the step that ended at t_k: F in row k is the prediction of frame k from the
frames before it, one frame ahead.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis import metric_table
from ..analysis.predictors import ahead_error  # noqa: F401 - the replay's scoring, named here too
from ..analysis.signals import ReplayRun
from ..cosim.fmi import Component, FmuError
from ..cosim.record import Record, RecordError
from ..limits import LimitError
from .recorded_motion import DATA
from .scenarios import Scenario, ScenarioError, model_description
from .simulation import checked

DATA_DIR = DATA.parent
POSITION = ("tracker.x", "tracker.y", "tracker.z")
STILL_NO_READOUTS: dict[str, object] = {
    "tracker.qw": 1.0, "tracker.qx": 0.0, "tracker.qy": 0.0, "tracker.qz": 0.0,
    "drive.vL": 0.0, "drive.vR": 0.0, "suction.front": True, "suction.back": True, "step_request": False,
    "tracker.valid": True, "ventilator.valid": False, "ecg.valid": False,
}
HORIZON = "prediction.horizon"


@dataclass
class ReplayInputs:
    time: np.ndarray               # (N,) s, the frames' times
    columns: dict[str, np.ndarray]  # estimator input name -> (N,) values


def locate(name: str, folder: Path | None) -> Path:
    """A replay file as given, else beside the scenario file, else in orchestration/runs/data."""
    for candidate in (Path(name), *([folder / name] if folder else []), DATA_DIR / name):
        if candidate.exists():
            return candidate
    raise ScenarioError(f"replay file not found: {name} (looked beside the scenario and in {DATA_DIR})")


def read_table(path: Path) -> dict[str, np.ndarray]:
    """The replay file's columns by name: a CSV in the hosts' convention (`Record.read_csv`),
    size-checked before it is read; ScenarioError naming the file if it is none."""
    try:
        record = Record.read_csv(path)
    except (RecordError, LimitError, OSError) as error:
        raise ScenarioError(f"replay file {error}" if isinstance(error, RecordError) else str(error)) from None
    return {name: record[name] for name in record.columns}


def replay_inputs(scenario: Scenario, input_names: list[str]) -> ReplayInputs:
    """The per-frame estimator inputs of a replay scenario, over the frames up to its duration."""
    path = locate(str(scenario.replay["file"]), scenario.folder)
    table = read_table(path)
    time = table["time"]
    keep = time <= scenario.duration + 1e-9
    if keep.sum() < 2:
        raise ScenarioError(f"{path.name}: fewer than two frames up to {scenario.duration} s")
    steps = np.diff(time[keep])
    if np.max(np.abs(steps - scenario.step_size)) > 1e-6:
        raise ScenarioError(f"{scenario.name}: 'step_size' {scenario.step_size} s is not the frame step of "
                            f"{path.name} ({float(np.median(steps)):g} s)")
    columns = {name: values[keep] for name, values in table.items() if name in input_names}
    if "point" in scenario.replay:
        k = int(scenario.replay["point"])
        sources = [f"point{k}.{a}" for a in "xyz"]
        if any(s not in table for s in sources):
            raise ScenarioError(f"{path.name}: no columns point{k}.x/y/z (replay point {k})")
        columns.update({name: table[s][keep] for name, s in zip(POSITION, sources)})
    elif any(name not in columns for name in POSITION):
        raise ScenarioError(f"{path.name}: no tracker.x/y/z columns: name a [replay] 'point'")
    n = int(keep.sum())
    for name in input_names:
        if name in scenario.inputs:
            columns[name] = np.full(n, float(scenario.inputs[name]))
        elif name not in columns and name in STILL_NO_READOUTS:
            columns[name] = np.full(n, float(STILL_NO_READOUTS[name]))
    return ReplayInputs(time[keep], columns)


def simulate(estimator_fmu: Path, inputs: ReplayInputs, step_size: float,
             start_values: dict[str, object] | None = None, raise_on_error: bool = True) -> Record:
    """Step the estimator FMU over the frames; on an FMU error, stop and raise RunError with what
    was recorded (or, with `raise_on_error` false, return it with `error` set)."""
    comp = Component(estimator_fmu, "estimator", start_values)
    try:
        names = list(inputs.columns)
        in_groups = comp.signals(names)
        outputs = comp.names("output")
        out_groups = comp.signals(outputs)
        columns = ["time"] + [n for g in in_groups for n in g.names] + [n for g in out_groups for n in g.names]
        units = {"time": "s"} | {n: comp.variables[n].unit or "" for n in columns[1:]}
        rows, error = [], None
        _set_frame(comp, in_groups, inputs.columns, 0)
        comp.exit_initialization()  # the filter starts from frame 0, as the closed loop's does
        try:
            for k in range(len(inputs.time)):
                _set_frame(comp, in_groups, inputs.columns, k)
                rows.append([k * step_size] + [float(v) for g in in_groups + out_groups for v in comp.get(g)])
                if k + 1 < len(inputs.time):
                    comp.do_step(k * step_size, step_size)
        except FmuError as failure:
            error = str(failure)
        record = Record(columns, units, np.array(rows).reshape(len(rows), len(columns)), error,
                        {"estimator": list(comp.messages)}, comp.enumerations(columns))
    finally:
        comp.close()
    return checked(record, raise_on_error)


def _set_frame(comp: Component, groups, columns: dict[str, np.ndarray], k: int) -> None:
    for group in groups:
        for i, name in enumerate(group.names):
            value = columns[name][k]
            group.values[i] = value if group.kind == "Real" else int(round(value))
        comp.set(group)


def horizon_of(scenario: Scenario, estimator_fmu: Path) -> float | None:
    """The prediction horizon the run used (None if the FMU has no F_ahead)."""
    starts = {v.name: v.start for v in model_description(estimator_fmu).modelVariables}
    if HORIZON not in starts:
        return None
    return float(scenario.estimator.get(HORIZON, starts[HORIZON]))


def evaluate(table, horizon: float | None = None, fitted: float = 0.8) -> dict[str, object]:
    """One-frame-ahead scores on the last (1 - fitted) of the frames, against the record itself
    (the metrics of metric_table.REPLAY_METRICS)."""
    return metric_table.computed(ReplayRun(table, POSITION, horizon, fitted), metric_table.REPLAY_METRICS)
