"""The closed loop of the FMI 3.0 twins through fmpy's FMI 3.0 API (fmpy.fmi3.FMU3Slave).

The same loop as orchestration.cosim.master, on FMI 3.0 variables: every estimator input is
connected to the plant output of the same name (arrays to arrays: `tracker.position`,
`tracker.q`, ...) and the estimator's step_command to the plant's; the plant leaves
initialization first and the estimator starts from the plant's outputs at t0; each step sets
every input from the outputs at t, then steps both FMUs from t to t + h (Jacobi). The robot
moves only when step_command rises (`operator.direct` is false by default). Array lengths come from the model description (a dimension's start or its
structural parameter's start).

`simulate` records every output at 0, h, ..., stop, an array's elements as `name[1]` ...
`name[n]` (FMI 3.0's element notation).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave

from .extraction import extract, release
from .fmi import FmuError
from .master import ESTIMATOR, PLANT

_TYPES = ("Float64", "Int32", "Int64", "UInt64", "Boolean")
_ACCESS = {"Enumeration": "Int64"}  # FMI 3.0 reads and writes an Enumeration with fmi3Get/SetInt64


@dataclass
class Variables:
    """Variables of one FMI 3.0 type with their value references and element counts."""
    kind: str
    names: list[str]
    references: list[int]
    sizes: list[int]

    @property
    def count(self) -> int:
        return sum(self.sizes)


class Component3:
    """An instantiated FMI 3.0 co-simulation FMU in initialization mode with its start values set."""

    def __init__(self, path: Path, instance_name: str, start_values: dict | None = None) -> None:
        self.name = instance_name
        if not Path(path).exists():
            raise FmuError(f"{instance_name}: FMU not found: {path} (run 'heartlander build --fmi 3')")
        self.description = read_model_description(str(path))
        if self.description.fmiVersion != "3.0":
            raise FmuError(f"{instance_name}: {path} is an FMI {self.description.fmiVersion} FMU, not 3.0")
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[str] = []
        self.failed = False
        self.fmu: FMU3Slave | None = None
        self.unzipped: Path | None = extract(Path(path))  # this instance's own folder, until close
        try:
            self.fmu = FMU3Slave(guid=self.description.guid, unzipDirectory=str(self.unzipped),
                                 modelIdentifier=self.description.coSimulation.modelIdentifier,
                                 instanceName=instance_name)
            self.fmu.instantiate(loggingOn=True, logMessage=self._log)
            self._call(self.fmu.enterInitializationMode, startTime=0.0)
            self.set_values(start_values or {})
        except BaseException:
            self.close()
            raise

    def _log(self, environment, status, category, message) -> None:
        self.messages.append(message.decode("utf-8", "replace") if message else "")

    def _call(self, function, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except Exception as error:  # noqa: BLE001 - fmpy raises a bare Exception on a status worse than warning
            self.failed = True
            detail = " | ".join(self.messages[-3:])
            raise FmuError(f"{self.name}: {error}{': ' + detail if detail else ''}") from None

    def size(self, name: str) -> int:
        """Elements of a variable: the product of its dimensions (1 for a scalar)."""
        n = 1
        for dimension in self.variables[name].dimensions:
            n *= int(dimension.start if dimension.start is not None else dimension.variable.start)
        return n

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == causality]

    def kind_of(self, name: str) -> str:
        """The FMI 3.0 type the variable is read and written as (an Enumeration: Int64)."""
        kind = self.variables[name].type
        return _ACCESS.get(kind, kind)

    def group(self, names: list[str]) -> list[Variables]:
        groups = []
        for kind in _TYPES:
            chosen = [n for n in names if self.kind_of(n) == kind]
            if chosen:
                groups.append(Variables(kind, chosen, [self.variables[n].valueReference for n in chosen],
                                        [self.size(n) for n in chosen]))
        unknown = [n for n in names if self.kind_of(n) not in _TYPES]
        if unknown:
            raise FmuError(f"{self.name}: variables of an unsupported type: {unknown}")
        return groups

    def get(self, group: Variables) -> list:
        return list(self._call(getattr(self.fmu, f"get{group.kind}"), group.references, group.count))

    def set(self, group: Variables, values: list) -> None:
        self._call(getattr(self.fmu, f"set{group.kind}"), group.references, values)

    def set_values(self, values: dict) -> None:
        """Set variables by name: a scalar value, or a sequence for an array."""
        missing = [n for n in values if n not in self.variables]
        if missing:
            raise FmuError(f"{self.name}: no variable named '{missing[0]}'")
        for group in self.group(list(values)):
            flat: list = []
            for name in group.names:
                value = values[name]
                flat.extend(value if isinstance(value, (list, tuple, np.ndarray)) else [value])
            self.set(group, flat)

    def exit_initialization(self) -> None:
        self._call(self.fmu.exitInitializationMode)

    def do_step(self, time: float, step: float) -> None:
        self._call(self.fmu.doStep, time, step)

    def close(self) -> None:
        """Terminate and free; after a failed call, free only: terminating a pythonfmu3 0.3.4
        instance whose doStep was discarded, then freeing it, corrupted the heap in 7 of 10
        runs here (the process aborted at exit); freeing it directly did not in 10. Then the
        extracted folder is released (`extraction`)."""
        try:
            if getattr(self.fmu, "component", None) is not None:
                if not self.failed:
                    try:
                        self.fmu.terminate()
                    except Exception:  # noqa: BLE001 - freeing matters more than a terminate status
                        pass
                self.fmu.freeInstance()
                self.fmu.component = None
        finally:
            if self.unzipped is not None:
                release(self.unzipped)
                self.unzipped = None


def _columns(component: Component3, group: Variables) -> list[str]:
    columns = []
    for name, size in zip(group.names, group.sizes):
        columns.extend([name] if not component.variables[name].dimensions else
                       [f"{name}[{i}]" for i in range(1, size + 1)])
    return columns


def simulate(plant_fmu: Path, estimator_fmu: Path, stop_time: float, step_size: float = 0.01,
             plant_start: dict | None = None, estimator_start: dict | None = None) -> dict[str, np.ndarray]:
    """Run the FMI 3.0 closed loop to stop_time; {"time": ..., output element: ...}. FmuError on a failure."""
    steps = int(round(stop_time / step_size))
    components: dict[str, Component3] = {}
    try:
        components[PLANT] = Component3(plant_fmu, PLANT, plant_start)
        components[ESTIMATOR] = Component3(estimator_fmu, ESTIMATOR, estimator_start)
        plant, estimator = components[PLANT], components[ESTIMATOR]
        links = {(source, target): [n for n in components[target].names("input") if n in components[source].names("output")]
                 for source, target in ((PLANT, ESTIMATOR), (ESTIMATOR, PLANT))}
        outputs = {name: c.group(c.names("output")) for name, c in components.items()}
        sets = {key: components[key[1]].group(names) for key, names in links.items() if names}
        columns = [col for name, groups in outputs.items() for g in groups for col in _columns(components[name], g)]
        data = np.empty((steps + 1, len(columns)))

        def read() -> dict[str, dict[str, list]]:
            values = {}
            for name, groups in outputs.items():
                for group in groups:
                    flat, at = components[name].get(group), 0
                    for n, size in zip(group.names, group.sizes):
                        values.setdefault(name, {})[n] = flat[at:at + size]
                        at += size
            return values

        def pass_on(values: dict[str, dict[str, list]], only: tuple | None = None) -> None:
            for (source, target), groups in sets.items():
                if only is None or (source, target) == only:
                    for group in groups:
                        components[target].set(group, [x for n in group.names for x in values[source][n]])

        plant.exit_initialization()
        pass_on(read(), (PLANT, ESTIMATOR))
        estimator.exit_initialization()
        for k in range(steps + 1):
            values = read()
            data[k] = [x for name, groups in outputs.items() for g in groups for n in g.names for x in values[name][n]]
            if k == steps:
                break
            pass_on(values)
            for component in components.values():
                component.do_step(k * step_size, step_size)
    finally:
        for component in components.values():
            component.close()
    return {"time": np.arange(steps + 1) * step_size, **{c: data[:, i] for i, c in enumerate(columns)}}


__all__ = ["Component3", "simulate"]
