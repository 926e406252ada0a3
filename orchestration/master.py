"""The closed loop: plant and estimator FMUs connected by their shared variable names.

Every estimator input with a plant output of the same name is connected, and every plant
input with an estimator output of the same name (the step command). Each communication
step reads both FMUs' outputs at time t, sets the connected inputs, then steps both from
t to t + h (Jacobi): the estimator's command at t reaches the plant at t, its estimate at
t + h is its prediction given measurements up to t.

With the estimator driving the plant's step_command, the plant's `operator.direct`
(requests start steps by themselves, for the plant alone) is turned off unless the
start values set it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .fmi import Component, FmuError

PLANT, ESTIMATOR = "plant", "estimator"


@dataclass
class Connection:
    source: str       # component name
    target: str
    names: list[str]  # the shared variable names


@dataclass
class Result:
    """Recorded outputs: one row per communication point, columns named as the FMU variables."""
    columns: list[str]
    units: dict[str, str]
    data: np.ndarray
    error: str | None = None
    messages: dict[str, list[str]] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def time(self) -> np.ndarray:
        return self["time"]


def find_connections(components: dict[str, Component]) -> list[Connection]:
    connections = []
    for source, src in components.items():
        outputs = set(src.names("output"))
        for target, dst in components.items():
            if target != source:
                shared = [n for n in dst.names("input") if n in outputs]
                if shared:
                    connections.append(Connection(source, target, shared))
    return connections


class CoSimulation:
    """Instantiate, connect and step the plant and estimator FMUs."""

    def __init__(self, plant_fmu: Path, estimator_fmu: Path, plant_start: dict | None = None,
                 estimator_start: dict | None = None, step_size: float = 0.01) -> None:
        if not step_size > 0.0:
            raise ValueError(f"step size must be positive, got {step_size}")
        self.step_size = step_size
        self.components: dict[str, Component] = {}
        try:
            self.components[PLANT] = Component(plant_fmu, PLANT, plant_start)
            self.components[ESTIMATOR] = Component(estimator_fmu, ESTIMATOR, estimator_start)
        except Exception:
            self.close()
            raise
        self.connections = find_connections(self.components)
        plant = self.components[PLANT]
        driven = any(c.target == PLANT and "step_command" in c.names for c in self.connections)
        if driven and "operator.direct" in plant.variables and "operator.direct" not in (plant_start or {}):
            plant.set_values({"operator.direct": False})
        self._recorded = {name: comp.signals(comp.names("output")) for name, comp in self.components.items()}
        self.columns = ["time"] + [n for groups in self._recorded.values() for g in groups for n in g.names]
        # Inputs are filled from the recorded row of the same time: no second read of the outputs.
        index = {name: i for i, name in enumerate(self.columns)}
        self._inputs = [(self.components[c.target], group, np.array([index[n] for n in group.names]))
                        for c in self.connections for group in self.components[c.target].signals(c.names)]
        self._initialize()

    def _initialize(self) -> None:
        """Leave initialization plant first, so that the estimator starts from the plant's outputs at t0."""
        row = np.empty(len(self.columns))
        self.components[PLANT].exit_initialization()
        self._record(row, 0.0, only=PLANT)
        self._exchange(row, only=ESTIMATOR)
        self.components[ESTIMATOR].exit_initialization()

    def units(self) -> dict[str, str]:
        units = {"time": "s"}
        for comp in self.components.values():
            for name in comp.names("output"):
                units[name] = comp.variables[name].unit or ""
        return units

    def run(self, stop_time: float, progress: Callable[[float], None] | None = None) -> Result:
        """Step to stop_time; on an FMU error, stop and return what was recorded with the error."""
        steps = int(round(stop_time / self.step_size))
        data = np.empty((steps + 1, len(self.columns)))
        error = None
        done = 0
        try:
            for k in range(steps + 1):
                t = k * self.step_size
                self._record(data[k], t)
                done = k + 1
                if k == steps:
                    break
                self._exchange(data[k])
                for comp in self.components.values():
                    comp.do_step(t, self.step_size)
                if progress is not None and k % 100 == 0:
                    progress(t)
        except FmuError as failure:
            error = str(failure)
        return Result(self.columns, self.units(), data[:done], error,
                      {n: list(c.messages) for n, c in self.components.items()})

    def _record(self, row: np.ndarray, t: float, only: str | None = None) -> None:
        row[0] = t
        i = 1
        for name, groups in self._recorded.items():
            comp = self.components[name]
            for group in groups:
                n = len(group.names)
                if only in (None, name):
                    row[i:i + n] = comp.get(group)
                i += n

    def _exchange(self, row: np.ndarray, only: str | None = None) -> None:
        """Set every connected input to its source output at t, taken from the recorded row."""
        for target, group, columns in self._inputs:
            if only is not None and target.name != only:
                continue
            values = row[columns]
            group.values[:] = values.tolist() if group.kind == "Real" else values.astype(int).tolist()
            target.set(group)

    def close(self) -> None:
        for comp in self.components.values():
            comp.close()
        self.components.clear()

    def __enter__(self) -> "CoSimulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def simulate(plant_fmu: Path, estimator_fmu: Path, stop_time: float, step_size: float = 0.01,
             plant_start: dict | None = None, estimator_start: dict | None = None,
             progress: Callable[[float], None] | None = None) -> Result:
    """Run one closed loop from t = 0 to stop_time and free the instances."""
    with CoSimulation(plant_fmu, estimator_fmu, plant_start, estimator_start, step_size) as cosim:
        return cosim.run(stop_time, progress)


__all__ = ["CoSimulation", "Result", "simulate", "FmuError", "find_connections"]
