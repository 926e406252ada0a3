"""Progress of a run or a sweep on stderr: n of N, the rate and the time left.

On a terminal it is a tqdm bar (`sweep phantom ████▌   3 of 8 run 0.52 run/s 00:09 left`);
when stderr is not a terminal (a pipe, a file, a CI log) it is a line every few seconds
(`sweep phantom: 3 of 8 run (38%), 0.52 run/s, 00:09 left`), and one at the end after any
such line, so that a log shows how far it got; a task done within the first few seconds
writes none. HEARTLANDER_PROGRESS_SECONDS sets the seconds between lines (default 5).
"""
from __future__ import annotations

import os
import sys
import time
from typing import TextIO

from tqdm import tqdm

DEFAULT_SECONDS = 5.0
BAR_FORMAT = "{desc} {bar} {n_fmt} of {total_fmt} {unit} {rate_fmt} {remaining} left"


class Progress:
    """n of `total` units done, shown as a bar, as lines, or not at all; `update(k)` adds k,
    `to(n)` sets n. A context manager: leaving it ends the bar or writes the last line."""

    def __init__(self, label: str, total: float, unit: str, initial: float = 0, mode: str = "lines",
                 interval: float = DEFAULT_SECONDS, file: TextIO | None = None) -> None:
        self.label, self.total, self.unit, self.mode, self.interval = label, total, unit, mode, interval
        self.n = self.initial = initial
        self.file = file if file is not None else sys.stderr
        self._started = self._last = time.monotonic()
        self._lines = 0
        self._bar = None
        if mode == "bar":
            self._bar = tqdm(total=total, initial=initial, desc=label, unit=unit, leave=False, file=self.file,
                             bar_format=BAR_FORMAT)
            self._bar.refresh()

    def update(self, k: float = 1) -> None:
        if k:
            self.to(self.n + k)

    def to(self, n: float) -> None:
        step, self.n = n - self.n, n
        if self._bar is not None:
            self._bar.update(step)
        elif self.mode == "lines" and time.monotonic() - self._last >= self.interval:
            self._write()

    def line(self) -> str:
        """`label: n of N unit (p%), rate unit/s, m:ss left` (rate and time left once known)."""
        elapsed = time.monotonic() - self._started
        done = self.n - self.initial
        share = f" ({100.0 * self.n / self.total:.0f}%)" if self.total else ""
        text = f"{self.label}: {_number(self.n)} of {_number(self.total)} {self.unit}{share}"
        if done > 0 and elapsed > 0:
            rate = done / elapsed
            text += f", {rate:.3g} {self.unit}/s, {tqdm.format_interval(max(self.total - self.n, 0) / rate)} left"
        return text

    def _write(self) -> None:
        self._last = time.monotonic()
        self._lines += 1
        print(self.line(), file=self.file, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.mode == "lines":
            if self._lines:
                self._write()
            self.mode = "closed"

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _number(value: float) -> str:
    return f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"


def progress_bar(label: str, total: float, unit: str, show: bool = True, initial: float = 0) -> Progress:
    """Progress over `total` units on stderr: a bar on a terminal, lines every few seconds
    elsewhere, nothing when `show` is false."""
    mode = "off" if not show else "bar" if sys.stderr.isatty() else "lines"
    return Progress(label, total, unit, initial, mode, _interval())


def _interval() -> float:
    try:
        seconds = float(os.environ.get("HEARTLANDER_PROGRESS_SECONDS", DEFAULT_SECONDS))
    except ValueError:
        return DEFAULT_SECONDS
    return seconds if seconds >= 0 else DEFAULT_SECONDS
