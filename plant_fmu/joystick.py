"""The operator's joystick: step requests at a set interval, each waiting until served."""
from __future__ import annotations

import math

import numpy as np

from fmu_common.state import Field, rng_state


class Joystick:
    """Raises a request at `start_time`, then `interval` (+ jitter) after each step onset.

    A request stays pending until the robot accepts a step command;
    `interval = 0` means the operator never asks for a step; `limit` caps the number of requests.

    Parameters
    ----------
    interval : float
        Time from a step onset to the next request [s]; 0: no requests.
    start_time : float
        Time of the first request [s].
    jitter : float
        Standard deviation of each interval [s].
    rng : numpy.random.Generator
        The stream for the jitter.
    limit : int
        The number of requests to make; 0: no limit.
    """

    def __init__(self, interval: float, start_time: float, jitter: float, rng: np.random.Generator,
                 limit: int = 0) -> None:
        self.interval = interval
        self.limit = limit  # the number of requests to make, 0 = no limit
        self.jitter = jitter
        self.rng = rng
        self.next_request = start_time if interval > 0.0 else float("inf")
        self.pending = False
        self.requests = 0

    # --- state (fmu_common.state) -----------------------------------------------------------------
    @staticmethod
    def state_fields() -> tuple[Field, ...]:
        # inf: no request to come
        return (Field("next_request", "float", finite=False, low=-math.inf, high=math.inf),
                Field("pending", "bool"), Field("requests", "int", low=0, high=2**62), Field("rng", "rng"))

    def state(self) -> dict:
        return {"next_request": self.next_request, "pending": self.pending, "requests": self.requests,
                "rng": rng_state(self.rng)}

    def load_state(self, values: dict) -> None:
        self.next_request, self.pending, self.requests = values["next_request"], values["pending"], values["requests"]
        self.rng.bit_generator.state = values["rng"]

    def update(self, t: float) -> None:
        if self.limit and self.requests >= self.limit:
            return
        if not self.pending and t >= self.next_request - 1e-9:
            self.pending = True
            self.requests += 1

    def served(self, onset: float) -> None:
        """A step was commanded, with its onset at `onset`: clear the request and schedule the next."""
        self.pending = False
        if self.interval <= 0.0:
            self.next_request = float("inf")
            return
        gap = self.interval + (self.jitter * self.rng.standard_normal() if self.jitter > 0.0 else 0.0)
        self.next_request = onset + max(gap, 0.0)
