"""The estimator's `status` output, an FMI Enumeration (declared in `interface.STATUS`)."""
from __future__ import annotations

from enum import IntEnum

# E is taken as converged once its largest standard deviation falls below this [mm].
CONVERGED_STD = 0.5


class Status(IntEnum):
    """The `status` output; when several apply, the highest number is reported (DESCRIPTIONS)."""
    CONVERGING = 0
    TRACKING = 1
    STEPPING = 2
    DISTURBANCE = 3
    REJECTED = 4
    RESTARTED = 5
    COASTING = 6


# What each status means: the items' descriptions in the model description.
DESCRIPTIONS = {
    Status.CONVERGING: f"E not yet converged: its largest standard deviation above {CONVERGED_STD} mm",
    Status.TRACKING: "Converged, the robot still",
    Status.STEPPING: "Front foot free: the motion model moves E",
    Status.DISTURBANCE: "Unmodelled motion (a slip) detected this step: E's variance inflated",
    Status.REJECTED: "The tracker position failed the innovation gate and was not used",
    Status.RESTARTED: "Positions were rejected for gate.reinit_time, none came for gate.cold_start_time, or the "
                      "state turned non-finite: the filter restarted from the measurements",
    Status.COASTING: "No valid tracker position (a dropout): the filter runs on its model",
}
