"""Phases tied to physiology: each cycle's Fourier phase against the ECG and the ventilator.

The filter's cycle fraction psi (eq. 9-10) counts from the peak of one axis's
fundamental, which the paper takes to be end-diastole (or end-expiration). On a real
heart the fundamental is offset from them, differently on each axis and at each place.
With events from the patient, the offset is learned online:

* cardiac: end-diastole follows the ECG's R wave by the electromechanical delay d, so
  at an R wave the physiological fraction is -d f_c (f_c the heart rate);
* respiration: end-expiration is the start of the ventilator's inspiration, where the
  physiological fraction is 0.

Both come as Booleans true for the communication step in which the event happened (the
plant's `ecg.r_wave` and `ventilator.inspiration`), each with its validity flag.

Each event gives one sample of the offset o = psi(event) - (physiological fraction at the
event); the offset is their circular mean, exp(2 pi i o) averaged exponentially (a
running mean over the first events, then over about 1 / EVENT_WEIGHT events), and the
physiological fraction is psi - o. Moving the robot changes the local motion and so the
offset: while the front foot travels the average forgets faster (MOVED_WEIGHT), so the
offset of the new place is learned within a few cycles. An event's time is known to
within the communication step: it is taken half a step before the sample that shows it.
Without events for STALE_CYCLES cycles the fraction falls back to psi, the motion's own
(Shechter's) phase, and `physiological` says so.
"""
from __future__ import annotations

import cmath
import math

from .cycles import Cycle

TWO_PI = 2.0 * math.pi
# Weight of a new event in the offset's average, once learned: breaths are few and the
# ventilator times them exactly; beats are many, and their offset scatters more.
EVENT_WEIGHT = {Cycle.RESPIRATION: 0.7, Cycle.CARDIAC: 0.25}
MOVED_WEIGHT = 0.6     # the same for the first events after the front foot travelled
MIN_EVENTS = 2         # events before the offset is used
STALE_CYCLES = 3.0     # cycles without an event after which the offset is no longer used


class PhaseOffset:
    """The offset of one cycle's Fourier fraction from its physiological fraction.

    Parameters
    ----------
    cycle : Cycle
        Whose events these are (their weight, EVENT_WEIGHT).
    """

    def __init__(self, cycle: Cycle) -> None:
        self.weight = EVENT_WEIGHT[cycle]
        self.mean = 0j        # averaged exp(2 pi i o)
        self.events = 0
        self.since = math.inf  # time since the last event [s]
        self.last_level = False
        self.moved = False     # the robot travelled since the last event

    @property
    def offset(self) -> float:
        """The learned offset, a cycle fraction in [0, 1)."""
        return (cmath.phase(self.mean) / TWO_PI) % 1.0

    def physiological(self, rate: float) -> bool:
        """Whether the offset is learned and fresh (an event within STALE_CYCLES at `rate` [Hz])."""
        return self.events >= MIN_EVENTS and self.since * rate < STALE_CYCLES

    def step(self, level: bool, valid: bool, fraction: float, event_fraction: float, rate: float,
             dt: float) -> None:
        """One sample of the event signal (`level`, usable if `valid`: true for the step in which
        the event happened), with the Fourier fraction now, the physiological fraction that the
        event marks, the cycle's rate [Hz] and the step [s]."""
        self.since += dt
        rising = valid and level and not self.last_level
        self.last_level = level if valid else False
        if rising:
            # the event happened within the last step: half a step before this sample, on average
            self.learn((fraction - 0.5 * dt * rate - event_fraction) % 1.0)

    def learn(self, sample: float) -> None:
        """Add one offset sample (a cycle fraction)."""
        self.events += 1
        weight = max(MOVED_WEIGHT, self.weight) if self.moved else self.weight
        weight = max(weight, 1.0 / self.events)
        self.mean += weight * (cmath.exp(1j * TWO_PI * sample) - self.mean)
        self.since, self.moved = 0.0, False

    def apply(self, fraction: float, rate: float) -> float:
        """The physiological fraction from the Fourier one (the Fourier one while not learned)."""
        return (fraction - self.offset) % 1.0 if self.physiological(rate) else fraction
