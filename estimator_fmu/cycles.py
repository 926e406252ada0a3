"""The two cycles of the heart's motion: respiration and the heartbeat.

Every per-cycle pair of the estimator (phases, frequencies, readouts, offsets, searches) is
indexed by `Cycle`, respiration first, as the state of eq. (6) orders w_r, w_c.
"""
from __future__ import annotations

from enum import IntEnum


class Cycle(IntEnum):
    RESPIRATION = 0
    CARDIAC = 1

    @property
    def label(self) -> str:
        """The cycle's name in parameter names and messages: "respiration" or "cardiac"."""
        return self.name.lower()


CYCLES = (Cycle.RESPIRATION, Cycle.CARDIAC)
