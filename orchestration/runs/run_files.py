"""A folder of run files checked before a report reads them: every `<name>.json` a run
summary of the types `runner.run_scenario` writes, every `<name>.csv` a bounded regular file
whose header holds the columns its summary lists. Each problem is a RunFileError whose one
line names the file, so that `heartlander report` answers a malformed folder in one line.
"""
from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path

from ..analysis.evaluate import WINDOW_NAMES
from ..limits import LimitError, open_bounded, read_bounded


class RunFileError(ValueError):
    """A run file that is not what a run writes; the message names it."""


def _number(value: object) -> bool:
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))


def _string(value: object) -> bool:
    return value is None or isinstance(value, str)


def _mapping(values: Callable[[object], bool]) -> Callable[[object], bool]:
    return lambda value: isinstance(value, dict) and all(isinstance(k, str) and values(v) for k, v in value.items())


def _scalar(value: object) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def _metric(value: object) -> bool:
    return _scalar(value) or (isinstance(value, list) and all(_number(v) for v in value))


def _strings(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


# key -> (what it must be, the check); a summary may hold other keys too
SUMMARY = {
    "scenario": ("a plain name", lambda v: isinstance(v, str) and v != "" and Path(v).name == v and v not in (".", "..")),
    "description": ("a string", _string), "kind": ("a string", _string), "error": ("a string or null", _string),
    "duration_s": ("a number", _number), "step_size_s": ("a number", _number), "seed": ("an integer", _number),
    "wall_time_s": ("a number", _number), "real_time_factor": ("a number", _number),
    "start_values": ("{component: {name: value}}", _mapping(_mapping(_scalar))),
    "fmu_messages": ("{component: [message]}", _mapping(_strings)),
    "windows": ("{window: number}", lambda v: _mapping(_number)(v) and all(n in v for n in WINDOW_NAMES)),
    "metrics": ("{metric: number, string or list of numbers}", _mapping(_metric)),
    "replay": ("a table", _mapping(_scalar)), "inputs": ("a table", _mapping(_scalar)),
    "units": ("{column: unit}", _mapping(lambda v: isinstance(v, str))),
    "enumerations": ("{column: {item: integer}}",
                     _mapping(_mapping(lambda v: isinstance(v, int) and not isinstance(v, bool)))),
}


def read_summary(path: Path) -> dict:
    """A run summary, checked; RunFileError naming the file otherwise."""
    try:
        document = json.loads(read_bounded(path, "json"))
    except (LimitError, OSError) as error:
        raise RunFileError(str(error)) from None
    except ValueError as error:
        raise RunFileError(f"{path}: not valid JSON: {error}") from None
    if not isinstance(document, dict):
        raise RunFileError(f"{path}: expected a run summary (a JSON object), got a {type(document).__name__}")
    for key, (expected, check) in SUMMARY.items():
        if key in document and not check(document[key]):
            raise RunFileError(f"{path}: '{key}' must be {expected}, got {_short(document[key])}")
    return document


def _short(value: object) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check_csv(path: Path, columns: list[str]) -> None:
    """A run's CSV is a bounded regular file whose header names `columns` (those its summary lists)."""
    try:
        with open_bounded(path, "csv") as raw, io.TextIOWrapper(raw, encoding="utf-8") as lines:
            header = lines.readline(1 << 20)
    except (LimitError, OSError) as error:
        raise RunFileError(str(error)) from None
    except ValueError:
        raise RunFileError(f"{path}: not a text file") from None
    names = {name.strip().strip('"') for name in header.strip().split(",")}
    missing = [name for name in columns if name not in names]
    if "time" not in names or missing:
        lacking = missing[0] if missing else "time"
        raise RunFileError(f"{path}: no column '{lacking}'" + (f" ({len(missing)} of the {len(columns)} columns its "
                                                              "summary lists are missing)" if missing else ""))


def check_run_dir(run_dir: Path) -> dict[str, dict]:
    """{scenario: summary} of every run summary in the folder, each checked with its CSV."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFileError(f"{run_dir}: not a folder")
    summaries = {}
    for path in sorted(run_dir.glob("*.json")):
        summary = read_summary(path)
        name = summary.get("scenario", path.stem)
        csv = run_dir / f"{name}.csv"
        if csv.exists() or csv.is_symlink():
            check_csv(csv, list(summary.get("units", {})))
        summaries[name] = summary
    if not summaries:
        raise RunFileError(f"no run summaries (*.json) in {run_dir}")
    return summaries
