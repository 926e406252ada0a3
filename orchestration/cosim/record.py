"""The record of a run: one row per communication point, one float column per variable.

Every producer of a run gives one (the master, each external host, a CSV read back) and
every consumer takes one (metrics, report, figures, sweeps). A column is read by its FMI
name, `record["truth.E.x"]`; `units` holds each column's unit, and `enumerations` the
items of each Enumeration column (`truth.gait_phase`, `status`), by name, as the FMU's
model description declares them, so that a reader finds an item by its name, not its number.

The CSV form keeps both in the header, one cell per column, which `Record.read_csv` reads
back: `name [unit]`, and `name {IDLE=0 RELEASE_FRONT=1 ...}` for an Enumeration. The file
stays a plain CSV (one header line, numbers below) for any other tool.
"""
from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_HEADER = re.compile(r"^(?P<name>.+?)(?: \[(?P<unit>[^\]]*)\])?(?: \{(?P<items>[^}]*)\})?$")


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
            raise KeyError(f"no column '{name}' in the record") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __len__(self) -> int:
        return len(self.columns)

    @property
    def time(self) -> np.ndarray:
        return self["time"]

    def write_csv(self, path: Path) -> None:
        header = ",".join(self._header(n) for n in self.columns)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, self.data, delimiter=",", header=header, comments="", fmt="%.10g")

    def _header(self, name: str) -> str:
        unit = f" [{self.units[name]}]" if self.units.get(name) else ""
        items = self.enumerations.get(name)
        return name + unit + (" {" + " ".join(f"{k}={v}" for k, v in items.items()) + "}" if items else "")

    @classmethod
    def read_csv(cls, path: Path) -> Record:
        """A record from `write_csv`'s file (one without items reads with `enumerations` empty)."""
        with open(path) as f:
            header = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        matches = [_HEADER.match(column) for column in header]
        enumerations = {m["name"]: _items(m["items"]) for m in matches if m["items"]}
        return cls([m["name"] for m in matches], {m["name"]: m["unit"] or "" for m in matches}, data,
                   enumerations=enumerations)


def _items(text: str) -> dict[str, int]:
    """{name: value} of a header's "IDLE=0 RELEASE_FRONT=1 ..."."""
    return {name: int(value) for name, value in (item.split("=") for item in text.split())}
