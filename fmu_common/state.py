"""The FMU state as data: a versioned schema of named fields, and its byte format (format 3).

A state is a flat dict of values by public dotted name ("plant.respiration.fraction",
"parameter.seed"). Its schema, `StateSchema`, lists each `Field`: its kind, shape, dtype,
finiteness and bounds; `check` refuses a value that is not as its field says, naming the
field. The cores write and read their own fields (`state_schema`, `state`, `load_state`);
fmu_common.fmu_state adds the slave's (parameters, inputs, outputs, life cycle).

Serialized (docs/fmu-state.md):

    b"HeartLander FMU state 3\\n"
    header: one line of JSON {"format", "fmu", "guid", "schema", "version", "body_bytes", "array_bytes", "sha256"}
    body:   body_bytes of JSON {"values": {name: number, string, bool, null or object}, "arrays": [[name, dtype, shape], ...]}
    arrays: array_bytes of the arrays' raw little-endian data, in the order of "arrays"

Reading parses JSON and copies bytes into numpy arrays of a few plain dtypes: it never imports,
never calls anything the data names, and never builds an object other than numbers, strings,
lists, dicts and arrays. Every failure is a StateError, whose message says why.
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

FORMAT = 3
PREFIX = b"HeartLander FMU state "
MAGIC = PREFIX + str(FORMAT).encode() + b"\n"
MAX_HEADER = 4096  # bytes of the header line
MAX_STATE = 1 << 26  # bytes of a whole state (64 MiB): a larger one is refused before it is parsed
MAX_TEXT = 4096  # characters of a "str" field
HEADER_KEYS = {"format": int, "fmu": str, "guid": str, "schema": str, "version": int, "body_bytes": int,
               "array_bytes": int, "sha256": str}
KINDS = ("array", "float", "int", "bool", "str", "rng")
DTYPES = {"f8": "<f8", "i8": "<i8", "?": "|b1"}  # the dtypes a state's arrays have
# numpy's PCG64 bit-generator state: the only generator the cores use (numpy.random.default_rng)
PCG64_KEYS = {"bit_generator", "state", "has_uint32", "uinteger"}


class StateError(ValueError):
    """A state that cannot be saved or restored; the message says why (naming the field)."""


@dataclass(frozen=True)
class Field:
    """One named value of a state.

    kind: "array" (a numpy array of `dtype` and `shape`, a dimension None of any length),
    "float", "int", "bool", "str" (at most MAX_TEXT characters) or "rng" (a numpy Generator's
    `bit_generator.state`, a PCG64's). `finite`: no NaN or inf (floats and float arrays);
    `low`, `high`: inclusive bounds (elementwise for an array; a NaN is outside any bound);
    `choices`: the values an int or str may take; `optional`: None is a value too.
    """
    name: str
    kind: str
    shape: tuple[int | None, ...] = ()
    dtype: str = "f8"
    finite: bool = True
    low: float | None = None
    high: float | None = None
    optional: bool = False
    choices: tuple = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS or self.dtype not in DTYPES:
            raise ValueError(f"field {self.name!r}: kind {self.kind!r}, dtype {self.dtype!r} not known")

    def problem(self, value: Any) -> str:
        """Why `value` is not a value of this field ('' if it is)."""
        if value is None:
            return "" if self.optional else "missing (None)"
        return getattr(self, "_" + self.kind)(value)

    def _array(self, value: Any) -> str:
        if type(value) is not np.ndarray or value.dtype != np.dtype(DTYPES[self.dtype]):
            return f"must be an array of dtype {self.dtype}, got {_kind_of(value)}"
        if value.ndim != len(self.shape) or any(n is not None and n != m for n, m in zip(self.shape, value.shape)):
            return f"must have shape {_shape_text(self.shape)}, got {value.shape}"
        if self.dtype == "?" or value.size == 0:
            return ""
        if self.finite and not np.isfinite(value).all():
            return "must be finite (holds NaN or inf)"
        return self._bounds(value.min(), value.max()) if self.dtype == "i8" else self._bounds_array(value)

    def _bounds_array(self, value: np.ndarray) -> str:
        if self.low is not None and not (value >= self.low).all():
            return f"must be >= {self.low!r}, holds {value.min()!r}"
        if self.high is not None and not (value <= self.high).all():
            return f"must be <= {self.high!r}, holds {value.max()!r}"
        return ""

    def _float(self, value: Any) -> str:
        if not isinstance(value, float):
            return f"must be a float, got {_kind_of(value)}"
        if self.finite and not math.isfinite(value):
            return f"must be finite, got {value!r}"
        return self._bounds(value, value)

    def _int(self, value: Any) -> str:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            return f"must be an int, got {_kind_of(value)}"
        if self.choices and value not in self.choices:
            return f"must be one of {list(self.choices)[:16]}, got {value!r}"
        return self._bounds(value, value)

    def _bounds(self, least: Any, most: Any) -> str:
        if self.low is not None and not least >= self.low:
            return f"must be >= {self.low!r}, got {least!r}"
        if self.high is not None and not most <= self.high:
            return f"must be <= {self.high!r}, got {most!r}"
        return ""

    @staticmethod
    def _bool(value: Any) -> str:
        return "" if isinstance(value, (bool, np.bool_)) else f"must be a bool, got {_kind_of(value)}"

    def _str(self, value: Any) -> str:
        if type(value) is not str or len(value) > MAX_TEXT:
            return f"must be a str of at most {MAX_TEXT} characters, got {_kind_of(value)}"
        if self.choices and value not in self.choices:
            return f"must be one of {list(self.choices)[:16]}, got {value[:80]!r}"
        return ""

    @staticmethod
    def _rng(value: Any) -> str:
        """A PCG64 state as numpy writes it, read as data: its keys and integer ranges."""
        if type(value) is not dict or set(value) != PCG64_KEYS or value["bit_generator"] != "PCG64":
            return "must be a PCG64 bit-generator state {bit_generator, state, has_uint32, uinteger}"
        inner = value["state"]
        if type(inner) is not dict or set(inner) != {"state", "inc"} \
                or not all(type(inner[k]) is int and 0 <= inner[k] < 1 << 128 for k in ("state", "inc")):
            return "must hold 'state' and 'inc', each an int in [0, 2**128)"
        if value["has_uint32"] not in (0, 1) or type(value["has_uint32"]) is not int \
                or type(value["uinteger"]) is not int or not 0 <= value["uinteger"] < 1 << 32:
            return "must hold has_uint32 in {0, 1} and uinteger in [0, 2**32)"
        return ""


@dataclass(frozen=True)
class StateSchema:
    """The fields of one kind of state (a core's, or a whole FMU's), under a name and a version
    that the serialized state's header carries."""
    name: str
    version: int
    fields: tuple[Field, ...]

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"schema {self.name}: field names repeat")

    def check(self, values: Any) -> None:
        """None if `values` holds exactly these fields, each as its field says; else StateError
        naming the first field that is not."""
        if type(values) is not dict:
            raise StateError(f"{self.name}: the values are not a dict")
        names = {f.name for f in self.fields}
        missing, unknown = sorted(names - set(values)), sorted(set(values) - names, key=str)
        if missing or unknown:
            raise StateError(f"{self.name}: fields not as the schema says (missing {missing[:8]}, "
                             f"unknown {[str(n)[:80] for n in unknown[:8]]})")
        for f in self.fields:
            problem = f.problem(values[f.name])
            if problem:
                raise StateError(f"field '{f.name}': {problem}")

    def prefixed(self, prefix: str) -> StateSchema:
        """The same fields named `prefix` + name."""
        return StateSchema(self.name, self.version, prefixed(prefix, self.fields))


