"""One closed-loop run for a library caller: a run that an FMU stopped raises.

`orchestration.cosim.master.simulate` returns what was recorded up to the failure with
`Record.error` set, which a script that forgets to look at would take for a run. Here a
failed run raises `RunError`, an `FmuError` that carries that partial record; a caller that
wants it back instead (to keep or report a failed run) passes `raise_on_error=False`.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..cosim import master
from ..cosim.fmi import FmuError
from ..cosim.record import Record


class RunError(FmuError):
    """A run an FMU stopped: the message is the FMU's, `record` what was recorded before it."""

    def __init__(self, message: str, record: Record) -> None:
        super().__init__(message)
        self.record = record


def checked(record: Record, raise_on_error: bool = True) -> Record:
    """The record, or RunError carrying it when its run failed (unless `raise_on_error` is false)."""
    if raise_on_error and record.error is not None:
        raise RunError(record.error, record)
    return record


def simulate(plant_fmu: Path, estimator_fmu: Path, stop_time: float, step_size: float = 0.01,
             plant_start: dict | None = None, estimator_start: dict | None = None,
             progress: Callable[[float], None] | None = None, raise_on_error: bool = True) -> Record:
    """The closed loop from t = 0 to stop_time (`master.simulate`); RunError if an FMU stopped it."""
    record = master.simulate(plant_fmu, estimator_fmu, stop_time, step_size, plant_start, estimator_start, progress)
    return checked(record, raise_on_error)


__all__ = ["RunError", "checked", "simulate"]
