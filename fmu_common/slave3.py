"""The pythonfmu3 slave base of both FMI 3.0 twins: the interface's vectors as arrays, units,
structural parameters, dependencies, and the same life cycle and error policy as the FMI 2.0
base (fmu_common.slave).

The variables come from the same declarations as the FMI 2.0 FMUs: the parameter dataclass
(scalars, same names and units) and the interface files, grouped by fmu_common.arrays
(`E.x`, `E.y`, `E.z` -> the array `E`); an enumerated output is an `<Enumeration>` of its
`<EnumerationType>` (read with fmi3GetInt64). An array's length is a structural parameter
(`axes` = 3, `quaternion` = 4; fixed: any other value is refused with a logged error).
The model description declares no direct feedthrough on the outputs and the knowns the
initial outputs depend on, as the FMI 2.0 one does (see fmu_common.model_description).

The life cycle and its error policy are fmu_common.life_cycle's, as for the FMI 2.0 base: no
exception leaves a life-cycle call; a bad parameter, doStep before initialization or a step
size outside [1e-9 s, 1e6 s] give fmi3Discard with a logged message; a fixed parameter set after
initialization keeps its value. `time` is the independent variable.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu3 import (
    Boolean,
    Dimension,
    Enumeration,
    EnumerationType,
    Float64,
    Fmi3Causality,
    Fmi3Slave,
    Fmi3Status,
    Fmi3Variability,
    Int32,
    UInt64,
)
from pythonfmu3.enums import Fmi3Initial
from pythonfmu3.unit import Unit

from .arrays import SIZES, Grouped, group
from .fmu_state import FmuState
from .interface import Enumeration as EnumerationDeclaration
from .interface import Variable, enumerations
from .life_cycle import LifeCycle, guarded
from .model_description import UNITS, add_bounds, check_unit
from .parameters import declared, fmi_bounds

_KINDS = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}


class DeclaredSlave3(LifeCycle, FmuState, Fmi3Slave):
    """Fmi3Slave whose variables come from the interface files; subclasses (with a model mixin
    giving `start`, `step` and the `params`, `inputs` and `outputs` they hold) call
    `declare_parameters` and `declare_interface` in __init__; the FMU state hooks are
    `fmu_state.FmuState`'s (the subclass sets STATE), as for the FMI 2.0 base."""

    INITIAL_INPUTS: tuple[str, ...] = ()

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.init_life_cycle()
        self._grouped: dict[str, Grouped] = {}
        self._size_references: dict[str, int] = {}
        self._bounds: dict[str, tuple] = {}  # parameter name -> (min, max), for the model description
        self._read_guid()
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="Simulation time",
                                       unit=self._unit("time", "s"), getter=lambda: self.time))
        for name, (size, text) in SIZES.items():
            var = UInt64(name, causality=Fmi3Causality.structuralParameter, variability=Fmi3Variability.fixed,
                         initial=Fmi3Initial.exact, description=text, getter=lambda size=size: size,
                         setter=lambda value, name=name, size=size: self._keep_size(name, size, value))
            self.register_variable(var)
            self._size_references[name] = var.value_reference

    def _keep_size(self, name: str, size: int, value: Any) -> None:
        if int(getattr(value, "value", value)) != size:
            self.log_error(f"structural parameter '{name}' is {size}, got {value}: the model's vectors have {size} elements")

    def _unit(self, name: str, unit: str) -> str:
        check_unit(name, unit)
        if unit not in self.units:
            _, _, factor, exponents = UNITS[unit]
            self.register_units([Unit(unit, factor=factor, **exponents)])
        return unit

    def declare_parameters(self, attribute: str = "params") -> None:
        """Every declared field of the parameter dataclass in `attribute`, as scalars named and
        united as in the FMI 2.0 FMU."""
        for f, meta in declared(getattr(self, attribute)):
            kind = "Boolean" if f.type in ("bool", bool) else "Integer" if f.type in ("int", int) else "Real"
            extra = {"unit": self._unit(meta["name"], meta["unit"] or "1")} if kind == "Real" else {}
            var = _KINDS[kind](meta["name"], causality=Fmi3Causality.parameter, description=meta["description"],
                               variability=Fmi3Variability.tunable if meta["tunable"] else Fmi3Variability.fixed,
                               initial=Fmi3Initial.exact, **extra,
                               getter=lambda f=f: getattr(getattr(self, attribute), f.name),
                               setter=lambda v, f=f, meta=meta, cast=_CAST[kind]:
                                   self._set_parameter(attribute, f.name, meta, cast(v)))
            self.register_variable(var)
            if kind != "Boolean":
                self._bounds[meta["name"]] = fmi_bounds(meta, kind)

    def declare_interface(self, variables: tuple[Variable, ...], store: str) -> None:
        """The interface's inputs or outputs, vectors as arrays, values kept by scalar name in the
        dict attribute `store` (shared with the model mixin)."""
        enumerated = enumerations(variables)
        for g in group(variables):
            extra: dict[str, Any] = {}
            if g.kind == "Real":
                extra["unit"] = self._unit(g.name, g.unit or "1")
            if g.size is not None:
                extra["dimensions"] = [Dimension(valueReference=str(self._size_references[g.size]))]
            if g.causality == "input":
                extra["start"] = list(g.starts) if g.size else g.starts[0]
            getter, setter = self._accessors(g, store)
            declared = enumerated.get(g.name)
            kind = Enumeration if declared is not None else _KINDS[g.kind]
            var = kind(g.name, causality=Fmi3Causality[g.causality], description=g.description,
                       variability=Fmi3Variability.continuous if g.kind == "Real" else Fmi3Variability.discrete,
                       initial=Fmi3Initial.calculated if g.causality == "output" else None,
                       getter=getter, setter=setter if g.causality == "input" else None, **extra)
            if declared is not None:
                var.dimensions = []  # pythonfmu3 0.3.4's get_int64 reads it, which its Enumeration lacks (a scalar)
            self.register_variable(var, var_type=_enumeration_type(declared) if declared is not None else None)
            self._grouped[g.name] = g

    def _accessors(self, g: Grouped, store: str) -> tuple[Callable[[], Any], Callable[[Any], None]]:
        cast = _CAST[g.kind]
        if g.size is None:
            name = g.name
            return (lambda: getattr(self, store)[name],
                    lambda value: getattr(self, store).__setitem__(name, cast(value)))
        members = g.members

        def get() -> list:
            values = getattr(self, store)
            return [values[m] for m in members]

        def set_(new: Any) -> None:
            getattr(self, store).update(zip(members, map(cast, new)))
        return get, set_

    def log_error(self, message: str) -> None:
        self.log(message, Fmi3Status.error)

    # --- life cycle (fmu_common.life_cycle; the model mixin gives start and step) -------------------
    @guarded("SetupExperiment")
    def setup_experiment(self, start_time: float) -> None:
        self.take_start_time(start_time)

    # --- model description ------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml(model_options or {})
        add_bounds(root.find("ModelVariables"), self._bounds)
        variables = list(self.vars.values())
        initial_inputs = {g.name for g in self._grouped.values() if set(g.members) & set(self.INITIAL_INPUTS)}
        knowns = sorted(v.value_reference for v in variables
                        if v.causality == Fmi3Causality.parameter or v.name in initial_inputs)
        listed = " ".join(map(str, knowns))
        for node in root.find("ModelStructure"):
            if node.tag == "Output":
                node.set("dependencies", "")  # no direct feedthrough: outputs change only in doStep
            elif node.tag == "InitialUnknown":
                node.set("dependencies", listed)
        return root


def _enumeration_type(declared: EnumerationDeclaration) -> EnumerationType:
    """pythonfmu3's EnumerationType of an interface Enumeration, its items described (an
    enumerated variable is read with fmi3GetInt64)."""
    made = EnumerationType(declared.name, values=())
    for name, value, description in declared.items:
        made.add_value(name, value, description)
    return made


__all__ = ["DeclaredSlave3"]
