"""Batched get/set for pythonfmu slaves: accessors compiled once per tuple of value references.

pythonfmu's C++ side calls `get_real(vrs)` etc. by name, with a fresh list of value
references, once per FMI call: its hot path. A variable declared with a `store` keeps its
value in a dict attribute of the slave (`self.outputs[name]`); for each distinct tuple of
value references the handlers compile, once, one accessor: `operator.itemgetter` over that
dict for a get (a (source, pick) pair of C callables: `list(pick(source(self)))`, with no
Python frame between), a `dict.update` for a set, so that a batched get or set costs a few
C calls whatever its length. Tuples that mix stores or name a variable without one take the
per-variable getters and setters. A bad reference is logged and skipped (a zero in its place
for a get); a failing accessor fails the call, which the life cycle's guard logs (a get then
gives zeros), so that no exception leaves a handler.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from operator import attrgetter, itemgetter
from typing import Any

from pythonfmu.enums import Fmi2Status

from .life_cycle import ALLOWED, guarded, refuse

KINDS = ("Real", "Integer", "Boolean")
ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False}
CAST = {"Real": float, "Integer": int, "Boolean": bool}


def _getter(kind: str) -> Callable[[Any, list[int]], list[Any]]:
    """get_<kind>: the last batch's accessor, else the one compiled for this batch, else the
    per-variable path; a failure gives a zero for each value, logged. The life cycle's guard
    inlined (fmu_common.life_cycle: a get runs in every phase a slave can be in)."""
    zero, name = ZERO[kind], f"get{kind}"

    def get(self, vrs: list[int]) -> list[Any]:
        try:
            recent, source, pick = self._recent[name]
            if vrs != recent:
                compiled = self._compiled[name].get(tuple(vrs))
                if compiled is None:
                    return self._get(kind, vrs)
                source, pick = compiled
            return list(pick(source(self)))
        except BaseException as error:  # noqa: BLE001 - the guard, inlined
            return refuse(self, name, error, [zero] * len(vrs))
    get.__name__ = f"get_{kind.lower()}"
    return get


def _setter(kind: str) -> Callable[[Any, list[int], list[Any]], None]:
    """set_<kind>: as _getter, for a set, in the phases ALLOWED["Set"]; a failure is logged."""
    allowed, name = ALLOWED["Set"], f"set{kind}"

    def set_(self, vrs: list[int], values: list[Any]) -> None:
        try:
            if self.phase not in allowed:
                return refuse(self, name, None, None)
            recent, target, keys = self._recent[name]
            if vrs != recent:
                compiled = self._compiled[name].get(tuple(vrs))
                if compiled is None:
                    return self._set(kind, vrs, values)
                target, keys = compiled
            target(self).update(zip(keys, values))
        except BaseException as error:  # noqa: BLE001 - the guard, inlined
            return refuse(self, name, error, None)
    set_.__name__ = f"set_{kind.lower()}"
    return set_


class CompiledAccessors:
    """Mixin of the FMI get/set handlers; the slave fills `_getters`, `_setters` and `_stores`
    as it declares variables (`init_accessors` makes them empty)."""

    # Compiled accessors kept per FMI type; a host that asks for ever new combinations of
    # value references falls back to the per-variable path beyond this many.
    MAX_COMPILED = 256

    def init_accessors(self) -> None:
        self._getters: dict[str, dict[int, Callable[[], Any]]] = {k: {} for k in KINDS}
        self._setters: dict[str, dict[int, Callable[[Any], None]]] = {k: {} for k in KINDS}
        self._stores: dict[int, tuple[str, str]] = {}  # value reference -> (dict attribute, key)
        # By handler ("getReal", "setReal", ...), the accessors compiled per tuple of value references:
        # a get accessor is (source, pick): the values are list(pick(source(self))); a set accessor
        # is (target, keys): target(self).update(zip(keys, values)), the values as pythonfmu passes
        # them, each of its FMI type's Python type already (PyFloat_FromDouble, PyLong_FromLong,
        # PyBool_FromLong); the per-variable path casts.
        self._compiled: dict[str, dict[tuple[int, ...], tuple]] = {f"{a}{k}": {} for a in ("get", "set") for k in KINDS}
        # The last accessor compiled per handler, with its references: a host repeats one batch per
        # type and step, and comparing the list it passes costs less than hashing it as a tuple.
        # (Two dicts for the four kinds of tables keep a slave's attributes within the 30 of a
        # split-keys instance dict: beyond them every attribute lookup costs more.)
        self._recent: dict[str, tuple] = {**{f"get{k}": ([], _nothing, _nothing) for k in KINDS},
                                          **{f"set{k}": ([], _own_setters, []) for k in KINDS}}

    # Each handler returns a list as long as vrs (pythonfmu's C++ side reads it with
    # PyList_GetItem); the guard (fmu_common.life_cycle) keeps every exception in.
    get_real = _getter("Real")
    get_integer = _getter("Integer")
    get_boolean = _getter("Boolean")
    set_real = _setter("Real")
    set_integer = _setter("Integer")
    set_boolean = _setter("Boolean")

    @guarded("Get", lambda vrs: [""] * len(vrs), "getString")
    def get_string(self, vrs: list[int]) -> list[str]:
        for vr in vrs:
            self.log_error(f"value reference {vr} is not a String variable")
        return [""] * len(vrs)

    @guarded("Set", None, "setString")
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        for vr in vrs:
            self.log_error(f"value reference {vr} is not a settable String variable")

    def _get(self, kind: str, vrs: list[int]) -> list[Any]:
        """Per-variable get, for a batch not compiled yet: compiles an accessor for next time; a
        bad reference is logged and gets a zero in its place."""
        getters = self._getters[kind]
        values = []
        for vr in vrs:
            getter = getters.get(vr)
            if getter is None:
                self.log_error(f"value reference {vr} is not a {kind} variable")
                values.append(ZERO[kind])
            else:
                values.append(getter())
        self._compile_get(kind, tuple(vrs))
        return values

    def _set(self, kind: str, vrs: list[int], values: list[Any]) -> None:
        """Per-variable set, for a batch not compiled yet: compiles an accessor for next time; a
        bad reference is logged and skipped."""
        setters = self._setters[kind]
        for vr, value in zip(vrs, values):
            setter = setters.get(vr)
            if setter is None:
                self.log_error(f"value reference {vr} is not a settable {kind} variable")
            else:
                setter(value)
        self._compile_set(kind, tuple(vrs))

    def _compile_get(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are of this kind."""
        compiled = self._compiled[f"get{kind}"]
        getters = self._getters[kind]
        if key in compiled or len(compiled) >= self.MAX_COMPILED or not all(vr in getters for vr in key):
            return
        stores = {self._stores.get(vr, (None, None))[0] for vr in key}
        source: Callable[[Any], Any] = _nothing
        if len(stores) == 1 and None not in stores:
            source = attrgetter(stores.pop())
            names = [self._stores[vr][1] for vr in key]
            if len(names) == 1:
                name = names[0]
                pick = lambda values: (values[name],)  # noqa: E731 - itemgetter of one name gives no tuple
            else:
                pick = itemgetter(*names)
        elif not key:
            pick = _nothing
        else:
            chosen = [getters[vr] for vr in key]
            pick = lambda _: [g() for g in chosen]  # noqa: E731
        compiled[key] = (source, pick)
        self._recent[f"get{kind}"] = (list(key), source, pick)

    def _compile_set(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are settable of this kind."""
        compiled = self._compiled[f"set{kind}"]
        setters = self._setters[kind]
        if key in compiled or len(compiled) >= self.MAX_COMPILED or not all(vr in setters for vr in key):
            return
        stores = {self._stores.get(vr, (None, None))[0] for vr in key}
        if len(stores) == 1 and None not in stores:
            accessor = (attrgetter(stores.pop()), [self._stores[vr][1] for vr in key])
        else:
            accessor = (_own_setters, [setters[vr] for vr in key])
        compiled[key] = accessor
        self._recent[f"set{kind}"] = (list(key), *accessor)

    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)


class _OwnSetters:
    """Stands in for a store's dict when variables have setters of their own: `update` calls
    each setter with its value."""

    @staticmethod
    def update(pairs: Iterable[tuple[Callable[[Any], None], Any]]) -> None:
        for setter, value in pairs:
            setter(value)


def _own_setters(_: object) -> type[_OwnSetters]:
    """The set accessor's target of variables with setters of their own (or of none)."""
    return _OwnSetters


def _nothing(_: object) -> tuple:
    """The get accessor's source and pick of no references (an empty batch)."""
    return ()
