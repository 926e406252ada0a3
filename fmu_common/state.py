"""The serialized FMU state as data only (format 2; docs/fmu-state.md).

    b"HeartLander FMU state 2\\n"
    header: one line of JSON, {"format", "fmu", "guid", "tree_bytes", "array_bytes", "sha256"}
    payload: tree_bytes of JSON (the object tree), then array_bytes of raw array data

The tree holds only numbers, strings, lists and tagged JSON objects: `$tuple`, `$dict` (a list
of key/value pairs, in order), `$obj` (a class named in the FMU's schema table, with exactly the
attributes its `Schema` lists), `$enum`, `$scalar` (a numpy scalar), `$complex`, `$slice`,
`$rng` (a numpy Generator as its bit generator's `state` dict), `$array` (an index into the
tree's array table: dtype, shape, order; its bytes in the array part, in table order), `$id`
and `$ref` (an object, list, dict or array referenced more than once is written once).

Restoring looks every name up in closed tables written in code (the schemas, the enums, the
dtypes, the bit generators); it creates objects with `object.__new__` and fills their
`__dict__`: it never imports, and never calls anything the data names. Every check fails with
StateError, whose message says why the state is refused.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

FORMAT = 2
PREFIX = b"HeartLander FMU state "
MAGIC = PREFIX + str(FORMAT).encode() + b"\n"
MAX_HEADER = 4096
HEADER_KEYS = {"format": int, "fmu": str, "guid": str, "tree_bytes": int, "array_bytes": int, "sha256": str}
DTYPES = frozenset(np.dtype(t).str for t in ("f8", "f4", "i8", "i4", "i2", "i1", "u8", "u4", "u2", "u1", "?", "c16"))
BIT_GENERATORS = {"PCG64": np.random.PCG64, "PCG64DXSM": np.random.PCG64DXSM, "MT19937": np.random.MT19937,
                  "Philox": np.random.Philox, "SFC64": np.random.SFC64}
_TAGS = ("$tuple", "$list", "$dict", "$obj", "$enum", "$scalar", "$complex", "$slice", "$rng", "$array", "$ref")


class StateError(ValueError):
    """A state that cannot be saved or restored; the message says why."""


@dataclass(frozen=True)
class Schema:
    """What a state saves of one class: the attributes every instance has (`always`) and those
    set later in its life (`later`). Restoring makes the object with object.__new__ and fills
    its __dict__ with exactly these, so no constructor and no setter runs."""
    cls: type
    always: tuple[str, ...]
    later: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.cls.__module__}.{self.cls.__qualname__}"

    def check(self, names: set[str], where: str) -> None:
        missing = set(self.always) - names
        unknown = names - set(self.always) - set(self.later)
        if missing or unknown:
            raise StateError(f"{where}: {self.name} attributes not as its schema says "
                             f"(missing {sorted(missing)}, unknown {sorted(unknown)})")


class Registry:
    """The closed tables of one FMU: its schemas and enums, by type and by name."""

    def __init__(self, schemas: tuple[Schema, ...], enums: tuple[type[Enum], ...] = ()) -> None:
        self.by_type = {s.cls: s for s in schemas}
        self.by_name = {s.name: s for s in schemas}
        self.enums = {f"{e.__module__}.{e.__qualname__}": e for e in enums}
        self.enum_names = {e: name for name, e in self.enums.items()}


# --- writing -----------------------------------------------------------------------------------

class _Writer:
    def __init__(self, registry: Registry, shared: set[int]) -> None:
        self.registry, self.shared = registry, shared
        self.ids: dict[int, int] = {}
        self.arrays: list[dict[str, Any]] = []
        self.blobs: list[bytes] = []

    def node(self, value: Any) -> Any:
        kind = type(value)
        if value is None or kind in (bool, int, str, float):
            return value
        if id(value) in self.ids:
            return {"$ref": self.ids[id(value)]}
        return self._tagged(value, kind)

    def _mark(self, value: Any, tagged: dict[str, Any]) -> dict[str, Any]:
        if id(value) in self.shared:
            tagged["$id"] = self.ids[id(value)] = len(self.ids)
        return tagged

    def _tagged(self, value: Any, kind: type) -> Any:
        if kind is list:
            tagged = self._mark(value, {"$list": None})
            tagged["$list"] = [self.node(v) for v in value]
            return tagged
        if kind is dict:
            tagged = self._mark(value, {"$dict": None})
            tagged["$dict"] = [[self.node(k), self.node(v)] for k, v in value.items()]
            return tagged
        if kind is np.ndarray:
            return self._mark(value, {"$array": self._array(value)})
        if kind in self.registry.by_type:
            schema = self.registry.by_type[kind]
            attributes = vars(value)
            schema.check(set(attributes), "saving")
            tagged = self._mark(value, {"$obj": schema.name, "attrs": None})
            tagged["attrs"] = {name: self.node(v) for name, v in attributes.items()}
            return tagged
        if kind is tuple:
            return {"$tuple": [self.node(v) for v in value]}
        if kind in self.registry.enum_names:
            return {"$enum": self.registry.enum_names[kind], "value": value.value}
        if isinstance(value, np.generic) and value.dtype.str in DTYPES:
            return {"$scalar": value.dtype.str, "value": self.node(value.item())}
        if kind is complex:
            return {"$complex": [value.real, value.imag]}
        if kind is slice:
            return {"$slice": [self.node(value.start), self.node(value.stop), self.node(value.step)]}
        if kind is np.random.Generator and type(value.bit_generator).__name__ in BIT_GENERATORS:
            return {"$rng": type(value.bit_generator).__name__, "state": self.node(value.bit_generator.state)}
        raise StateError(f"saving: a {kind.__module__}.{kind.__qualname__} has no schema")

    def _array(self, array: np.ndarray) -> int:
        if array.dtype.str not in DTYPES:
            raise StateError(f"saving: arrays of dtype {array.dtype} are not saved")
        order = "F" if array.flags.f_contiguous and not array.flags.c_contiguous else "C"
        self.blobs.append(array.tobytes(order=order))
        self.arrays.append({"dtype": array.dtype.str, "shape": list(array.shape), "order": order})
        return len(self.arrays) - 1


def _shared(root: Any, registry: Registry) -> set[int]:
    """ids of the lists, dicts, arrays and schema objects reachable more than once from root."""
    seen: set[int] = set()
    shared: set[int] = set()
    stack = [root]
    while stack:
        value = stack.pop()
        kind = type(value)
        if kind in (list, dict, np.ndarray) or kind in registry.by_type:
            if id(value) in seen:
                shared.add(id(value))
                continue
            seen.add(id(value))
        if kind in (list, tuple):
            stack.extend(value)
        elif kind is dict:
            stack.extend(value.keys())
            stack.extend(value.values())
        elif kind in registry.by_type:
            stack.extend(vars(value).values())
    return shared


def encode(fmu: str, guid: str, attributes: dict[str, Any], registry: Registry) -> bytes:
    """The serialized state of a slave's saved attributes (StateError if one has no schema)."""
    writer = _Writer(registry, _shared(attributes, registry))
    tree = {"attributes": {name: writer.node(value) for name, value in attributes.items()},
            "arrays": writer.arrays}
    tree_bytes = json.dumps(tree, separators=(",", ":"), allow_nan=True).encode()
    array_bytes = b"".join(writer.blobs)
    payload = tree_bytes + array_bytes
    header = {"format": FORMAT, "fmu": fmu, "guid": guid, "tree_bytes": len(tree_bytes),
              "array_bytes": len(array_bytes), "sha256": hashlib.sha256(payload).hexdigest()}
    return MAGIC + json.dumps(header, separators=(",", ":")).encode() + b"\n" + payload


