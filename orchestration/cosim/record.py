"""The record of a run: one row per communication point, one float column per variable.

Every producer of a run gives one (the master, each external host, a CSV read back) and
every consumer takes one (metrics, report, figures, sweeps). A column is read by its FMI
name, `record["truth.E.x"]`; `units` holds each column's unit, and `enumerations` the
items of each Enumeration column (`truth.gait_phase`, `status`), by name, as the FMU's
model description declares them, so that a reader finds an item by its name, not its number.

The CSV form is the FMI hosts' own (fmpy's and fmusim's input and output files): a header of
the variable names alone, `time` first, then one row per point, every value written so that
it reads back to the same double (integers, Booleans and Enumerations as integers: `1`, not
`1.0`, which fmusim refuses for a Boolean). Units and items go beside it, in the JSON file of
the same stem (`stepping.csv`, `stepping.json`) under "units" and "enumerations": a run's
summary holds them, and `write_csv` writes them there for a record of its own. `read_csv`
reads both, and a CSV without that JSON with empty units.
"""
from __future__ import annotations

import io
import json
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..limits import open_bounded, read_bounded


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file."""


class MissingColumn(KeyError):
    """A column the record lacks; the message names the record's file, if it was read from one."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(eq=False)
class Record(Mapping):
    """Recorded outputs: `data` has one row per communication point and one column per
    name in `columns` (time first); `error` is the message that stopped the run early, if
    any, `messages` what each FMU logged, and `enumerations` the {item name: value} of each
    Enumeration column. As a mapping, it maps each column's name to the column."""
    columns: list[str]
    units: dict[str, str]
    data: np.ndarray
    error: str | None = None
    messages: dict[str, list[str]] = field(default_factory=dict)
    enumerations: dict[str, dict[str, int]] = field(default_factory=dict)
    source: Path | None = None  # the CSV it was read from
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._index = {name: i for i, name in enumerate(self.columns)}

    @classmethod
    def from_columns(cls, columns: Mapping[str, np.ndarray], units: Mapping[str, str] | None = None,
                     enumerations: Mapping[str, Mapping[str, int]] | None = None) -> Record:
        """A record of equally long columns (the first is time)."""
        names = list(columns)
        data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]) if names else np.empty((0, 0))
        return cls(names, dict(units or {}), data,
                   enumerations={n: dict(items) for n, items in (enumerations or {}).items() if n in columns})

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            where = self.source if self.source is not None else "the record"
            raise MissingColumn(f"no column '{name}' in {where}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __len__(self) -> int:
        return len(self.columns)

    @property
    def time(self) -> np.ndarray:
        return self["time"]

    def select(self, names: list[str]) -> Record:
        """A record of `time` and those of `names` it has, in that order, with their units and items."""
        kept = ["time"] + [n for n in names if n in self._index and n != "time"]
        return Record(kept, {n: self.units.get(n, "") for n in kept}, self.data[:, [self._index[n] for n in kept]],
                      self.error, self.messages, {n: i for n, i in self.enumerations.items() if n in kept})

    def sidecar(self) -> dict[str, dict]:
        """What the CSV header leaves out: {"units": {column: unit}, "enumerations": {column: {item: value}}}."""
        return {"units": {n: self.units.get(n, "") for n in self.columns},
                "enumerations": {n: dict(items) for n, items in self.enumerations.items()}}

    def write_csv(self, path: Path, sidecar: bool = True) -> None:
        """The CSV (names alone in the header) and, with `sidecar`, its units and items in `sidecar_path(path)`."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w") as f:
            f.write(",".join(self.columns) + "\n")
            for row in self.data.tolist():
                f.write((",".join(map(repr, row)) + ",").replace(".0,", ",")[:-1] + "\n")
        if sidecar:
            sidecar_path(path).write_text(json.dumps(self.sidecar(), indent=1) + "\n")

    @classmethod
    def read_csv(cls, path: Path) -> Record:
        """A record from a CSV in the hosts' convention (fmpy's quoted names too), with the units
        and items of the JSON beside it where there is one; RecordError naming the file if the
        file or that JSON is malformed. Files are size-checked first (orchestration.limits)."""
        path = Path(path)
        with open_bounded(path, "csv") as raw, io.TextIOWrapper(raw, encoding="utf-8") as lines:
            try:
                header = lines.readline()
                columns = [name.strip().strip('"') for name in header.strip().split(",")]
                if not header.strip() or columns[0] != "time" or len(set(columns)) != len(columns) or "" in columns:
                    raise RecordError(f"{path}: the first line must name the columns, 'time' first, each once")
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # "input contained no data": no rows yet
                    data = np.loadtxt(map(_booleans_as_numbers, lines), delimiter=",", ndmin=2)
            except RecordError:
                raise
            except ValueError as error:  # a value that is no number, a row too short, bytes that are no text
                detail = str(error).strip().splitlines()[0].split("; use `usecols`")[0]  # numpy's advice
                raise RecordError(f"{path}: {detail}") from None
        if data.size == 0:
            data = np.empty((0, len(columns)))
        if data.shape[1] != len(columns):
            raise RecordError(f"{path}: {data.shape[1]} values a row under {len(columns)} column names")
        units, enumerations = _read_sidecar(sidecar_path(path), columns, path)
        return cls(columns, units, data, enumerations=enumerations, source=path)


def _booleans_as_numbers(line: str) -> str:
    """fmpy writes a Boolean as True/False (fmusim as 1/0)."""
    return line.replace("True", "1").replace("False", "0") if "e" in line else line


def sidecar_path(csv: Path) -> Path:
    """The JSON beside a record's CSV that holds its units and items (a run's summary)."""
    return Path(csv).with_suffix(".json")


def _read_sidecar(path: Path, columns: list[str], csv: Path) -> tuple[dict[str, str], dict[str, dict[str, int]]]:
    """The units (every column, "" where none) and items the JSON gives the CSV's columns."""
    units = {name: "" for name in columns}
    if not path.exists():
        return units, {}
    try:
        document = json.loads(read_bounded(path, "json"))
    except ValueError as error:
        raise RecordError(f"{path}: not valid JSON: {error}") from None
    if not isinstance(document, dict):
        raise RecordError(f"{path}: expected a JSON object, got {type(document).__name__}")
    given, items = document.get("units", {}), document.get("enumerations", {})
    if not (isinstance(given, dict) and all(isinstance(v, str) for v in given.values())):
        raise RecordError(f"{path}: 'units' must map column names to unit strings")
    if not (isinstance(items, dict) and all(isinstance(v, dict) and all(
            isinstance(k, str) and isinstance(i, int) and not isinstance(i, bool) for k, i in v.items())
            for v in items.values())):
        raise RecordError(f"{path}: 'enumerations' must map column names to {{item: integer}}")
    missing = [name for name in given if name not in units]
    if missing:
        raise RecordError(f"{csv}: no column '{missing[0]}' (listed in {path.name}): "
                          f"{len(missing)} of its {len(given)} columns are missing")
    units.update(given)
    return units, {name: dict(v) for name, v in items.items() if name in units}
