"""A pythonfmu slave base that declares each variable once, with its unit and description.

pythonfmu 0.7 writes neither units nor type definitions nor InitialUnknowns; `to_xml`
adds them to the model description it builds (the guid is untouched), so that the
FMUs follow the Modelica Reference FMUs' conventions and `fmpy validate` is clean.
Get/set calls, pythonfmu's hot path, go through accessors compiled once per tuple of
value references (an `operator.itemgetter` over the dict that holds the values), else
through per-type tables of getters and setters: never an isinstance chain.
"""
from __future__ import annotations

import copy
import math
import pickle
from operator import attrgetter, itemgetter
from typing import Any, Callable
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real

from .parameters import declared

# unit -> (SimpleType name, quantity, SI factor, base-unit exponents)
UNITS: dict[str, tuple[str, str, float, dict[str, int]]] = {
    "mm": ("Length", "Length", 1e-3, {"m": 1}),
    "mm/s": ("Velocity", "Velocity", 1e-3, {"m": 1, "s": -1}),
    "mm2": ("LengthVariance", "LengthVariance", 1e-6, {"m": 2}),
    "mm2/s": ("LengthVarianceRate", "LengthVarianceRate", 1e-6, {"m": 2, "s": -1}),
    "mm2/s2": ("VelocityVariance", "VelocityVariance", 1e-6, {"m": 2, "s": -2}),
    "1/mm": ("PerLength", "PerLength", 1e3, {"m": -1}),
    "1/mm2": ("PerArea", "PerArea", 1e6, {"m": -2}),
    "1/s": ("Rate", "Rate", 1.0, {"s": -1}),
    "s": ("Time", "Time", 1.0, {"s": 1}),
    "Hz": ("Frequency", "Frequency", 1.0, {"s": -1}),
    "Hz2": ("FrequencyVariance", "FrequencyVariance", 1.0, {"s": -2}),
    "Hz2/s": ("FrequencyVarianceRate", "FrequencyVarianceRate", 1.0, {"s": -3}),
    "rad/s": ("AngularVelocity", "AngularVelocity", 1.0, {"rad": 1, "s": -1}),
    "rad2/s": ("PhaseVarianceRate", "PhaseVarianceRate", 1.0, {"rad": 2, "s": -1}),
    "deg": ("Angle", "Angle", math.pi / 180.0, {"rad": 1}),
    "1": ("Dimensionless", "Dimensionless", 1.0, {}),
}

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}


def zeros(kinds: dict[str, str]) -> dict[str, Any]:
    """A zero of the right FMI type for each name: the outputs before the model exists."""
    return {name: _ZERO[kind] for name, kind in kinds.items()}


