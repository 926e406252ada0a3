"""The pythonfmu slave base of both FMUs: each variable declared once, with its unit and
description; the life cycle with its error policy; the FMU state.

Its jobs are split by module: `model_description` adds what pythonfmu leaves out of the
model description, `accessors` holds the batched get/set, `fmu_state` the FMU state hooks,
and this module the rest.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial
from pythonfmu.variables import Boolean, Integer, Real

from .accessors import CAST, CompiledAccessors
from .fmu_state import FmuState
from .interface import Variable
from .life_cycle import MAX_START_TIME, MAX_STEP_SIZE, MIN_STEP_SIZE, LifeCycle, guarded  # noqa: F401 - the bounds
from .model_description import check_unit, complete
from .parameters import declared, fmi_bounds

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}

class DeclaredSlave(LifeCycle, CompiledAccessors, FmuState, Fmi2Slave):
    """Fmi2Slave whose variables carry units; subclasses call `declare` in __init__ and
    implement `start` (build the model at exitInitializationMode) and `step`.

    No exception leaves a slave method, not even a BaseException (SystemExit,
    KeyboardInterrupt): pythonfmu turns one into fmi2Fatal and releases the Python
    instance, and the host's fmi2FreeInstance then releases it again and crashes the host.
    Instead, the life cycle's guard (fmu_common.life_cycle, shared with the FMI 3.0 base)
    logs it, a failed initialization refuses the steps after it, and a bad get/set is logged
    and ignored.

    The batched get/set handlers are `accessors.CompiledAccessors`', the FMU state hooks
    `fmu_state.FmuState`'s (the subclass sets STATE).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.init_life_cycle()
        self._declared: dict[str, dict] = {"units": {}, "enumerations": {}, "bounds": {}}  # for the model description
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
            if kind != "Boolean":
                self._declared["bounds"][meta["name"]] = fmi_bounds(meta, kind)

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Build the model from the parameters; raise ValueError naming a bad one."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:
        raise NotImplementedError

    @guarded("SetupExperiment")
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self.take_start_time(start_time)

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
                        self._declared["enumerations"], self._declared["bounds"])
