"""Physiological cycle clocks and their phase conventions.

Both cycles are driven by a clock that accumulates the fraction of the current
cycle, psi in [0, 1), at the cycle's own frequency. The motion is generated from
these phases, so the phases reported as ground truth are exact.

Phase conventions (Shechter et al., IEEE TMI 2006, as used in the paper's
section II-E), both tied to the devices that mark the cycles:

* Respiration, theta_r in [-1, 1): the ventilator's cycle. psi = 0 where the
  ventilator starts a breath's inspiration (end-expiration, theta_r = 0); 0..1
  inspiration, -1..0 expiration; inspiration takes the fraction ie / (1 + ie) of the
  cycle, where ie is the inspiration:expiration time ratio.
* Cardiac, theta_c in [0, 1): the beat from end-diastole, theta_c = psi, uniform in
  time over the beat. End-diastole, the onset of contraction, comes the
  electromechanical delay after the ECG's R wave (the clock's event lead), so that the
  R-R interval is the beat's length. Systole ends at 0.42 at the set heart rate; in the
  physiological heartbeat (plant_fmu.template) its share grows with the rate.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.state import Field, rng_state

SYSTOLE_END = 0.42


# An ectopic (premature) beat lasts this fraction of a normal one; the compensatory
# pause after it makes up the rest, so the rhythm resumes on time (a full compensatory
# pause, as after a premature ventricular contraction).
PREMATURE_LENGTH = 0.65
PAUSE_LENGTH = 2.0 - PREMATURE_LENGTH


# A step spanning more cycles than this skips the whole cycles in between at the current
# rate (no variability is drawn for them, no event is reported): the work per step is bounded.
MAX_CYCLES_PER_STEP = 1000
# An event or a cycle's end this close after a step's end belongs to that step: a cycle that
# ends on a communication point ends there in every host, whatever its float rounding.
EVENT_TOLERANCE = 1e-9  # s


class CycleClock:
    """Accumulated phase of one cycle, with optional cycle-to-cycle rate variability.

    At each cycle boundary a new frequency f0 * (1 + variability * x_k) is drawn
    (clipped to [0.5 f0, 1.5 f0]), with x_k standard normal and correlated from cycle to
    cycle, x_k = rho x_(k-1) + sqrt(1 - rho^2) n_k (rho = `correlation`: successive R-R
    intervals of a real heart differ far less than their spread over a minute); the
    time left over in the step is carried into the new cycle at the new rate. With
    `ectopic_probability`, a cycle is premature with that probability and the next
    one a compensatory pause.

    Events: each cycle has one event `event_lead` seconds before its end (the cardiac
    clock's R wave, the electromechanical delay before end-diastole), or at its end for a
    lead of 0 (the respiration clock's start of inspiration). `events` holds the times of
    the events of the last `advance`, in seconds from its start. Once a cycle's event has
    passed, the rest of the cycle runs on at the rate it had then (`frequency` still
    follows a rate change), so that the cycle ends exactly `event_lead` after its event.

    Parameters
    ----------
    frequency : float
        The set rate f0 [Hz].
    variability : float
        Relative standard deviation of a cycle's rate [1].
    rng : numpy.random.Generator
        The stream for the rate deviations and the ectopic draws.
    start_fraction : float
        The cycle fraction psi at the start [1].
    ectopic_probability : float
        Probability that a cycle is premature [1].
    correlation : float
        rho, the correlation of the rate deviation from one cycle to the next [1].
    event_lead : float
        Time from a cycle's event to its end [s].
    """

    def __init__(self, frequency: float, variability: float, rng: np.random.Generator,
                 start_fraction: float = 0.0, ectopic_probability: float = 0.0, correlation: float = 0.0,
                 event_lead: float = 0.0) -> None:
        self.base_frequency = frequency
        self.variability = variability
        self.correlation = correlation
        self._deviation = 0.0  # x_k
        self.ectopic_probability = ectopic_probability
        self.ectopic = False  # the current cycle is premature
        self._pause = False   # the next cycle is the pause after a premature one
        self.rng = rng
        self.factor = 1.0  # a scheduled change of the rate (plant_fmu.faults.rate_factor)
        self.frequency = frequency
        self.cycle_frequency = frequency  # the rate the current cycle started with
        self.fraction = start_fraction % 1.0
        self.cycles = 0
        self.event_lead = event_lead
        # this cycle's event already passed (before the start, for a start late in the cycle)
        self.announced = event_lead > 0.0 and (1.0 - self.fraction) / frequency <= event_lead
        self._locked = frequency  # the rate a cycle runs on at after its event
        self.events: list[float] = []

    def advance(self, dt: float) -> None:
        events = self.events = []
        remaining, elapsed = dt, 0.0
        if remaining * self.frequency > MAX_CYCLES_PER_STEP:
            remaining = self._skip(remaining)
        lead = self.event_lead
        while True:
            rate = self._locked if self.announced else self.frequency
            to_boundary = (1.0 - self.fraction) / rate
            if not self.announced and to_boundary - lead <= remaining + EVENT_TOLERANCE:
                events.append(elapsed + min(max(to_boundary - lead, 0.0), remaining))
                self.announced = True
                self._locked = rate
            if remaining < to_boundary - EVENT_TOLERANCE:
                self.fraction += remaining * rate
                return
            remaining = max(remaining - to_boundary, 0.0)
            elapsed += to_boundary
            self.fraction = 0.0
            self.cycles += 1
            self.frequency = self.cycle_frequency = self._draw_frequency()
            self.announced = False

    # --- state (fmu_common.state); `events` is set by every advance --------------------------------
    def rate_range(self, factors: tuple[float, float]) -> tuple[float, float]:
        """The range of the rates [Hz] the clock can run at, given the range of its rate factor:
        the variability's clip and an ectopic beat's or a pause's length around the set rate
        (with a margin for the rounding of successive factor changes)."""
        low = self.base_frequency * factors[0] * 0.5 / PAUSE_LENGTH
        high = self.base_frequency * factors[1] * 1.5 / PREMATURE_LENGTH
        return low * (1.0 - 1e-9), high * (1.0 + 1e-9)

    def state_fields(self, factors: tuple[float, float]) -> tuple[Field, ...]:
        low, high = self.rate_range(factors)
        rate = {"low": low, "high": high}
        return (Field("fraction", "float", low=0.0, high=1.0), Field("frequency", "float", **rate),
                Field("cycle_frequency", "float", **rate), Field("locked_frequency", "float", **rate),
                Field("factor", "float", low=factors[0], high=factors[1]), Field("deviation", "float"),
                Field("cycles", "int", low=0, high=2**62), Field("announced", "bool"), Field("ectopic", "bool"),
                Field("pause", "bool"), Field("rng", "rng"))

    def state(self) -> dict:
        return {"fraction": self.fraction, "frequency": self.frequency, "cycle_frequency": self.cycle_frequency,
                "locked_frequency": self._locked, "factor": self.factor, "deviation": self._deviation,
                "cycles": self.cycles, "announced": self.announced, "ectopic": self.ectopic, "pause": self._pause,
                "rng": rng_state(self.rng)}

    def load_state(self, values: dict) -> None:
        self.fraction, self.frequency = values["fraction"], values["frequency"]
        self.cycle_frequency, self._locked = values["cycle_frequency"], values["locked_frequency"]
        self.factor, self._deviation, self.cycles = values["factor"], values["deviation"], values["cycles"]
        self.announced, self.ectopic, self._pause = values["announced"], values["ectopic"], values["pause"]
        self.rng.bit_generator.state = values["rng"]

    def _skip(self, remaining: float) -> float:
        """Skip the whole cycles of a long step at the current rate; the time left to run
        (less than two cycles, so that the step still ends in a drawn cycle)."""
        period = 1.0 / self.frequency
        left = math.fmod(remaining, period) + period  # fmod is exact
        self.cycles += max(int(round((remaining - left) / period)), 0)
        return left

    def set_factor(self, factor: float) -> None:
        """Scale the rate, from now on, by `factor` relative to its base (after the cycle's
        event, the cycle itself runs on at the rate it had then)."""
        if factor != self.factor:
            self.frequency *= factor / self.factor
            self.factor = factor

    def _draw_frequency(self) -> float:
        if self.variability <= 0.0:
            frequency = self.base_frequency * self.factor
        else:
            rho = self.correlation
            self._deviation = rho * self._deviation + math.sqrt(1.0 - rho * rho) * self.rng.standard_normal()
            factor = 1.0 + self.variability * self._deviation
            frequency = self.base_frequency * self.factor * min(max(factor, 0.5), 1.5)
        if self.ectopic_probability > 0.0:
            frequency /= self._ectopic_length()
        return frequency

    def _ectopic_length(self) -> float:
        """Length of the new cycle relative to a normal one (premature, pause or 1)."""
        if self._pause:
            self._pause, self.ectopic = False, False
            return PAUSE_LENGTH
        self.ectopic = self.rng.random() < self.ectopic_probability
        self._pause = self.ectopic
        return PREMATURE_LENGTH if self.ectopic else 1.0


def respiration_displacement(theta_r: float, peak_to_peak: float) -> float:
    """Slide displacement along +y (superior) for respiration phase theta_r.

    (A/2) cos(pi theta_r): +A/2 at end-expiration (theta_r = 0), -A/2 at
    end-inspiration (theta_r = +-1): inspiration moves the heart inferior. With a 1:1
    ratio this is the single harmonic (A/2) cos(2 pi psi); its mean over a cycle is
    zero for every ratio, so E is the mean position.
    """
    return 0.5 * peak_to_peak * math.cos(math.pi * theta_r)
