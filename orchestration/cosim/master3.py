"""The closed loop of the FMI 3.0 twins: `master.CoSimulation`'s loop on the FMI 3.0 binding
(`fmi3.Component3`).

Every estimator input is connected to the plant output of the same name (arrays to arrays, by
element: `tracker.position[1]`, ...) and the estimator's step_command to the plant's, stepped
as the FMI 2.0 loop is (the plant leaves initialization first, Jacobi, fixed step).

`simulate` records every output at 0, h, ..., stop, an array's elements as `name[1]` ...
`name[n]` (FMI 3.0's element notation).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .fmi import FmuError
from .fmi3 import Component3
from .master import CoSimulation


def simulate(plant_fmu: Path, estimator_fmu: Path, stop_time: float, step_size: float = 0.01,
             plant_start: dict | None = None, estimator_start: dict | None = None) -> dict[str, np.ndarray]:
    """Run the FMI 3.0 closed loop to stop_time; {"time": ..., output element: ...}. FmuError on a failure."""
    with CoSimulation(plant_fmu, estimator_fmu, plant_start, estimator_start, step_size, binding=Component3) as cosim:
        record = cosim.run(stop_time)
    if record.error is not None:
        raise FmuError(record.error)
    return {name: record[name] for name in record.columns}


__all__ = ["Component3", "FmuError", "simulate"]
