"""The pythonfmu slave base of both FMUs: each variable declared once, with its unit and
description; the life cycle with its error policy; the FMU state.

Its jobs are split by module: `model_description` adds what pythonfmu leaves out of the
model description, `accessors` holds the batched get/set, and this module the rest.
"""
from __future__ import annotations

import copy
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial
from pythonfmu.variables import Boolean, Integer, Real

from .accessors import CAST, CompiledAccessors
from .interface import Variable
from .life_cycle import MAX_START_TIME, MAX_STEP_SIZE, MIN_STEP_SIZE, LifeCycle, guarded  # noqa: F401 - the bounds
from .model_description import check_unit, complete
from .parameters import declared
from .state import Registry, StateError, decode, encode

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}

class DeclaredSlave(LifeCycle, CompiledAccessors, Fmi2Slave):
    """Fmi2Slave whose variables carry units; subclasses call `declare` in __init__ and
    implement `start` (build the model at exitInitializationMode) and `step`.

    No exception leaves a slave method, not even a BaseException (SystemExit,
    KeyboardInterrupt): pythonfmu turns one into fmi2Fatal and releases the Python
    instance, and the host's fmi2FreeInstance then releases it again and crashes the host.
    Instead, the life cycle's guard (fmu_common.life_cycle, shared with the FMI 3.0 base)
    logs it, a failed initialization refuses the steps after it, and a bad get/set is logged
    and ignored.

    The batched get/set handlers are `accessors.CompiledAccessors`'.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.init_life_cycle()
        self._declared: dict[str, dict] = {"units": {}, "enumerations": {}}  # for the model description
        self.init_accessors()
        self._read_guid()

    def declare(self, name: str, kind: str, causality: str, description: str,
                getter: Callable[[], Any] | None = None, setter: Callable[[Any], None] | None = None,
                unit: str = "", variability: str | None = None, store: str | None = None) -> None:
        """Register one variable; inputs and parameters need a setter.

        With `store` instead of a getter and setter, the value lives in the slave's dict
        attribute of that name, under `name`: the getter (and, for an input or parameter, a
        setter casting to the FMI type) read and write it there, and so do batched get/set,
        directly.
        """
        if store is not None:
            if getter is not None or setter is not None:
                raise ValueError(f"variable '{name}': give a store or a getter and setter, not both")
            getter = lambda: getattr(self, store)[name]  # noqa: E731
            if causality in ("input", "parameter"):
                cast = CAST[kind]
                setter = lambda v: getattr(self, store).__setitem__(name, cast(v))  # noqa: E731
        if getter is None:
            raise ValueError(f"variable '{name}': needs a getter or a store")
        causality_enum = Fmi2Causality[causality]
        if variability is None:
            if causality == "parameter":
                variability = "fixed"
            else:
                variability = "continuous" if kind == "Real" else "discrete"
        initial = {"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}.get(causality)
        var = _KINDS[kind](name, causality=causality_enum, description=description,
                           variability=Fmi2Variability[variability], initial=initial,
                           getter=getter, setter=setter)
        self.register_variable(var)
        self._getters[kind][var.value_reference] = getter
        if setter is not None:
            self._setters[kind][var.value_reference] = setter
        if store is not None:
            self._stores[var.value_reference] = (store, name)
        if unit:
            check_unit(name, unit)
            self._declared["units"][name] = unit

    def declare_variables(self, variables: tuple[Variable, ...], store: str) -> None:
        """Register the interface's inputs or outputs, their values kept in the dict attribute
        `store` (by name)."""
        for v in variables:
            self.declare(v.name, v.kind, v.causality, v.description, unit=v.unit, store=store)
            if v.enumeration is not None:
                self._declared["enumerations"][v.name] = v.enumeration

    def declare_parameters(self, attribute: str = "params") -> None:
        """Register every declared field of the parameter dataclass held in `attribute` under
        its dotted name (looked up on each access, so that a restored state takes effect)."""
        for f, meta in declared(getattr(self, attribute)):
            kind = "Boolean" if f.type in ("bool", bool) else "Integer" if f.type in ("int", int) else "Real"
            cast = CAST[kind]
            self.declare(meta["name"], kind, "parameter", meta["description"],
                         getter=lambda f=f: getattr(getattr(self, attribute), f.name),
                         setter=lambda v, f=f, meta=meta, cast=cast: self._set_parameter(attribute, f.name, meta, cast(v)),
                         unit="" if kind != "Real" else meta["unit"] or "1",
                         variability="tunable" if meta["tunable"] else "fixed")

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Build the model from the parameters; raise ValueError naming a bad one."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:
        raise NotImplementedError

    @guarded("SetupExperiment")
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self.take_start_time(start_time)

    # --- FMU state: get/set and serialize ----------------------------------------------------
    # The whole model is saved: the cores' arrays, random generators, gait and filter state.
    # Subclasses name the attributes that hold it and the schema table of their cores'
    # classes (fmu_common.state). In memory a state is a dict holding deep copies, so that it
    # restores again and again and a running instance never shares objects with it; serialized,
    # it is data only (format 2, docs/fmu-state.md).
    #
    # The contract with the binary shim (fmu_common/shim): every state object is a dict,
    # and a non-empty "refused" string in it says why it cannot be used: a damaged or foreign
    # byte string, a failed save, or a failed restore (which leaves the instance unchanged).
    # The shim then returns fmi2Error. No exception, BaseException included, leaves a hook:
    # pythonfmu would turn it into fmi2Fatal and free the Python instance under the host.
    # `life_cycle` (the phase, the time and the failure, fmu_common.life_cycle) comes first: a bad one
    # is refused before anything else is set, and the shim reads the phase from it after a set.
    STATE_ATTRIBUTES: tuple[str, ...] = ("life_cycle", "params", "inputs", "outputs", "start_time")
    STATE_REGISTRY: Registry = Registry(())
    _guid = ""  # this FMU's guid, from its model description (class-wide: deserializing has no instance)

    def _read_guid(self) -> None:
        description = Path(self.resources).parent / "modelDescription.xml" if self.resources else None
        if description is None or not description.is_file():  # at build time there is none yet
            return
        with description.open(errors="replace") as text:
            found = re.search(r'\sguid="([^"]*)"', text.read(4096))
        if found:
            type(self)._guid = found.group(1)

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {"refused": "", "class": type(self).__name__,
                    "attributes": copy.deepcopy({name: getattr(self, name) for name in self.STATE_ATTRIBUTES})}
        except BaseException as error:  # noqa: BLE001 - see above
            reason = f"cannot save the FMU state: {type(error).__name__}: {error}"
            self._log_state_error(reason)
            return {"refused": reason}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            reason = self._restore(state)
        except BaseException as error:  # noqa: BLE001 - see above
            reason = f"{type(error).__name__}: {error}"
        if reason:
            self._log_state_error(f"FMU state not restored: {reason}; the instance is unchanged")
            try:
                state["refused"] = reason
            except BaseException:  # noqa: BLE001 - not a dict: the shim refused it already
                pass

    def _restore(self, state: Any) -> str:
        """Restores a state; '' when done, else why not (the instance then is unchanged)."""
        if type(state) is not dict:
            return "not a state of this FMU"
        if state.get("refused"):
            return str(state["refused"])
        if state.get("class") != type(self).__name__:
            return f"a state of {state.get('class')!r}, not of {type(self).__name__}"
        attributes = state.get("attributes")
        if type(attributes) is not dict or set(attributes) != set(self.STATE_ATTRIBUTES):
            return "a state without the attributes this FMU saves"
        restored = copy.deepcopy(attributes)  # all or nothing: the copy is made before any is set
        for name in self.STATE_ATTRIBUTES:
            setattr(self, name, restored[name])
        return ""

    def _log_state_error(self, message: str) -> None:
        try:
            self.log_error(message)
        except BaseException:  # noqa: BLE001 - a hook's: see above
            pass

    @classmethod
    def _fmu_state_to_bytes(cls, state: dict[str, Any]) -> bytes:
        """The state serialized (cached in it: pythonfmu asks for the size, then the bytes);
        b"" when it cannot be, which the shim reports as an error."""
        try:
            if type(state) is not dict or state.get("refused") or state.get("class") != cls.__name__:
                return b""
            if "bytes" not in state:
                state["bytes"] = encode(cls.__name__, cls._guid, state["attributes"], cls.STATE_REGISTRY)
            return state["bytes"]
        except BaseException:  # noqa: BLE001 - see above
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict[str, Any]:
        try:
            attributes = decode(bytes(data), cls.__name__, cls._guid, cls.STATE_ATTRIBUTES, cls.STATE_REGISTRY)
            return {"refused": "", "class": cls.__name__, "attributes": attributes}
        except StateError as error:
            return {"refused": f"state refused: {error}"}
        except BaseException as error:  # noqa: BLE001 - see above
            return {"refused": f"state refused: malformed: {type(error).__name__}"}

    # --- model description ------------------------------------------------------------------
    # The inputs that exit_initialization_mode computes the outputs from (besides the
    # parameters): the initial outputs' dependencies (see model_description).
    INITIAL_INPUTS: tuple[str, ...] = ()

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        variables = list(self.vars.values())
        inputs = {v.name for v in variables if v.causality == Fmi2Causality.input}
        if not set(self.INITIAL_INPUTS) <= inputs:
            raise ValueError(f"INITIAL_INPUTS names no input: {sorted(set(self.INITIAL_INPUTS) - inputs)}")
        outputs = [i + 1 for i, v in enumerate(variables) if v.causality == Fmi2Causality.output]
        knowns = [i + 1 for i, v in enumerate(variables)
                  if v.causality == Fmi2Causality.parameter or v.name in self.INITIAL_INPUTS]
        return complete(super().to_xml(model_options or {}), self._declared["units"], outputs, knowns,
                        self._declared["enumerations"])
