"""The plant and estimator cores in one closed loop, stepped as the master steps the FMUs
(Jacobi: each sees the other's outputs at t). Test and benchmark code, not shipped."""
from __future__ import annotations

import tomllib

import numpy as np

from estimator_fmu import interface as estimator_interface
from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.parameters import declared
from orchestration.analysis.evaluate import WINDOW_NAMES, evaluate
from orchestration.cosim.record import Record
from orchestration.runs.scenarios import SHIPPED
from plant_fmu import interface as plant_interface
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
DEFAULT_HEART_RATE, DEFAULT_RESP_RATE = 1.16, 0.25  # the estimator's input start values


def closed_loop(seconds: float, plant: dict, estimator: dict | None = None, events=None,
                blind: bool = False) -> dict[str, np.ndarray]:
    """Record every plant and estimator output; `events(inputs, plant_outputs, t)` may set the
    event inputs; `blind`: a stopped readout reads the estimator's start value, not the truth."""
    p = Plant(PlantParameters(operator_direct=False, **plant))
    def inputs_now(t: float) -> dict:
        inputs = {name: p.outputs.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES}
        if blind:
            inputs["heart_rate"] = inputs["heart_rate"] if inputs["ecg.valid"] else DEFAULT_HEART_RATE
            inputs["resp_rate"] = inputs["resp_rate"] if inputs["ventilator.valid"] else DEFAULT_RESP_RATE
        if events:
            events(inputs, p.outputs, t)
        return inputs
    e = Estimator(EstimatorParameters(**(estimator or {})), inputs_now(0.0))
    rows = []
    for i in range(int(round(seconds / DT))):
        rows.append((i * DT, dict(p.outputs), dict(e.outputs)))
        command = bool(e.outputs["step_command"])
        e.step(inputs_now(i * DT), DT)
        p.step(DT, command)
    record = {"time": np.array([r[0] for r in rows])}
    for k in rows[0][1]:
        record[k] = np.array([float(r[1][k]) for r in rows])
    for k in rows[0][2]:
        record[k] = np.array([float(r[2][k]) for r in rows])
    record["estimator"] = e
    return record


def fields(cls, by_name: dict) -> dict:
    """Dataclass keyword arguments from FMU parameter names."""
    names = {meta["name"]: f.name for f, meta in declared(cls())}
    return {names[k]: v for k, v in by_name.items()}


def shipped_scenario(name: str, seconds: float, seed: int, estimator: dict | None = None) -> dict:
    """A shipped scenario's plant and estimator start values in this loop (`estimator`: dataclass
    fields changed on top), for `seconds`: its metrics as `heartlander run` reports them."""
    return shipped_run(name, seconds, seed, estimator)[1]


def shipped_run(name: str, seconds: float, seed: int, estimator: dict | None = None) -> tuple[dict, dict]:
    """`shipped_scenario`'s record (closed_loop's) and metrics."""
    document = tomllib.loads((SHIPPED / f"{name}.toml").read_text())
    settings = {**fields(EstimatorParameters, document.get("estimator", {})), **(estimator or {})}
    r = closed_loop(seconds, dict(fields(PlantParameters, document.get("plant", {})), seed=seed), settings)
    params = EstimatorParameters(**settings)
    windows = (params.window_resp_lower, params.window_resp_upper, params.window_cardiac_lower,
               params.window_cardiac_upper)
    record = Record.from_columns({k: v for k, v in r.items() if k != "estimator"}, enumerations=ENUMERATIONS)
    return r, evaluate(record, dict(zip(WINDOW_NAMES, windows)))


# {variable: {item: value}} of both cores' Enumerations, as their FMUs declare them
ENUMERATIONS = {name: {item: value for item, value, _ in enumeration.items} for name, enumeration in
                {**plant_interface.ENUMERATIONS, **estimator_interface.ENUMERATIONS}.items()}