def prefixed(prefix: str, fields: Iterable[Field]) -> tuple[Field, ...]:
    """Fields renamed `prefix` + name (a part's fields under its owner's name)."""
    return tuple(Field(prefix + f.name, f.kind, f.shape, f.dtype, f.finite, f.low, f.high, f.optional, f.choices)
                 for f in fields)


def nested(prefix: str, values: dict[str, Any]) -> dict[str, Any]:
    """A part's values named `prefix` + name."""
    return {prefix + name: value for name, value in values.items()}


def part(prefix: str, values: dict[str, Any]) -> dict[str, Any]:
    """The values whose names start with `prefix`, without it."""
    n = len(prefix)
    return {name[n:]: value for name, value in values.items() if name.startswith(prefix)}


def rng_state(generator: np.random.Generator) -> dict[str, Any]:
    """A copy of a Generator's bit-generator state (the "rng" kind)."""
    return copy_rng(generator.bit_generator.state)


def copy_rng(state: dict[str, Any]) -> dict[str, Any]:
    return {**state, "state": dict(state["state"])}


def _kind_of(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of dtype {value.dtype} and shape {value.shape}"
    return f"a {type(value).__name__}"


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("any" if n is None else str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"


# --- writing -----------------------------------------------------------------------------------

def encode(schema: StateSchema, values: dict[str, Any], fmu: str, guid: str) -> bytes:
    """The serialized state: the header names the FMU, its build (guid) and the schema's name
    and version; the values are written as they are (checking them is the reader's job): arrays
    of the dtypes in DTYPES as raw bytes, everything else as JSON. StateError for a value that
    has no such form."""
    plain: dict[str, Any] = {}
    table: list[list[Any]] = []
    blobs: list[bytes] = []
    for name, value in values.items():
        if type(name) is not str:
            raise StateError(f"saving: a field name {name!r} is not a str")
        if isinstance(value, np.ndarray):
            code = next((c for c, d in DTYPES.items() if value.dtype == np.dtype(d)), None)
            if code is None:
                raise StateError(f"saving: field '{name}' is an array of dtype {value.dtype}")
            table.append([name, code, list(value.shape)])
            blobs.append(np.ascontiguousarray(value, dtype=DTYPES[code]).tobytes())
        else:
            plain[name] = _json_value(value, name)
    body = json.dumps({"values": plain, "arrays": table}, separators=(",", ":"), allow_nan=True).encode()
    data = b"".join(blobs)
    header = {"format": FORMAT, "fmu": fmu, "guid": guid, "schema": schema.name, "version": schema.version,
              "body_bytes": len(body), "array_bytes": len(data), "sha256": hashlib.sha256(body + data).hexdigest()}
    return MAGIC + json.dumps(header, separators=(",", ":")).encode() + b"\n" + body + data


def _json_value(value: Any, name: str) -> Any:
    if value is None or type(value) in (bool, int, float, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if type(value) is dict:
        return {str(k): _json_value(v, name) for k, v in value.items()}
    if type(value) in (list, tuple):
        return [_json_value(v, name) for v in value]
    raise StateError(f"saving: field '{name}' holds a {type(value).__name__}")


# --- reading -----------------------------------------------------------------------------------

class Decoded(NamedTuple):
    """What a serialized state holds: its schema's name and version, and its values."""
    schema: str
    version: int
    values: dict[str, Any]


def read(data: bytes, fmu: str, guid: str) -> Decoded:
    """The values of a serialized state of this FMU, as data: JSON values and arrays, not yet
    checked against a schema. StateError saying why it is not one."""
    if len(data) > MAX_STATE:
        raise StateError(f"too large: {len(data)} bytes (at most {MAX_STATE})")
    header, body, arrays = _split(data, fmu, guid)
    try:
        tree = json.loads(body)
    except (ValueError, RecursionError):
        raise StateError("malformed: the body is not JSON") from None
    if type(tree) is not dict or set(tree) != {"values", "arrays"} or type(tree["values"]) is not dict \
            or type(tree["arrays"]) is not list:
        raise StateError("malformed: the body is not {values, arrays}")
    values = dict(tree["values"])
    offset = 0
    for entry in tree["arrays"]:
        name, array, offset = _array(entry, arrays, offset)
        if name in values:
            raise StateError(f"malformed: field '{name[:80]}' given twice")
        values[name] = array
    if offset != len(arrays):
        raise StateError("malformed: array data not covered by the array table")
    return Decoded(header["schema"], header["version"], values)


def decode(data: bytes, schema: StateSchema, fmu: str, guid: str) -> dict[str, Any]:
    """The values of a serialized state of this FMU and schema, checked; StateError saying why not."""
    decoded = read(data, fmu, guid)
    check_version(decoded, schema)
    schema.check(decoded.values)
    return decoded.values


def check_version(decoded: Decoded, schema: StateSchema) -> None:
    if (decoded.schema, decoded.version) != (schema.name, schema.version):
        raise StateError(f"a state of schema {decoded.schema[:64]!r} version {decoded.version}; this FMU reads "
                         f"{schema.name!r} version {schema.version}")


def _split(data: bytes, fmu: str, guid: str) -> tuple[dict[str, Any], bytes, bytes]:
    """(header, body, array bytes) of a state of this FMU, its checksum verified."""
    if not data.startswith(PREFIX):
        raise StateError("not a HeartLander FMU state (no header)")
    version, _, rest = data[len(PREFIX):len(PREFIX) + MAX_HEADER].partition(b"\n")
    if version != str(FORMAT).encode():
        if version in (b"1", b"2"):
            raise StateError(f"a state of format {version.decode()}, written by an older build; "
                             f"this FMU reads format {FORMAT}")
        raise StateError(f"a state of format {version[:16].decode(errors='replace')!r}; this FMU reads format {FORMAT}")
    start = len(MAGIC)
    line, newline, _ = data[start:start + MAX_HEADER + 1].partition(b"\n")
    if not newline:
        raise StateError("truncated or damaged header")
    try:
        header = json.loads(line)
    except ValueError:
        raise StateError("damaged header") from None
    if type(header) is not dict or set(header) != set(HEADER_KEYS) or \
            any(type(header[k]) is not t for k, t in HEADER_KEYS.items()) or header["format"] != FORMAT:
        raise StateError("damaged header")
    if header["fmu"] != fmu:
        raise StateError(f"a state of {header['fmu'][:64]!r}, not of {fmu}")
    if guid and header["guid"] and header["guid"] != guid:
        raise StateError(f"a state of another build of {fmu} (guid {header['guid'][:64]}, this FMU's is {guid})")
    payload = data[start + len(line) + 1:]
    body_bytes, array_bytes = header["body_bytes"], header["array_bytes"]
    if min(body_bytes, array_bytes) < 0 or len(payload) != body_bytes + array_bytes:
        raise StateError(f"truncated or padded: {len(payload)} payload bytes, the header announces "
                         f"{body_bytes + array_bytes}")
    if hashlib.sha256(payload).hexdigest() != header["sha256"]:
        raise StateError("damaged: the payload does not match its SHA-256 checksum")
    return header, payload[:body_bytes], payload[body_bytes:]


def _array(entry: Any, data: bytes, offset: int) -> tuple[str, np.ndarray, int]:
    """One array table entry [name, dtype, shape] and its bytes from `offset`; the next offset."""
    if type(entry) is not list or len(entry) != 3 or type(entry[0]) is not str or entry[1] not in DTYPES \
            or type(entry[2]) is not list or len(entry[2]) > 8 \
            or any(type(n) is not int or not 0 <= n <= MAX_STATE for n in entry[2]):
        raise StateError("malformed: a bad array table entry")
    name, code, shape = entry
    dtype = np.dtype(DTYPES[code])
    size = math.prod(shape) * dtype.itemsize
    if offset + size > len(data):
        raise StateError(f"malformed: array '{name[:80]}' exceeds the array data")
    array = np.frombuffer(data, dtype=dtype, count=size // dtype.itemsize, offset=offset).reshape(shape).copy()
    return name, array, offset + size
