"""One FMU instance through fmpy: batched get/set on preallocated buffers, and its log.

Each type's values are read or written with one FMI call per step on ctypes arrays that
are allocated once, which keeps the master's cost per step to a few FMI calls. For the
stepping loop, `bind_get`, `bind_set` and `bind_do_step` give each of those calls as a
ready-made callable: a fresh ctypes function pointer without argtypes (fmpy's own carry
argtypes, whose conversions cost more than the call) with its arguments already converted,
so that one FMI call costs one Python call.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.model_description import ModelDescription

from .extraction import extract, release
from .fmpy_compat import raw_function, status_functions

# FMI 2.0 reads and writes an Enumeration with fmi2Get/SetInteger: it is grouped as an Integer.
_ACCESS = {"Enumeration": "Integer"}
_CTYPE = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
# The C type of the address arguments of the bound calls: ctypes passes a pointer instance
# with less work than a c_void_p, whose format it looks up in a table on every call.
_ADDRESS = ctypes.POINTER(ctypes.c_char)


class FmuError(RuntimeError):
    """An FMI call failed; the message carries the FMU's own logged messages."""


@dataclass
class Signals:
    """Named variables of one type, with a buffer for batched get/set (`array` is a numpy
    view of `values`: the same memory)."""
    kind: str
    names: list[str]
    vrs: ctypes.Array = field(init=False)
    values: ctypes.Array = field(init=False)
    array: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.vrs = (fmi2ValueReference * len(self.names))()
        self.values = (_CTYPE[self.kind] * len(self.names))()
        self.array = np.ctypeslib.as_array(self.values) if self.names else np.empty(0)

    @property
    def dtype(self) -> np.dtype:
        """The numpy type of the FMI type's C type (float64, int32)."""
        return np.dtype(_CTYPE[self.kind])

    def bind(self, references: dict[str, int]) -> None:
        for i, name in enumerate(self.names):
            self.vrs[i] = references[name]


