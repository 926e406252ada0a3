"""Bounds on what a run or a sweep may ask for, checked before anything is allocated.

A run keeps every communication point of both FMUs in memory (their outputs in their C
types, then a float64 table of the same rows): about 1.4 kB per point for the plant and
the estimator together. MAX_POINTS bounds a run at 1.4 GB: 10,000 s (2.8 h) at the usual
100 Hz; a longer study is a sweep of shorter runs, or a loop of its own that keeps sums
(tests/test_long_run.py). Integer start values and seeds must fit FMI 2.0's fmi2Integer
(32-bit signed): a larger one would wrap silently in the C call.

Every file the command line reads (scenario and sweep TOML, a replay's CSV, a run's CSV and
JSON, the FMUs) is opened through `open_bounded`: only a regular file outside /dev, /proc and
/sys, no larger than its kind's bound, checked on the open descriptor before a byte is read
(a FIFO is refused without waiting for a writer). A CSV's bound holds a run of MAX_POINTS
rows of both FMUs' outputs (91 columns, up to 22 characters a value with its comma).
"""
from __future__ import annotations

import math
import os
import stat
from pathlib import Path
from typing import BinaryIO

MAX_POINTS = 1_000_000          # communication points per run (duration / step_size + 1)
MAX_RECORD_BYTES = 2 * 2**30    # the run's record, checked with the FMUs' real column count
MAX_RUNS = 1_000_000            # runs per sweep (each keeps a summary file and a table row)
INT32 = (-2**31, 2**31 - 1)     # fmi2Integer
MAX_FILE_BYTES = {              # by what the file is
    "toml": 1 * 2**20,          # a scenario or a sweep spec
    "json": 64 * 2**20,         # a run's summary (its metrics, the FMUs' messages)
    "csv": 2 * 2**30,           # a run's record or a replay's frames
    "fmu": 1 * 2**30,
}
PSEUDO_FOLDERS = ("/dev/", "/proc/", "/sys/")  # files whose size says nothing of what a read returns


class LimitError(ValueError):
    """A request beyond a documented bound; the message names the value and the bound."""


def points(duration: float, step_size: float) -> float:
    """The communication points of a run (inf where the ratio overflows)."""
    ratio = duration / step_size if step_size > 0.0 else math.inf
    return math.floor(ratio + 0.5) + 1.0 if math.isfinite(ratio) else math.inf


def check_points(duration: float, step_size: float, where: str) -> int:
    """The number of communication points, or LimitError when it exceeds MAX_POINTS."""
    count = points(duration, step_size)
    if not count <= MAX_POINTS:
        raise LimitError(f"{where}: duration {duration:g} s at step_size {step_size:g} s asks for {count:.3g} "
                         f"communication points; at most {MAX_POINTS:,} are kept in memory (docs/bad-input.md)")
    return int(count)


def check_int32(value: int, where: str) -> int:
    """An integer that fits an fmi2Integer, else LimitError."""
    if not INT32[0] <= value <= INT32[1]:
        raise LimitError(f"{where}: {value} does not fit FMI's 32-bit Integer ({INT32[0]} .. {INT32[1]})")
    return value


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def open_bounded(path: Path, kind: str) -> BinaryIO:
    """`path` opened for reading in binary, once it is known to be a regular file outside
    /dev no larger than MAX_FILE_BYTES[kind]; LimitError (naming the file) otherwise,
    OSError (naming it) if it cannot be opened. A FIFO is opened without blocking."""
    path = Path(path)
    if str(path.resolve()).startswith(PSEUDO_FOLDERS):
        raise LimitError(f"{path}: a device or kernel file, not a {kind.upper()} file")
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise LimitError(f"{path}: {_kind_of(status.st_mode)}, not a {kind.upper()} file")
        bound = MAX_FILE_BYTES[kind]
        if status.st_size > bound:
            raise LimitError(f"{path}: {status.st_size:,} bytes; a {kind.upper()} file may hold at most {bound:,} "
                             "(docs/bad-input.md)")
        os.set_blocking(descriptor, True)
        return os.fdopen(descriptor, "rb")
    except BaseException:
        os.close(descriptor)
        raise


def read_bounded(path: Path, kind: str) -> bytes:
    """The bytes of a file that `open_bounded` accepts."""
    bound = MAX_FILE_BYTES[kind]
    with open_bounded(path, kind) as file:
        data = file.read(bound + 1)
    if len(data) > bound:  # it grew after it was opened
        raise LimitError(f"{Path(path)}: more than {bound:,} bytes; a {kind.upper()} file may hold at most that")
    return data


def read_text(path: Path, kind: str) -> str:
    """The UTF-8 text of a file that `open_bounded` accepts; ValueError naming the file if it is not text."""
    data = read_bounded(path, kind)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{Path(path)}: not a UTF-8 text file (byte {error.start} is {data[error.start]:#04x})") from None


def check_file(path: Path, kind: str) -> Path:
    """`path`, once `open_bounded` accepts it (for files that another library opens: the FMUs)."""
    open_bounded(path, kind).close()
    return Path(path)
