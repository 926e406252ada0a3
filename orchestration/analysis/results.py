"""Run files: the record's CSV (`Record.write_csv`) and one JSON summary per run."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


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
