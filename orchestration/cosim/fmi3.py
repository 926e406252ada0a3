"""One FMI 3.0 co-simulation instance through fmpy (fmpy.fmi3.FMU3Slave), bound for the master's
loop as `fmi.Component` binds an FMI 2.0 one: the same methods, so that `master.CoSimulation`
steps either (the FMI 3.0 twins with `binding=Component3`).

Signals are named by element: a scalar by its name, an array by `name[1]` ... `name[n]` (FMI
3.0's element notation), and a group of one type is read and written whole with one
fmi3Get/Set<type> call of its variables. Array lengths come from the model description (a
dimension's start or its structural parameter's start). An Enumeration is read and written as
an Int64.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave

from .extraction import extract, release
from .fmi import FmuError, address_argument, enumeration_items
from .fmpy_compat import raw_function

_CTYPE = {"Float64": ctypes.c_double, "Int32": ctypes.c_int32, "Int64": ctypes.c_int64,
          "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool}
_ACCESS = {"Enumeration": "Int64"}
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal")


@dataclass
class Signals3:
    """Named elements of one FMI 3.0 type, whole variables in order, with a buffer for one
    batched get/set (`array` is a numpy view of `values`)."""
    kind: str
    names: list[str]                 # the elements
    references: list[int]            # one per variable
    vrs: ctypes.Array = field(init=False)
    values: ctypes.Array = field(init=False)
    array: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.vrs = (ctypes.c_uint32 * len(self.references))(*self.references)
        self.values = (_CTYPE[self.kind] * len(self.names))()
        self.array = np.ctypeslib.as_array(self.values) if self.names else np.empty(0)

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(_CTYPE[self.kind])


class Component3:
    """An instantiated FMI 3.0 co-simulation FMU in initialization mode with its start values set;
    `exit_initialization` makes it ready to step."""

    prefix = "fmi3"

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
            self._enter_initialization(start_values)
        except BaseException:
            self.close()
            raise

    def _log(self, environment, status, category, message) -> None:
        self.messages.append(message.decode("utf-8", "replace") if message else "")

    def _call(self, function: Callable, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except Exception as error:  # noqa: BLE001 - fmpy raises a bare Exception on a status worse than warning
            self.failed = True
            raise FmuError(f"{self.name}: {error}{self._last_messages()}") from None

    def _last_messages(self) -> str:
        detail = " | ".join(self.messages[-3:])
        return f": {detail}" if detail else ""

    def fail(self, function: str, status: int) -> None:
        """Raise the FmuError of a bound call that returned `status`, with the FMU's last messages."""
        self.failed = True
        raise FmuError(f"{self.name}: {function} failed (fmi3{_STATUS[min(max(status, 0), 4)]}){self._last_messages()}")

    def _enter_initialization(self, start_values: dict | None) -> None:
        self._call(self.fmu.enterInitializationMode, startTime=0.0)
        self.set_values(start_values or {})

    def reset(self, start_values: dict | None = None) -> None:
        """Back to initialization mode with new start values, reusing the loaded instance."""
        self.messages.clear()
        self._call(self.fmu.reset)
        self._enter_initialization(start_values)

    def exit_initialization(self) -> None:
        self._call(self.fmu.exitInitializationMode)

    # --- variables by element --------------------------------------------------------------------
    def size(self, name: str) -> int:
        """Elements of a variable: the product of its dimensions (1 for a scalar)."""
        n = 1
        for dimension in self.variables[name].dimensions:
            n *= int(dimension.start if dimension.start is not None else dimension.variable.start)
        return n

    def elements(self, name: str) -> list[str]:
        return [f"{name}[{i}]" for i in range(1, self.size(name) + 1)] if self.variables[name].dimensions else [name]

    def names(self, causality: str) -> list[str]:
        return [e for v in self.description.modelVariables if v.causality == causality for e in self.elements(v.name)]

    def kind_of(self, name: str) -> str:
        """The FMI 3.0 type the variable is read and written as (an Enumeration: Int64)."""
        kind = self.variables[name].type
        return _ACCESS.get(kind, kind)

    def _variable_of(self, element: str) -> str:
        name = element.rsplit("[", 1)[0] if element.endswith("]") else element
        if name not in self.variables:
            raise FmuError(f"{self.name}: no variable named '{name}'")
        return name

    def signals(self, names: Iterable[str]) -> list[Signals3]:
        """Group elements by FMI type (the order of _CTYPE); every array must come whole, in order."""
        names = list(names)
        groups = []
        for kind in _CTYPE:
            chosen = [n for n in names if self.kind_of(self._variable_of(n)) == kind]
            variables = list(dict.fromkeys(self._variable_of(n) for n in chosen))
            if chosen != [e for v in variables for e in self.elements(v)]:
                raise FmuError(f"{self.name}: the elements of an array are read and written whole, in order: {chosen}")
            if chosen:
                groups.append(Signals3(kind, chosen, [self.variables[v].valueReference for v in variables]))
        unknown = [n for n in names if self.kind_of(self._variable_of(n)) not in _CTYPE]
        if unknown:
            raise FmuError(f"{self.name}: variables of an unsupported type: {unknown}")
        return groups

    def unit(self, name: str) -> str:
        return getattr(self.variables[self._variable_of(name)], "unit", None) or ""

    def enumerations(self, names: Iterable[str]) -> dict[str, dict[str, int]]:
        """{name: {item name: value}} of each Enumeration variable among `names`."""
        return {n: enumeration_items(self.description, n) for n in names
                if n in self.variables and self.variables[n].type == "Enumeration"}

    def function(self, action: str, group: Signals3) -> str:
        return f"fmi3{action}{group.kind}"

    def get(self, group: Signals3) -> list:
        return list(self._call(getattr(self.fmu, f"get{group.kind}"), list(group.references), len(group.names)))

    def set_values(self, values: dict) -> None:
        """Set variables by name: a scalar value, or a sequence for an array."""
        missing = [n for n in values if n not in self.variables]
        if missing:
            raise FmuError(f"{self.name}: no variable named '{missing[0]}'")
        for kind in _CTYPE:
            chosen = [n for n in values if self.kind_of(n) == kind]
            if chosen:
                flat = [x for n in chosen for x in (values[n] if isinstance(values[n], (list, tuple, np.ndarray))
                                                    else [values[n]])]
                self._call(getattr(self.fmu, f"set{kind}"), [self.variables[n].valueReference for n in chosen], flat)

    def do_step(self, time: float, step: float) -> None:
        self._call(self.fmu.doStep, time, step)

    # --- bound calls for the stepping loop (fmi.Component says why): each returns the status ------
    def _raw(self, function: str):
        return raw_function(self.fmu, function, keep_gil=True)  # pythonfmu3: Python in the calling thread

    def bind_get(self, group: Signals3, into: ctypes._Pointer | None = None) -> Callable[[], int]:
        return partial(self._raw(f"fmi3Get{group.kind}"), address_argument(self.fmu.component), group.vrs,
                       ctypes.c_size_t(len(group.references)), group.values if into is None else into,
                       ctypes.c_size_t(len(group.names)))

    def bind_set(self, group: Signals3, source: ctypes._Pointer | None = None) -> Callable[[], int]:
        return partial(self._raw(f"fmi3Set{group.kind}"), address_argument(self.fmu.component), group.vrs,
                       ctypes.c_size_t(len(group.references)), group.values if source is None else source,
                       ctypes.c_size_t(len(group.names)))

    def bind_do_step(self, time: ctypes.c_double, step: float) -> Callable[[], int]:
        """fmi3DoStep from the current value of `time` over `step`; its four results are kept here."""
        self._step_results = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()]
        return partial(self._raw("fmi3DoStep"), address_argument(self.fmu.component), time, ctypes.c_double(step),
                       ctypes.c_bool(True), *map(ctypes.pointer, self._step_results))

    def close(self) -> None:
        """Terminate and free; after a failed call, free only: pythonfmu3 0.3.4 can corrupt the
        heap when an instance whose doStep was discarded is terminated, then freed (docs/hosts.md).
        Then the extracted folder is released (`extraction`)."""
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


__all__ = ["Component3", "Signals3"]