# --- reading -----------------------------------------------------------------------------------

def read_header(data: bytes, fmu: str, guid: str) -> tuple[dict[str, Any], bytes]:
    """(header, payload) of a state for this FMU; StateError saying why it is not one."""
    if not data.startswith(PREFIX):
        raise StateError("not a HeartLander FMU state (no header)")
    version, _, rest = data[len(PREFIX):].partition(b"\n")
    if version != str(FORMAT).encode():
        raise StateError(f"a state of format {version[:16].decode(errors='replace')!r}; this FMU reads format {FORMAT}")
    line, newline, payload = rest[:MAX_HEADER + 1].partition(b"\n")
    if not newline:
        raise StateError("truncated or damaged header")
    try:
        header = json.loads(line)
    except ValueError:
        raise StateError("damaged header") from None
    if not isinstance(header, dict) or set(header) != set(HEADER_KEYS) or \
            any(type(header[k]) is not t for k, t in HEADER_KEYS.items()) or header["format"] != FORMAT:
        raise StateError("damaged header")
    if header["fmu"] != fmu:
        raise StateError(f"a state of {header['fmu'][:64]!r}, not of {fmu}")
    if guid and header["guid"] and header["guid"] != guid:
        raise StateError(f"a state of another build of {fmu} (guid {header['guid'][:64]}, this FMU's is {guid})")
    payload = rest[len(line) + 1:]
    expected = header["tree_bytes"] + header["array_bytes"]
    if min(header["tree_bytes"], header["array_bytes"]) < 0 or len(payload) != expected:
        raise StateError(f"truncated or padded: {len(payload)} payload bytes, the header announces {expected}")
    if hashlib.sha256(payload).hexdigest() != header["sha256"]:
        raise StateError("damaged: the payload does not match its SHA-256 checksum")
    return header, payload


