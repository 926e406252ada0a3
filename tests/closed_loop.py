"""The closed loop of the tests: the plant and the estimator stepped as the master steps them
(Jacobi: each sees the other's outputs at t), as their cores in one Python loop or as the built
FMUs through the project's master; and FMU parameter names as the cores' dataclass fields.
Test and benchmark code, not shipped."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from estimator_fmu import interface as estimator_interface
from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.parameters import declared
from orchestration.analysis.evaluate import WINDOW_NAMES, evaluate
from orchestration.cosim.master import simulate
from orchestration.cosim.record import Record
from orchestration.runs.scenarios import SHIPPED
from plant_fmu import interface as plant_interface
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
DEFAULT_HEART_RATE, DEFAULT_RESP_RATE = 1.16, 0.25  # the estimator's input start values


def fields(cls, values: dict) -> dict:
    """Dataclass keyword arguments of `cls` from values by FMU parameter name (a field's own
    name passes as it is)."""
    names = {meta["name"]: f.name for f, meta in declared(cls())}
    return {names.get(k, k): v for k, v in values.items()}


def _fmu_names(cls, values: dict) -> dict:
    """`fields`' inverse: FMU start values by name from dataclass fields or FMU names."""
    names = {f.name: meta["name"] for f, meta in declared(cls())}
    return {names.get(k, k): v for k, v in values.items()}


def closed_loop(seconds: float, plant: dict | None = None, estimator: dict | None = None, events=None,
                blind: bool = False, *, fmus: Path | None = None, dt: float = DT):
    """The closed loop for `seconds`, the plant's and the estimator's start values by FMU name or
    dataclass field.

    Without `fmus`, the cores: {name: array} of every plant and estimator output at 0, dt, ...,
    and "estimator", the estimator core at the end; `events(inputs, plant_outputs, t)` may set
    the event inputs; `blind`: a stopped readout reads the estimator's start value, not the truth.
    With `fmus` (the folder of the built FMUs), the FMUs through `orchestration.cosim.master`:
    its record, which must end without an error.
    """
    if fmus is not None:
        if events is not None or blind:
            raise ValueError("events and blind apply to the cores' loop only")
        result = simulate(Path(fmus) / "HeartLanderPlant.fmu", Path(fmus) / "HeartLanderEstimator.fmu", seconds, dt,
                          plant_start=_fmu_names(PlantParameters, plant or {}),
                          estimator_start=_fmu_names(EstimatorParameters, estimator or {}))
        assert result.error is None, result.error
        return result
    p = Plant(PlantParameters(**{**fields(PlantParameters, plant or {}), "operator_direct": False}))

    def inputs_now(t: float) -> dict:
        inputs = {name: p.outputs.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES}
        if blind:
            inputs["heart_rate"] = inputs["heart_rate"] if inputs["ecg.valid"] else DEFAULT_HEART_RATE
            inputs["resp_rate"] = inputs["resp_rate"] if inputs["ventilator.valid"] else DEFAULT_RESP_RATE
        if events:
            events(inputs, p.outputs, t)
        return inputs
    e = Estimator(EstimatorParameters(**fields(EstimatorParameters, estimator or {})), inputs_now(0.0))
    rows = []
    for i in range(int(round(seconds / dt))):
        rows.append((i * dt, dict(p.outputs), dict(e.outputs)))
        command = bool(e.outputs["step_command"])
        e.step(inputs_now(i * dt), dt)
        p.step(dt, command)
    record = {"time": np.array([r[0] for r in rows])}
    for k in rows[0][1]:
        record[k] = np.array([float(r[1][k]) for r in rows])
    for k in rows[0][2]:
        record[k] = np.array([float(r[2][k]) for r in rows])
    record["estimator"] = e
    return record


def shipped_scenario(name: str, seconds: float, seed: int, estimator: dict | None = None) -> dict:
    """A shipped scenario's plant and estimator start values in the cores' loop (`estimator`:
    dataclass fields changed on top), for `seconds`: its metrics as `heartlander run` reports them."""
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
