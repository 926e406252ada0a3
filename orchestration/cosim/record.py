"""The record of a run: one row per communication point, one float column per variable.

Every producer of a run gives one (the master, each external host, a CSV read back) and
every consumer takes one (metrics, report, figures, sweeps). A column is read by its FMI
name, `record["truth.E.x"]`; `units` holds each column's unit, and the CSV form writes
them into the header as `name [unit]`, which `Record.read_csv` reads back.
"""
from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_HEADER = re.compile(r"^(?P<name>.+?)(?: \[(?P<unit>[^\]]*)\])?$")


@dataclass(eq=False)
class Record(Mapping):
    """Recorded outputs: `data` has one row per communication point and one column per
    name in `columns` (time first); `error` is the message that stopped the run early, if
    any, and `messages` what each FMU logged. As a mapping, it maps each column's name to
    the column."""
    columns: list[str]
    units: dict[str, str]
    data: np.ndarray
    error: str | None = None
    messages: dict[str, list[str]] = field(default_factory=dict)
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._index = {name: i for i, name in enumerate(self.columns)}

    @classmethod
    def from_columns(cls, columns: Mapping[str, np.ndarray], units: Mapping[str, str] | None = None) -> Record:
        """A record of equally long columns (the first is time)."""
        names = list(columns)
        data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]) if names else np.empty((0, 0))
        return cls(names, dict(units or {}), data)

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
        header = ",".join(f"{n} [{self.units[n]}]" if self.units.get(n) else n for n in self.columns)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, self.data, delimiter=",", header=header, comments="", fmt="%.10g")

    @classmethod
    def read_csv(cls, path: Path) -> Record:
        with open(path) as f:
            header = f.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        matches = [_HEADER.match(column) for column in header]
        return cls([m["name"] for m in matches], {m["name"]: m["unit"] or "" for m in matches}, data)
