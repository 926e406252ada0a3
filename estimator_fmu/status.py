"""The estimator's `status` output, an FMI Enumeration."""
from __future__ import annotations

from enum import IntEnum

# E is taken as converged once its largest standard deviation falls below this [mm].
CONVERGED_STD = 0.5


class Status(IntEnum):
    """The `status` output; when several apply, the highest number is reported."""
    CONVERGING = 0   # E not yet within CONVERGED_STD
    TRACKING = 1     # converged, robot still
    STEPPING = 2     # front foot free: the motion model moves E
    DISTURBANCE = 3  # unmodelled motion detected this step: E's variance inflated
    REJECTED = 4     # the tracker position failed the innovation gate and was not used
    RESTARTED = 5    # positions were rejected for gate.reinit_time, or the state turned non-finite:
                     # the filter restarted from the measurements
    COASTING = 6     # no valid tracker position (a dropout): the filter runs on its model
