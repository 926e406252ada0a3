"""Batched get/set for pythonfmu slaves: accessors compiled once per tuple of value references.

pythonfmu's C++ side calls `get_real(vrs)` etc. by name, with a fresh list of value
references, once per FMI call: its hot path. A variable declared with a `store` keeps its
value in a dict attribute of the slave (`self.outputs[name]`); for each distinct tuple of
value references the handlers compile, once, one accessor: `operator.itemgetter` over that
dict for a get (a (source, pick) pair of C callables: `list(pick(source(self)))`, with no
Python frame between), a `dict.update` for a set, so that a batched get or set costs a few
C calls whatever its length. Tuples that mix stores or name a variable without one take the
per-variable getters and setters. A bad reference or a failing accessor is logged and
skipped (a zero in its place for a get); no exception leaves a handler, not even a
BaseException such as SystemExit or KeyboardInterrupt.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from operator import attrgetter, itemgetter
from typing import Any

from pythonfmu.enums import Fmi2Status

KINDS = ("Real", "Integer", "Boolean")
ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False}
CAST = {"Real": float, "Integer": int, "Boolean": bool}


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
        # A get accessor is (source, pick): the values are list(pick(source(self))).
        self._compiled_get: dict[str, dict[tuple[int, ...], tuple[Callable, Callable]]] = {k: {} for k in KINDS}
        # A set accessor is (target, keys, cast): target(self).update(zip(keys, map(cast, values))).
        self._compiled_set: dict[str, dict[tuple[int, ...], tuple[Callable, list, Callable]]] = {k: {} for k in KINDS}
        # The last accessor compiled per type, with its references: a host repeats one batch per
        # type and step, and comparing the list it passes costs less than hashing it as a tuple.
        self._recent_get: dict[str, tuple[list[int], Callable, Callable]] = {k: ([], _nothing, _nothing) for k in KINDS}
        self._recent_set: dict[str, tuple[list[int], Callable, list, Callable]] = {
            k: ([], _own_setters, [], _same) for k in KINDS}

    # Each handler returns a list as long as vrs (pythonfmu's C++ side reads it with
    # PyList_GetItem) and lets no exception out.
    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            recent, source, pick = self._recent_get["Real"]
            if vrs != recent:
                source, pick = self._compiled_get["Real"][tuple(vrs)]
            return list(pick(source(self)))
        except BaseException:  # noqa: BLE001 - not compiled yet, or a getter failed
            return self._get("Real", vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        try:
            recent, source, pick = self._recent_get["Integer"]
            if vrs != recent:
                source, pick = self._compiled_get["Integer"][tuple(vrs)]
            return list(pick(source(self)))
        except BaseException:  # noqa: BLE001
            return self._get("Integer", vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        try:
            recent, source, pick = self._recent_get["Boolean"]
            if vrs != recent:
                source, pick = self._compiled_get["Boolean"][tuple(vrs)]
            return list(pick(source(self)))
        except BaseException:  # noqa: BLE001
            return self._get("Boolean", vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        try:
            recent, target, keys, cast = self._recent_set["Real"]
            if vrs != recent:
                target, keys, cast = self._compiled_set["Real"][tuple(vrs)]
            target(self).update(zip(keys, map(cast, values)))
        except BaseException:  # noqa: BLE001
            self._set("Real", vrs, values)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        try:
            recent, target, keys, cast = self._recent_set["Integer"]
            if vrs != recent:
                target, keys, cast = self._compiled_set["Integer"][tuple(vrs)]
            target(self).update(zip(keys, map(cast, values)))
        except BaseException:  # noqa: BLE001
            self._set("Integer", vrs, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        try:
            recent, target, keys, cast = self._recent_set["Boolean"]
            if vrs != recent:
                target, keys, cast = self._compiled_set["Boolean"][tuple(vrs)]
            target(self).update(zip(keys, map(cast, values)))
        except BaseException:  # noqa: BLE001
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
                    values.append(ZERO[kind])
                    continue
                try:
                    values.append(getter())
                except BaseException as error:  # noqa: BLE001 - see the module docstring
                    self.log_error(f"getting value reference {vr} ({kind}) failed: {type(error).__name__}: {error}")
                    values.append(ZERO[kind])
            self._compile_get(kind, tuple(vrs))
            return values
        except BaseException as error:  # noqa: BLE001
            self.log_error(f"get {kind} failed: {type(error).__name__}: {error}")
            return [ZERO[kind]] * len(vrs)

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
                except BaseException as error:  # noqa: BLE001 - see the module docstring
                    self.log_error(f"setting value reference {vr} ({kind}) to {value!r} failed: "
                                   f"{type(error).__name__}: {error}")
            self._compile_set(kind, tuple(vrs))
        except BaseException as error:  # noqa: BLE001
            self.log_error(f"set {kind} failed: {type(error).__name__}: {error}")

    def _compile_get(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are of this kind."""
        compiled = self._compiled_get[kind]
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
        self._recent_get[kind] = (list(key), source, pick)

    def _compile_set(self, kind: str, key: tuple[int, ...]) -> None:
        """One accessor for this tuple of value references, when all are settable of this kind."""
        compiled = self._compiled_set[kind]
        setters = self._setters[kind]
        if key in compiled or len(compiled) >= self.MAX_COMPILED or not all(vr in setters for vr in key):
            return
        stores = {self._stores.get(vr, (None, None))[0] for vr in key}
        if len(stores) == 1 and None not in stores:
            accessor = (attrgetter(stores.pop()), [self._stores[vr][1] for vr in key], CAST[kind])
        else:
            accessor = (_own_setters, [setters[vr] for vr in key], _same)
        compiled[key] = accessor
        self._recent_set[kind] = (list(key), *accessor)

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


def _same(value: Any) -> Any:
    """No cast: the setters cast themselves."""
    return value


def _nothing(_: object) -> tuple:
    """The get accessor's source and pick of no references (an empty batch)."""
    return ()
