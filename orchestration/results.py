"""Run files: one CSV of every recorded output (columns `name [unit]`) and one JSON summary per run."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .master import Result

_HEADER = re.compile(r"^(?P<name>.+?)(?: \[(?P<unit>[^\]]*)\])?$")


class Table(dict):
    """Recorded columns by name (numpy arrays), with `units` and `time`."""
    units: dict[str, str]

    @property
    def time(self) -> np.ndarray:
        return self["time"]


def write_csv(result: Result, path: Path) -> None:
    header = ",".join(f"{name} [{result.units.get(name, '')}]" if result.units.get(name) else name
                      for name in result.columns)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, result.data, delimiter=",", header=header, comments="", fmt="%.10g")


def read_csv(path: Path) -> Table:
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    table = Table()
    table.units = {}
    for i, column in enumerate(header):
        match = _HEADER.match(column)
        table[match["name"]] = data[:, i]
        table.units[match["name"]] = match["unit"] or ""
    return table


def as_table(result: Result) -> Table:
    table = Table({name: result.data[:, i] for i, name in enumerate(result.columns)})
    table.units = dict(result.units)
    return table


def write_summary(summary: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(summary, indent=2, default=_plain) + "\n")


def read_summary(path: Path) -> dict:
    return json.loads(path.read_text())


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
