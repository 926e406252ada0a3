"""The step synchronizer (section II-E): steps only inside the safe phase windows.

A request waits until it can pass. The windows are judged at the predicted step onset,
`onset_delay` after the command (the phases advance at the estimated rates meanwhile),
so that the step starts inside the windows, not merely the command; `margin` keeps a
cycle fraction of room inside each edge for the phase estimates' error. Where the
cardiac phase's spread at the onset is known (the beat clock's: it grows over the beat,
whose length is not known until its end), SPREAD_MARGIN of it is kept too, so that a
step is not started late in a beat whose end is uncertain.
"""
from __future__ import annotations

from dataclasses import dataclass

from .phase import respiration_unwrapped

SPREAD_MARGIN = 1.0  # standard deviations of the cardiac phase at the onset kept inside the window


@dataclass(frozen=True)
class Arc:
    """An interval of cycle fractions on the unit circle: start, and length in [0, 1]."""
    start: float
    length: float

    def contains(self, fraction: float, margin: float = 0.0) -> bool:
        """Whether the fraction lies inside, `margin` (a cycle fraction) away from either edge."""
        # The window of self.shrunk(margin), with the margin taken off the fraction where shrunk
        # moves the start: the two round differently at the edges (a fraction there can fall the
        # other way). A whole circle has no edges: no margin applies, as in shrunk.
        if margin <= 0.0 or self.length >= 1.0:
            return (fraction - self.start) % 1.0 <= self.length
        return (fraction - self.start - margin) % 1.0 <= self.length - 2.0 * margin

    def shrunk(self, margin: float) -> Arc:
        if self.length >= 1.0:
            return self
        return Arc((self.start + margin) % 1.0, self.length - 2.0 * margin)


def respiration_arc(lower: float, upper: float, ie_ratio: float) -> Arc:
    start = respiration_unwrapped(lower, ie_ratio)
    return Arc(start % 1.0, respiration_unwrapped(upper, ie_ratio) - start)


def cardiac_arc(lower: float, upper: float) -> Arc:
    return Arc(lower % 1.0, upper - lower)


class Synchronizer:
    """Passes a step request once both windows hold at the predicted onset (module docstring).

    Parameters
    ----------
    respiration, cardiac : Arc
        The windows, as cycle fractions [1].
    onset_delay : float
        Time from the command to the step's onset [s].
    margin : float
        Cycle fraction kept inside each edge [1].
    enabled : bool
        Synchronize; false passes every request once the robot is idle.
    """

    def __init__(self, respiration: Arc, cardiac: Arc, onset_delay: float, margin: float, enabled: bool) -> None:
        self.respiration = respiration.shrunk(margin)
        self.cardiac = cardiac.shrunk(margin)
        self.onset_delay = onset_delay
        self.enabled = enabled
        self.waiting = False

    def permitted(self, resp_fraction: float, cardiac_fraction: float, resp_rate: float, heart_rate: float,
                  cardiac_spread: float = 0.0) -> bool:
        """Whether a step commanded now would start inside both windows; `cardiac_spread`: the
        cardiac phase's standard deviation per cycle fraction elapsed (relative), or 0."""
        cardiac = cardiac_fraction + heart_rate * self.onset_delay
        return (self.respiration.contains(resp_fraction + resp_rate * self.onset_delay)
                and self.cardiac.contains(cardiac, SPREAD_MARGIN * cardiac_spread * (cardiac % 1.0)))

    def command(self, request: bool, robot_idle: bool, permitted: bool) -> bool:
        """The step command: a pending request passes once the robot is idle (both feet attached)
        and, when synchronizing, permitted. Holding it back while a step is under way keeps
        every command a fresh rising edge for the robot."""
        self.waiting = self.waiting or request
        if not (self.waiting and robot_idle):
            return False
        if self.enabled and not permitted:
            return False
        self.waiting = False
        return True