class _Reader:
    def __init__(self, registry: Registry, table: Any, blob: bytes) -> None:
        self.registry = registry
        self.objects: list[Any] = []
        self.arrays = self._arrays(table, blob)

    @staticmethod
    def _arrays(table: Any, blob: bytes) -> list[np.ndarray]:
        if type(table) is not list:
            raise StateError("malformed: no array table")
        arrays, offset = [], 0
        for entry in table:
            if type(entry) is not dict or set(entry) != {"dtype", "shape", "order"} or entry["dtype"] not in DTYPES \
                    or entry["order"] not in ("C", "F") or type(entry["shape"]) is not list or len(entry["shape"]) > 32 \
                    or any(type(n) is not int or n < 0 for n in entry["shape"]):
                raise StateError("malformed: a bad array table entry")
            dtype = np.dtype(entry["dtype"])
            size = math.prod(entry["shape"]) * dtype.itemsize
            if offset + size > len(blob):
                raise StateError("malformed: the array table exceeds the array data")
            flat = np.frombuffer(blob, dtype=dtype, count=size // dtype.itemsize, offset=offset)
            arrays.append(flat.reshape(entry["shape"], order=entry["order"]).copy(order=entry["order"]))
            offset += size
        if offset != len(blob):
            raise StateError("malformed: array data not covered by the array table")
        return arrays

    def node(self, value: Any) -> Any:
        kind = type(value)
        if value is None or kind in (bool, int, str, float):
            return value
        if kind is not dict:
            raise StateError(f"malformed: an untagged {kind.__name__}")
        tags = [t for t in _TAGS if t in value]
        if len(tags) != 1:
            raise StateError("malformed: a node without exactly one tag")
        return getattr(self, "_" + tags[0][1:])(value)

    def _keys(self, value: dict, *keys: str) -> None:
        allowed = set(keys) | {"$id"}
        if not set(value) <= allowed or not set(keys) <= set(value):
            raise StateError(f"malformed: {keys[0]} node with keys {sorted(value)[:8]}")

    def _register(self, value: dict, made: Any) -> None:
        if "$id" in value:
            if value["$id"] != len(self.objects):
                raise StateError("malformed: ids out of order")
            self.objects.append(made)

    def _list(self, value: dict) -> list:
        self._keys(value, "$list")
        items = self._typed(value["$list"], list)
        made: list = []
        self._register(value, made)
        made.extend(self.node(v) for v in items)
        return made

    def _dict(self, value: dict) -> dict:
        self._keys(value, "$dict")
        made: dict = {}
        self._register(value, made)
        for pair in self._typed(value["$dict"], list):
            if type(pair) is not list or len(pair) != 2:
                raise StateError("malformed: a dict entry is not a pair")
            key = self.node(pair[0])
            if type(key) not in (str, int, float, bool, tuple) and not isinstance(key, Enum) and key is not None:
                raise StateError("malformed: an unhashable dict key")
            made[key] = self.node(pair[1])
        return made

    def _array(self, value: dict) -> np.ndarray:
        self._keys(value, "$array")
        index = value["$array"]
        if type(index) is not int or not 0 <= index < len(self.arrays):
            raise StateError("malformed: a bad array index")
        made = self.arrays[index]
        self._register(value, made)
        return made

    def _obj(self, value: dict) -> Any:
        self._keys(value, "$obj", "attrs")
        schema = self.registry.by_name.get(value["$obj"]) if type(value["$obj"]) is str else None
        if schema is None:
            raise StateError(f"malformed: no schema named {str(value['$obj'])[:80]!r}")
        attributes = self._typed(value["attrs"], dict)
        schema.check(set(attributes), "restoring")
        made = object.__new__(schema.cls)
        self._register(value, made)
        vars(made).update({name: self.node(v) for name, v in attributes.items()})
        return made

    def _ref(self, value: dict) -> Any:
        if set(value) != {"$ref"} or type(value["$ref"]) is not int or not 0 <= value["$ref"] < len(self.objects):
            raise StateError("malformed: a bad reference")
        return self.objects[value["$ref"]]

    def _tuple(self, value: dict) -> tuple:
        self._keys(value, "$tuple")
        return tuple(self.node(v) for v in self._typed(value["$tuple"], list))

    def _enum(self, value: dict) -> Enum:
        self._keys(value, "$enum", "value")
        enum = self.registry.enums.get(value["$enum"]) if type(value["$enum"]) is str else None
        if enum is None or type(value["value"]) not in (int, str):
            raise StateError("malformed: an unknown enum")
        return enum(value["value"])

    def _scalar(self, value: dict) -> np.generic:
        self._keys(value, "$scalar", "value")
        item = self.node(value["value"]) if type(value["value"]) is dict else value["value"]
        if value["$scalar"] not in DTYPES or type(item) not in (bool, int, float, complex):
            raise StateError("malformed: a bad numpy scalar")
        return np.dtype(value["$scalar"]).type(item)

    def _complex(self, value: dict) -> complex:
        self._keys(value, "$complex")
        parts = self._typed(value["$complex"], list)
        if len(parts) != 2 or any(type(p) not in (int, float) for p in parts):
            raise StateError("malformed: a bad complex number")
        return complex(parts[0], parts[1])

    def _slice(self, value: dict) -> slice:
        self._keys(value, "$slice")
        parts = self._typed(value["$slice"], list)
        if len(parts) != 3 or any(p is not None and type(p) is not int for p in parts):
            raise StateError("malformed: a bad slice")
        return slice(*parts)

    def _rng(self, value: dict) -> np.random.Generator:
        self._keys(value, "$rng", "state")
        maker = BIT_GENERATORS.get(value["$rng"]) if type(value["$rng"]) is str else None
        if maker is None:
            raise StateError("malformed: an unknown bit generator")
        bit_generator = maker()
        bit_generator.state = self.node(value["state"])  # numpy checks its keys and types
        return np.random.Generator(bit_generator)

    @staticmethod
    def _typed(value: Any, kind: type) -> Any:
        if type(value) is not kind:
            raise StateError(f"malformed: expected a {kind.__name__}")
        return value


def decode(data: bytes, fmu: str, guid: str, names: tuple[str, ...], registry: Registry) -> dict[str, Any]:
    """The saved attributes in a serialized state of this FMU; StateError saying why not."""
    header, payload = read_header(data, fmu, guid)
    try:
        tree = json.loads(payload[:header["tree_bytes"]])
    except (ValueError, RecursionError):
        raise StateError("malformed: the tree is not JSON") from None
    if type(tree) is not dict or set(tree) != {"attributes", "arrays"} or type(tree["attributes"]) is not dict:
        raise StateError("malformed: no attributes")
    if set(tree["attributes"]) != set(names):
        raise StateError(f"malformed: saved attributes {sorted(tree['attributes'])[:16]}, expected {sorted(names)}")
    try:
        reader = _Reader(registry, tree["arrays"], payload[header["tree_bytes"]:])
        return {name: reader.node(tree["attributes"][name]) for name in names}
    except StateError:
        raise
    except RecursionError:
        raise StateError("malformed: nested too deeply") from None
    except (TypeError, ValueError, KeyError, OverflowError, MemoryError) as error:
        raise StateError(f"malformed: {type(error).__name__}: {error}") from None