class DeclaredSlave(Fmi2Slave):
    """Fmi2Slave whose variables carry units; subclasses call `declare` in __init__ and
    implement `start` (build the model at exitInitializationMode) and `step`.

    No exception leaves a slave method: pythonfmu turns one into fmi2Fatal and releases
    the Python instance, and the host's fmi2FreeInstance then releases it again and
    crashes the host. Instead, a ValueError from `start` (a bad parameter) is logged as an
    error naming it, and every doStep then returns fmi2Discard with that message; any
    other failure in a step is logged and returns fmi2Discard; a bad get/set is logged and
    ignored. A non-positive or non-finite step size is refused with fmi2Discard, too.

    The get/set handlers are pythonfmu's hot path: its C++ side calls `get_real(vrs)` etc.
    by name, with a fresh list of value references, once per FMI call. A variable declared
    with `store` keeps its value in a dict attribute of the slave (`self.outputs[name]`,
    `self.inputs[name]`); for each distinct tuple of value references the handlers compile,
    once, one accessor: `operator.itemgetter` over that dict for a get, a `dict.update` for a
    set, so that a batched get or set costs a few C calls whatever its length. Tuples that
    mix stores or name a variable without one take the per-variable getters and setters.
    """

    # Compiled accessors kept per FMI type; a host that asks for ever new combinations of
    # value references falls back to the per-variable path beyond this many.
    MAX_COMPILED = 256

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.failure: str | None = None
        self._units: dict[str, str] = {}
        self._getters: dict[str, dict[int, Callable[[], Any]]] = {k: {} for k in _KINDS}
        self._setters: dict[str, dict[int, Callable[[Any], None]]] = {k: {} for k in _KINDS}
        self._stores: dict[int, tuple[str, str]] = {}  # value reference -> (dict attribute, key)
        self._compiled_get: dict[str, dict[tuple[int, ...], Callable[[], list]]] = {k: {} for k in _KINDS}
        self._compiled_set: dict[str, dict[tuple[int, ...], Callable[[list], None]]] = {k: {} for k in _KINDS}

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
                cast = _CAST[kind]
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
            if unit not in UNITS:
                raise ValueError(f"variable '{name}': unit '{unit}' has no definition")
            self._units[name] = unit

    def declare_parameters(self, attribute: str = "params") -> None:
        """Register every declared field of the parameter dataclass held in `attribute` under
        its dotted name (looked up on each access, so that a restored state takes effect)."""
        for f, meta in declared(getattr(self, attribute)):
            kind = "Boolean" if f.type in ("bool", bool) else "Integer" if f.type in ("int", int) else "Real"
            cast = _CAST[kind]
            self.declare(meta["name"], kind, "parameter", meta["description"],
                         getter=lambda f=f: getattr(getattr(self, attribute), f.name),
                         setter=lambda v, f=f, cast=cast: setattr(getattr(self, attribute), f.name, cast(v)),
                         unit="" if kind != "Real" else meta["unit"] or "1",
                         variability="tunable" if meta["tunable"] else "fixed")

    # --- FMI get/set: compiled accessors, else the per-variable tables ----------------------
    # Each handler returns a list as long as vrs (pythonfmu's C++ side reads it with
    # PyList_GetItem) and lets no exception out.
    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            return self._compiled_get["Real"][tuple(vrs)]()
        except Exception:  # noqa: BLE001 - not compiled yet, or a getter failed
            return self._get("Real", vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        try:
            return self._compiled_get["Integer"][tuple(vrs)]()
        except Exception:  # noqa: BLE001
            return self._get("Integer", vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        try:
            return self._compiled_get["Boolean"][tuple(vrs)]()
        except Exception:  # noqa: BLE001
            return self._get("Boolean", vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        try:
            self._compiled_set["Real"][tuple(vrs)](values)
        except Exception:  # noqa: BLE001
            self._set("Real", vrs, values)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        try:
            self._compiled_set["Integer"][tuple(vrs)](values)
        except Exception:  # noqa: BLE001
            self._set("Integer", vrs, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        try:
            self._compiled_set["Boolean"][tuple(vrs)](values)
        except Exception:  # noqa: BLE001
            self._set("Boolean", vrs, values)

    def get_string(self, vrs: list[int]) -> list[str]:
        for vr in vrs:
            self.log_error(f"value reference {vr} is not a String variable")
        return [""] * len(vrs)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        for vr in vrs:
            self.log_error(f"value reference {vr} is not a settable String variable")

    def _get(self, kind: str, vrs: list[int]) -> list[Any]:
        """Per-variable get: compiles an accessor for next time; logs a bad reference or a
        failing getter and gives a zero in its place."""
        try:
            getters = self._getters[kind]
            values = []
            for vr in vrs:
                getter = getters.get(vr)
                if getter is None:
                    self.log_error(f"value reference {vr} is not a {kind} variable")
                    values.append(_ZERO[kind])
                    continue
                try:
                    values.append(getter())
                except Exception as error:  # noqa: BLE001 - see the class docstring
                    self.log_error(f"getting value reference {vr} ({kind}) failed: {type(error).__name__}: {error}")
                    values.append(_ZERO[kind])
            self._compile_get(kind, tuple(vrs))
            return values
        except Exception as error:  # noqa: BLE001
            self.log_error(f"get {kind} failed: {type(error).__name__}: {error}")
            return [_ZERO[kind]] * len(vrs)

    def _set(self, kind: str, vrs: list[int], values: list[Any]) -> None:
        """Per-variable set: compiles an accessor for next time; logs a bad reference or a
        failing setter and skips it."""
        try:
            setters = self._setters[kind]
            for vr, value in zip(vrs, values):
                setter = setters.get(vr)
                if setter is None:
                    self.log_error(f"value reference {vr} is not a settable {kind} variable")
                    continue
                try:
                    setter(value)
                except Exception as error:  # noqa: BLE001 - see the class docstring
                    self.log_error(f"setting value reference {vr} ({kind}) to {value!r} failed: "
                                   f"{type(error).__name__}: {error}")
            self._compile_set(kind, tuple(vrs))
        except Exception as error:  # noqa: BLE001
            self.log_error(f"set {kind} failed: {type(error).__name__}: {error}")

    def _compile_get(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are of this kind."""
        compiled = self._compiled_get[kind]
        getters = self._getters[kind]
        if key in compiled or len(compiled) >= self.MAX_COMPILED or not all(vr in getters for vr in key):
            return
        stores = {self._stores.get(vr, (None, None))[0] for vr in key}
        if len(stores) == 1 and None not in stores:
            source = attrgetter(stores.pop())
            names = [self._stores[vr][1] for vr in key]
            if len(names) == 1:
                name = names[0]
                accessor = lambda: [source(self)[name]]  # noqa: E731
            else:
                pick = itemgetter(*names)
                accessor = lambda: list(pick(source(self)))  # noqa: E731
        elif not key:
            accessor = list
        else:
            chosen = [getters[vr] for vr in key]
            accessor = lambda: [g() for g in chosen]  # noqa: E731
        compiled[key] = accessor

    def _compile_set(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are settable of this kind."""
        compiled = self._compiled_set[kind]
        setters = self._setters[kind]
        if key in compiled or len(compiled) >= self.MAX_COMPILED or not all(vr in setters for vr in key):
            return
        stores = {self._stores.get(vr, (None, None))[0] for vr in key}
        cast = _CAST[kind]
        if len(stores) == 1 and None not in stores:
            target = attrgetter(stores.pop())
            names = [self._stores[vr][1] for vr in key]
            if len(names) == 1:
                name = names[0]
                accessor = lambda values: target(self).__setitem__(name, cast(values[0]))  # noqa: E731
            else:
                accessor = lambda values: target(self).update(zip(names, map(cast, values)))  # noqa: E731
        else:
            chosen = [setters[vr] for vr in key]

            def accessor(values: list) -> None:
                for setter, value in zip(chosen, values):
                    setter(value)
        compiled[key] = accessor

    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Build the model from the parameters; raise ValueError naming a bad one."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:
        raise NotImplementedError

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self.start_time = start_time

    def exit_initialization_mode(self) -> None:
        try:
            self.start()
            self.failure = None
        except ValueError as error:
            self.failure = str(error)
            self.log_error(self.failure)
        except Exception as error:  # noqa: BLE001 - see the class docstring
            self.failure = f"initialization failed: {type(error).__name__}: {error}"
            self.log_error(self.failure)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure is not None:
            self.log_error(f"not initialized: {self.failure}")
            return False
        if not (math.isfinite(step_size) and step_size > 0.0):
            self.log_error(f"step size must be positive and finite, got {step_size}")
            return False
        try:
            return self.step(current_time, step_size)
        except Exception as error:  # noqa: BLE001 - see the class docstring
            self.log_error(f"step at t = {current_time:g} failed: {type(error).__name__}: {error}")
            return False

    # --- FMU state: get/set and serialize ----------------------------------------------------
    # The whole model is saved: the cores' arrays, random generators, gait and filter state.
    # Subclasses name the attributes that hold it; copies are deep, so that a state can be
    # restored again and again, and a running instance never shares objects with a saved one.
    STATE_ATTRIBUTES: tuple[str, ...] = ("params", "inputs", "outputs", "start_time", "failure")
    STATE_MAGIC = b"HeartLander FMU state 1\n"

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return copy.deepcopy({name: getattr(self, name) for name in self.STATE_ATTRIBUTES}
                                 | {"class": type(self).__name__})
        except Exception as error:  # noqa: BLE001 - see the class docstring
            self.log_error(f"cannot save the FMU state: {type(error).__name__}: {error}")
            return {"class": None}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or state.get("class") != type(self).__name__:
            self.log_error(f"not a {type(self).__name__} state; the instance is unchanged")
            return
        restored = copy.deepcopy(state)
        for name in self.STATE_ATTRIBUTES:
            setattr(self, name, restored[name])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        """Serialized state: a header, then a pickle. Restore only states this FMU wrote."""
        try:
            return DeclaredSlave.STATE_MAGIC + pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - see the class docstring; an empty state restores nothing
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        if not data.startswith(DeclaredSlave.STATE_MAGIC):
            return {"class": None}
        try:
            return pickle.loads(data[len(DeclaredSlave.STATE_MAGIC):])
        except Exception:  # noqa: BLE001 - see the class docstring
            return {"class": None}

    # --- model description ------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:
        root = super().to_xml(model_options)
        self._add_unit_definitions(root)
        self._add_units_to_variables(root)
        self._add_initial_unknowns(root)
        return root

    def _add_unit_definitions(self, root: Element) -> None:
        used = sorted(set(self._units.values()), key=list(UNITS).index)
        if not used:
            return
        position = list(root).index(root.find("CoSimulation")) + 1
        unit_defs = Element("UnitDefinitions")
        type_defs = Element("TypeDefinitions")
        for unit in used:
            type_name, quantity, factor, exponents = UNITS[unit]
            unit_node = SubElement(unit_defs, "Unit", name=unit)
            base = {k: str(v) for k, v in exponents.items()}
            if factor != 1.0:
                base["factor"] = repr(factor)
            SubElement(unit_node, "BaseUnit", base)
            simple = SubElement(type_defs, "SimpleType", name=type_name)
            SubElement(simple, "Real", quantity=quantity, unit=unit)
        root.insert(position, unit_defs)
        root.insert(position + 1, type_defs)

    def _add_units_to_variables(self, root: Element) -> None:
        for node in root.find("ModelVariables"):
            unit = self._units.get(node.get("name"))
            real = node.find("Real")
            if unit and real is not None:
                real.set("declaredType", UNITS[unit][0])
                real.set("unit", unit)

    def _add_initial_unknowns(self, root: Element) -> None:
        structure = root.find("ModelStructure")
        outputs = [str(i + 1) for i, v in enumerate(self.vars.values())
                   if v.causality == Fmi2Causality.output]
        if outputs:
            initial = SubElement(structure, "InitialUnknowns")
            for index in outputs:
                SubElement(initial, "Unknown", index=index)
