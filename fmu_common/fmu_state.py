"""The FMU state hooks of both slave bases (fmu_common.slave, fmu_common.slave3): get, set,
serialize and deserialize (docs/fmu-state.md).

A state is a flat dict of values (fmu_common.state): the slave's parameters, inputs and
outputs by FMI name, its start time, its life cycle, and its core's true state
(`core.state()`, under the core's attribute name). Restoring builds everything anew before
it touches the instance: the values are checked against the schema (the slave's fields, then,
with a core built from the state's parameters, the core's `state_schema()`), the core loads
them (`load_state`), and only then are the new parameters, inputs, outputs and core swapped
in. A state that fails anywhere leaves the instance as it was.

The contract with the binary shim (fmu_common's shim): every state object is a dict, and a
non-empty "refused" string in it says why it cannot be used (a damaged or foreign byte
string, a failed save, a failed restore); the shim then returns fmi2Error. No exception,
BaseException included, leaves a hook: pythonfmu would turn it into fmi2Fatal and free the
Python instance under the host.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .interface import Variable
from .life_cycle import MAX_START_TIME
from .parameters import declared
from .state import Decoded, Field, StateError, StateSchema, check_version, encode, nested, part, read

_KIND = {"Real": "float", "Integer": "int", "Boolean": "bool"}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}
INT32 = {"low": -2**31, "high": 2**31 - 1}  # an FMI Integer's range: a get of a larger int raises in pythonfmu


@dataclass(frozen=True)
class SlaveState:
    """What an FMU's state holds besides the slave base's own values, declared by the FMU
    (plant_fmu/state_schema.py, estimator_fmu/state_schema.py).

    core: the slave attribute that holds the core (None until it is built);
    parameters: the parameter dataclass; inputs, outputs: the interface's variables;
    new_core(params, start_time): a core built from valid parameters, to load a state into;
    core_required: whether an initialized instance always has its core (the plant's does;
    the estimator's waits for a tracker sample).
    """
    core: str
    parameters: type
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    new_core: Callable[[Any, float], Any]
    core_required: bool


class FmuState:
    """Mixin of the FMU state hooks; the slave class sets STATE and has `params`, `inputs`,
    `outputs`, `start_time` and its core attribute."""

    STATE: SlaveState
    _guid = ""  # this FMU's guid, from its model description (class-wide: deserializing has no instance)
    _schemas: dict[type, tuple[StateSchema, StateSchema]] = {}

    def _read_guid(self) -> None:
        description = Path(self.resources).parent / "modelDescription.xml" if self.resources else None
        if description is None or not description.is_file():  # at build time there is none yet
            return
        with description.open(errors="replace") as text:
            found = re.search(r'\sguid="([^"]*)"', text.read(4096))
        if found:
            type(self)._guid = found.group(1)

    # The life cycle's values (life_cycle_fields, life_cycle_state, load_life_cycle,
    # life_cycle_initialized) are the life cycle's own: fmu_common.life_cycle.LifeCycle.

    # --- the schema of the slave's values -----------------------------------------------------------
    @classmethod
    def _slave_schemas(cls) -> tuple[StateSchema, StateSchema]:
        """(values of any type, values within their declared ranges) of the slave's own fields:
        before initialization a parameter may hold any value of its type, as a set gives it."""
        if cls not in FmuState._schemas:
            s = cls.STATE
            common = [Field("core", "bool"), Field("start_time", "float", low=-MAX_START_TIME, high=MAX_START_TIME),
                      *cls.life_cycle_fields(),
                      *(_variable_field("input.", v, finite=False) for v in s.inputs),
                      *(_output_field(v) for v in s.outputs)]
            loose, ranged = [], []
            for f, meta in declared(s.parameters()):
                kind = _parameter_kind(f.type)
                name, ints = "parameter." + meta["name"], INT32 if kind == "int" else {}
                loose.append(Field(name, kind, finite=False, **ints))
                low, high = _tighter(meta["low"], ints.get("low"), max), _tighter(meta["high"], ints.get("high"), min)
                ranged.append(loose[-1] if kind == "bool" else Field(name, kind, low=low, high=high))
            name = cls.__name__
            FmuState._schemas[cls] = (StateSchema(name, 0, (*common, *loose)), StateSchema(name, 0, (*common, *ranged)))
        return FmuState._schemas[cls]

    # --- saving -----------------------------------------------------------------------------------
    def _state_values(self) -> dict[str, Any]:
        """The state: copies of the slave's values and its core's true state."""
        s = self.STATE
        core = getattr(self, s.core)
        values: dict[str, Any] = {"core": core is not None, "start_time": float(self.start_time),
                                  **self.life_cycle_state()}
        for f, meta in declared(self.params):
            values["parameter." + meta["name"]] = _CAST_PARAMETER[_parameter_kind(f.type)](getattr(self.params, f.name))
        values.update(("input." + v.name, _CAST[v.kind](self.inputs[v.name])) for v in s.inputs)
        values.update(("output." + v.name, _CAST[v.kind](self.outputs[v.name])) for v in s.outputs)
        if core is not None:
            values.update((f"{s.core}.{name}", value) for name, value in core.state().items())
        return values

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            core = getattr(self, self.STATE.core)
            version = core.state_schema().version if core is not None else 0
            return {"refused": "", "class": type(self).__name__, "version": version, "values": self._state_values()}
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            reason = f"cannot save the FMU state: {type(error).__name__}: {error}"
            self._log_state_error(reason)
            return {"refused": reason}

    @classmethod
    def _fmu_state_to_bytes(cls, state: dict[str, Any]) -> bytes:
        """The state serialized (cached in it: pythonfmu asks for the size, then the bytes);
        b"" when it cannot be, which the shim reports as an error."""
        try:
            if type(state) is not dict or state.get("refused") or state.get("class") != cls.__name__:
                return b""
            if "bytes" not in state:
                schema = StateSchema(cls.__name__, state["version"], ())
                state["bytes"] = encode(schema, state["values"], cls.__name__, cls._guid)
            return state["bytes"]
        except BaseException:  # noqa: BLE001 - see the module docstring
            return b""

    # --- restoring --------------------------------------------------------------------------------
    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict[str, Any]:
        """The state in a serialized one, checked through to a loaded core (which is dropped:
        setting the state builds its own); a dict with the refusal's reason if it fails."""
        try:
            decoded = read(bytes(data), cls.__name__, cls._guid)
            cls._prepare(decoded)
            return {"refused": "", "class": cls.__name__, "version": decoded.version, "values": decoded.values}
        except StateError as error:
            return {"refused": f"state refused: {error}"}
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            return {"refused": f"state refused: malformed: {type(error).__name__}"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            reason = self._restore(state)
        except BaseException as error:  # noqa: BLE001 - see the module docstring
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
        if state.get("class") != type(self).__name__ or type(state.get("values")) is not dict:
            return f"a state of {state.get('class')!r}, not of {type(self).__name__}"
        try:
            params, core = self._prepare(Decoded(type(self).__name__, state.get("version"), state["values"]))
        except StateError as error:
            return f"state refused: {error}"
        self._swap(state["values"], params, core)
        return ""

    @classmethod
    def _prepare(cls, decoded: Decoded) -> tuple[Any, Any]:
        """(parameters, core loaded with the state or None) of checked values; StateError naming
        what is wrong. Nothing of a running instance is touched."""
        s, values = cls.STATE, decoded.values
        if type(values) is not dict:
            raise StateError("malformed: the values are not a dict")
        prefix = s.core + "."
        own = {name: value for name, value in values.items() if not str(name).startswith(prefix)}
        loose, ranged = cls._slave_schemas()
        loose.check(own)
        initialized = cls.life_cycle_initialized(own)
        params = s.parameters()
        for f, meta in declared(params):
            setattr(params, f.name, own["parameter." + meta["name"]])
        if initialized:
            ranged.check(own)
            try:
                params.validate()
            except ValueError as error:
                raise StateError(f"parameters: {error}") from None
        if own["core"] and not initialized:
            raise StateError("field 'core': a core in a state that is not initialized and stepping")
        if not own["core"]:
            if initialized and s.core_required:
                raise StateError("field 'core': an initialized instance without its core")
            check_version(decoded, StateSchema(cls.__name__, 0, ()))
            if len(own) != len(values):
                raise StateError(f"fields of {prefix}* in a state without its core")
            return params, None
        return params, cls._load_core(params, own["start_time"], part(prefix, values), decoded, prefix)

    @classmethod
    def _load_core(cls, params: Any, start_time: float, values: dict[str, Any], decoded: Decoded, prefix: str) -> Any:
        try:
            core = cls.STATE.new_core(params, start_time)
        except Exception as error:  # noqa: BLE001 - parameters that validate() passes but the core refuses
            raise StateError(f"the core cannot be built: {type(error).__name__}: {error}") from None
        schema = core.state_schema()
        check_version(decoded, StateSchema(cls.__name__, schema.version, ()))
        schema.prefixed(prefix).check(nested(prefix, values))
        try:
            core.load_state(values)
        except StateError as error:
            raise StateError(str(error).replace("field '", f"field '{prefix}", 1)) from None
        except Exception as error:  # noqa: BLE001 - a value the checks let through that the core cannot take
            raise StateError(f"{prefix[:-1]}: the state does not load: {type(error).__name__}: {error}") from None
        return core

    def _swap(self, values: dict[str, Any], params: Any, core: Any) -> None:
        """Put a prepared state in place (assignments only: nothing here fails)."""
        s = self.STATE
        outputs = {v.name: values["output." + v.name] for v in s.outputs}
        if core is not None:
            core.outputs.update(outputs)
            outputs = core.outputs  # the core's own dict: the getters read it in place
        self.params = params
        self.inputs = {v.name: values["input." + v.name] for v in s.inputs}
        setattr(self, s.core, core)
        self.outputs = outputs
        self.start_time = values["start_time"]
        self.load_life_cycle(values)

    def _log_state_error(self, message: str) -> None:
        try:
            self.log_error(message)
        except BaseException:  # noqa: BLE001 - see the module docstring
            pass


def _parameter_kind(annotation: Any) -> str:
    return "bool" if annotation in ("bool", bool) else "int" if annotation in ("int", int) else "float"


_CAST_PARAMETER = {"bool": bool, "int": int, "float": float}


def _output_field(v: Variable) -> Field:
    """An output: finite, an enumeration's one of its items."""
    if v.enumeration is not None:
        return Field("output." + v.name, "int", choices=tuple(value for _, value, _ in v.enumeration.items))
    return _variable_field("output.", v, finite=True)


def _variable_field(prefix: str, v: Variable, finite: bool) -> Field:
    return Field(prefix + v.name, _KIND[v.kind], finite=finite, **(INT32 if v.kind == "Integer" else {}))


def _tighter(declared: float | None, limit: float | None, pick: Callable[[float, float], float]) -> float | None:
    return declared if limit is None else limit if declared is None else pick(declared, limit)


__all__ = ["FmuState", "SlaveState"]
