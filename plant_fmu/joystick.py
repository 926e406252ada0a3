"""The operator's joystick: step requests at a set interval, each waiting until served."""
from __future__ import annotations

import numpy as np


class Joystick:
    """Raises a request at `start_time`, then `interval` (+ jitter) after each step onset.

    A request stays pending until a step starts (the step command was accepted);
    `interval = 0` means the operator never asks for a step.
    """

    def __init__(self, interval: float, start_time: float, jitter: float, rng: np.random.Generator) -> None:
        self.interval = interval
        self.jitter = jitter
        self.rng = rng
        self.next_request = start_time if interval > 0.0 else float("inf")
        self.pending = False
        self.requests = 0

    def update(self, t: float) -> None:
        if not self.pending and t >= self.next_request - 1e-9:
            self.pending = True
            self.requests += 1

    def served(self, t: float) -> None:
        """A step started at time t: clear the request and schedule the next one."""
        self.pending = False
        gap = self.interval + (self.jitter * self.rng.standard_normal() if self.jitter > 0.0 else 0.0)
        self.next_request = t + max(gap, 0.0)