class Component:
    """An instantiated FMU in initialization mode with its start values applied;
    `exit_initialization` makes it ready to step."""

    prefix = "fmi2"

    def __init__(self, path: Path, instance_name: str, start_values: dict[str, object] | None = None,
                 start_time: float = 0.0) -> None:
        self.path = Path(path)
        self.name = instance_name
        if not self.path.exists():
            raise FmuError(f"{instance_name}: FMU not found: {self.path} (run 'heartlander build')")
        self.description = read_model_description(str(self.path))
        # a pythonfmu FMU runs Python under the GIL in the calling thread (fmpy_compat.raw_function)
        self.runs_python = (self.description.generationTool or "").lower().startswith("pythonfmu")
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[str] = []
        self.fmu: FMU2Slave | None = None
        self.unzipped: Path | None = extract(self.path)  # this instance's own folder, until close
        try:
            self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=str(self.unzipped),
                                 modelIdentifier=self.description.coSimulation.modelIdentifier,
                                 instanceName=instance_name)
            self._callbacks = self._make_callbacks()
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
            self._functions = status_functions(self.fmu)
            self._enter_initialization(start_values, start_time)
        except BaseException:
            self.close()
            raise

    def _enter_initialization(self, start_values: dict[str, object] | None, start_time: float) -> None:
        self.call("fmi2SetupExperiment", self.fmu.component, 0, 0.0, start_time, 0, 0.0)
        self.call("fmi2EnterInitializationMode", self.fmu.component)
        self.set_values(start_values or {})

    def reset(self, start_values: dict[str, object] | None = None, start_time: float = 0.0) -> None:
        """Back to initialization mode with new start values, reusing the loaded instance.

        fmi2Reset returns the instance to its state after instantiation (pythonfmu makes a
        new slave object, so the previous run's start values do not carry over); the
        model description, the extracted FMU and the loaded library are kept, which is
        what makes a run after a reset cheaper than a fresh instance.
        """
        if self.fmu.component is None:
            raise FmuError(f"{self.name}: the instance is freed")
        self.messages.clear()
        self.call("fmi2Reset", self.fmu.component)
        self._enter_initialization(start_values, start_time)

    def exit_initialization(self) -> None:
        self.call("fmi2ExitInitializationMode", self.fmu.component)

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def logger(env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if message else ""
            self.messages.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        return callbacks

    def call(self, function: str, *args) -> None:
        status = self._functions[function](*args)
        if status > 1:  # worse than fmi2Warning
            self.fail(function, status)

    def fail(self, function: str, status: int) -> None:
        """Raise the FmuError of a call that returned `status`, with the FMU's last messages."""
        raise FmuError(f"{self.name}: {function} returned fmi2{_STATUS[min(max(status, 0), 5)]}{self._last_messages()}")

    def _last_messages(self) -> str:
        relevant = [m for m in self.messages if not m.startswith("[OK]")][-3:]
        return (": " + " | ".join(relevant)) if relevant else ""

    def kind_of(self, name: str) -> str:
        if name not in self.variables:
            raise FmuError(f"{self.name}: no variable named '{name}'")
        return access_type(self.variables[name].type)

    def enumerations(self, names: Iterable[str]) -> dict[str, dict[str, int]]:
        """{name: {item name: value}} of each Enumeration variable among `names` (a Record's items)."""
        return {n: enumeration_items(self.description, n) for n in names
                if n in self.variables and self.variables[n].type == "Enumeration"}

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == causality]

    def unit(self, name: str) -> str:
        return self.variables[name].unit or ""

    def function(self, action: str, group: Signals) -> str:
        """The FMI function that does `action` ("Get", "Set") on the group."""
        return f"fmi2{action}{group.kind}"

    def signals(self, names: Iterable[str]) -> list[Signals]:
        """Group names by FMI type into bound buffers (Real, Integer, Boolean order)."""
        names = list(names)
        groups = []
        for kind in ("Real", "Integer", "Boolean"):
            selected = [n for n in names if self.kind_of(n) == kind]
            if selected:
                group = Signals(kind, selected)
                group.bind({n: self.variables[n].valueReference for n in selected})
                groups.append(group)
        return groups

    def get(self, group: Signals) -> ctypes.Array:
        self.call(f"fmi2Get{group.kind}", self.fmu.component, group.vrs, len(group.names), group.values)
        return group.values

    def set(self, group: Signals) -> None:
        self.call(f"fmi2Set{group.kind}", self.fmu.component, group.vrs, len(group.names), group.values)

    def set_values(self, values: dict[str, object]) -> None:
        for group in self.signals(values):
            for i, name in enumerate(group.names):
                group.values[i] = _convert(group.kind, name, values[name])
            self.set(group)

    def do_step(self, time: float, step: float) -> None:
        self.call("fmi2DoStep", self.fmu.component, time, step, 1)

    # --- bound calls for the stepping loop: each returns the FMI status -----------------------
    def _raw(self, function: str):
        """A ctypes pointer to the FMU's function, apart from fmpy's: no argtypes, int status;
        called with the GIL held for a pythonfmu FMU (fmpy_compat.raw_function says why)."""
        return raw_function(self.fmu, function, keep_gil=self.runs_python)

    def bind_get(self, group: Signals, into: ctypes._Pointer | None = None) -> Callable[[], int]:
        """fmi2Get<kind> of the group into its buffer, or into the memory `into` (a pointer
        argument, read at each call: `movable_argument` moves it to move the destination)."""
        return partial(self._raw(f"fmi2Get{group.kind}"), address_argument(self.fmu.component),
                       group.vrs, ctypes.c_size_t(len(group.names)), group.values if into is None else into)

    def bind_set(self, group: Signals, source: ctypes._Pointer | None = None) -> Callable[[], int]:
        """fmi2Set<kind> of the group from its buffer, or from the memory `source` (a pointer
        argument to len(group.names) values of the group's type, read at each call)."""
        return partial(self._raw(f"fmi2Set{group.kind}"), address_argument(self.fmu.component),
                       group.vrs, ctypes.c_size_t(len(group.names)), group.values if source is None else source)

    def bind_do_step(self, time: ctypes.c_double, step: float) -> Callable[[], int]:
        """fmi2DoStep from the current value of `time` over `step` (no set of prior state;
        fmi2True passed as a Python int, which ctypes passes as a C int as it is)."""
        return partial(self._raw("fmi2DoStep"), address_argument(self.fmu.component), time,
                       ctypes.c_double(step), 1)

    def close(self) -> None:
        """Terminate and free the instance, then release its extracted folder (`extraction`)."""
        try:
            if getattr(self.fmu, "component", None) is not None:
                try:
                    self._functions["fmi2Terminate"](self.fmu.component)
                finally:
                    self.fmu.freeInstance()
                    self.fmu.component = None
        finally:
            if self.unzipped is not None:
                release(self.unzipped)
                self.unzipped = None


def address_argument(address: int) -> ctypes._Pointer:
    """A C pointer argument holding `address` (see _ADDRESS)."""
    return ctypes.cast(address, _ADDRESS)


def movable_argument(address: int) -> tuple[ctypes._Pointer, ctypes.c_void_p]:
    """A pointer argument holding `address`, and a c_void_p over its own memory: setting the
    c_void_p's value moves the argument."""
    argument = address_argument(address)
    return argument, ctypes.c_void_p.from_buffer(argument)


def access_type(fmi_type: str) -> str:
    """The FMI 2.0 type a variable of `fmi_type` is read and written as (an Enumeration: Integer)."""
    return _ACCESS.get(fmi_type, fmi_type)


def enumeration_items(description: ModelDescription, name: str) -> dict[str, int]:
    """{item name: value} of the Enumeration variable `name` in a model description (fmpy's
    declaredType); KeyError when there is no such Enumeration variable."""
    variable = next((v for v in description.modelVariables if v.name == name and v.type == "Enumeration"), None)
    if variable is None or variable.declaredType is None:
        raise KeyError(f"no Enumeration variable named '{name}'")
    return {item.name: int(item.value) for item in variable.declaredType.items}


def _convert(kind: str, name: str, value: object) -> object:
    try:
        if kind == "Real":
            return float(value)
        if kind == "Integer":
            if float(value) != int(float(value)):
                raise ValueError
            return int(float(value))
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return value.lower() in ("true", "1")
        return bool(value)
    except (TypeError, ValueError):
        raise FmuError(f"'{name}' takes a {kind} value, got {value!r}") from None
