"""The ECG monitor and the ventilator as devices: events, readouts and their faults.

* ECG. A monitor detects each R wave and derives the heart rate from the last completed
  R-R interval between detected R waves (ANSI/AAMI EC13, "Cardiac monitors, heart rate
  meters, and alarms", 2002, has monitors average recent R-R intervals and state how; the
  last one alone is the fastest a monitor can respond). No monitor can read a beat's rate before
  the beat ends; the current beat's true rate at every sample stays available as an
  oracle (`ecg.oracle`).
* Ventilator. It starts each breath's inspiration and displays its set rate.

Events (`ecg.r_wave`, `ventilator.inspiration`) are true during the communication step
that holds one. Their faults: a missed event (an R wave too small for the detector, a
breath trigger lost), with a probability per event, and an extra one (a T wave or
artefact counted as an R wave, a spurious trigger), with a probability per event, at 30-70
% of the cycle after the true event. From its stop time a detector reports nothing and
its validity flag is false. The R-R readout is derived from the detected R waves, so a
missed R wave shows as a long interval and an extra one as two short ones, as on a
monitor; it is invalid, holding its value, while the detector is stopped.
"""
from __future__ import annotations

import numpy as np

from fmu_common.state import Field, nested, part, prefixed, rng_state

from .parameters import PlantParameters
from .sensors import RateReadout

EPS = 1e-9  # times accumulate in floats: an event at 10 s starts at the sample labelled 10 s
EXTRA_WINDOW = (0.3, 0.7)  # where in the cycle a spurious event falls
_NONE: tuple = ()


class EventDetector:
    """The events a device reports, from the true ones (times [s] within a step).

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream for missed and spurious events.
    miss : float
        Probability that a true event is not reported [1].
    extra : float
        Probability that a spurious event follows a true one [1].
    stop_time : float
        Time from which the device reports nothing and is invalid [s]; negative: never.
    """

    def __init__(self, rng: np.random.Generator, miss: float, extra: float, stop_time: float) -> None:
        self.rng = rng
        self.miss, self.extra, self.stop_time = miss, extra, stop_time
        self.scheduled: list[float] = []  # spurious events to come
        self.valid = True

    # --- state (fmu_common.state): the spurious events to come; `valid` is set by every detect ------
    @staticmethod
    def state_fields() -> tuple[Field, ...]:
        return Field("scheduled", "array", (None,)), Field("rng", "rng")

    def state(self) -> dict:
        return {"scheduled": np.array(self.scheduled, dtype=float), "rng": rng_state(self.rng)}

    def load_state(self, values: dict) -> None:
        self.scheduled = values["scheduled"].tolist()
        self.rng.bit_generator.state = values["rng"]

    def detect(self, start: float, dt: float, offsets: list[float], period: float):
        """The reported event times in (start, start + dt], given the true events' offsets
        from `start` and the cycle's period (for the place of a spurious one)."""
        end = start + dt
        self.valid = not 0.0 <= self.stop_time <= end + EPS
        if not offsets and not self.scheduled:
            return _NONE
        found = []
        for offset in offsets:
            t = start + offset
            if self.extra > 0.0 and self.rng.random() < self.extra:
                self.scheduled.append(t + self.rng.uniform(*EXTRA_WINDOW) * period)
            if not (self.miss > 0.0 and self.rng.random() < self.miss):
                found.append(t)
        if self.scheduled:
            found += [t for t in self.scheduled if t <= end + EPS]
            self.scheduled = [t for t in self.scheduled if t > end + EPS]
            found.sort()
        if self.stop_time >= 0.0:
            found = [t for t in found if t < self.stop_time - EPS]
        return found


class ECG:
    """R-wave events, their validity and the heart-rate readout [Hz].

    Parameters
    ----------
    p : PlantParameters
        Its `ecg.*` parameters: faults, readout noise, stop times, oracle.
    events, noise : numpy.random.Generator
        The streams for the event faults and for the readout's noise.
    time : float
        The start time [s].
    rate : float
        The heart's rate at the start [Hz], read until the first R-R interval completes.
    """

    def __init__(self, p: PlantParameters, events: np.random.Generator, noise: np.random.Generator,
                 time: float, rate: float) -> None:
        self.detector = EventDetector(events, p.ecg_missed_r_wave_probability, p.ecg_extra_r_wave_probability,
                                      p.ecg_r_wave_stop_time)
        self.readout = RateReadout(p.ecg_rate_noise, noise, p.ecg_stop_time)
        self.oracle = p.ecg_oracle
        self.last_r_wave: float | None = None
        # Before the first interval completes: the beat under way (the monitor ran before the start).
        self.interval_rate = rate
        self.r_wave = False
        self.heart_rate = self.readout.measure(time, rate)
        self.valid = self.readout.valid

    # --- state (fmu_common.state); the events, the readout's value and validity are set by every update
    def state_fields(self) -> tuple[Field, ...]:
        return (Field("last_r_wave", "float", optional=True), Field("interval_rate", "float", low=0.0),
                *prefixed("detector.", self.detector.state_fields()),
                *prefixed("readout.", self.readout.state_fields()))

    def state(self) -> dict:
        return {"last_r_wave": self.last_r_wave, "interval_rate": self.interval_rate,
                **nested("detector.", self.detector.state()), **nested("readout.", self.readout.state())}

    def load_state(self, values: dict) -> None:
        self.last_r_wave, self.interval_rate = values["last_r_wave"], values["interval_rate"]
        self.detector.load_state(part("detector.", values))
        self.readout.load_state(part("readout.", values))

    def update(self, start: float, dt: float, offsets: list[float], rate: float) -> None:
        """Step from `start` by dt with the true R waves at `offsets` and the beat's true rate."""
        found = self.detector.detect(start, dt, offsets, 1.0 / rate)
        self.r_wave = bool(found)
        for t in found:
            if self.last_r_wave is not None and t > self.last_r_wave:
                self.interval_rate = 1.0 / (t - self.last_r_wave)
            self.last_r_wave = t
        if self.oracle:
            self.heart_rate = self.readout.measure(start + dt, rate)
            self.valid = self.readout.valid
        else:
            self.heart_rate = self.readout.measure(start + dt, self.interval_rate, fresh=self.r_wave)
            self.valid = self.readout.valid and self.detector.valid


class Ventilator:
    """Inspiration events, their validity and the set-rate readout [Hz].

    Parameters
    ----------
    p : PlantParameters
        Its `ventilator.*` parameters: faults, readout noise, stop times.
    events, noise : numpy.random.Generator
        The streams for the event faults and for the readout's noise.
    time : float
        The start time [s].
    rate : float
        The set respiration rate [Hz].
    """

    def __init__(self, p: PlantParameters, events: np.random.Generator, noise: np.random.Generator,
                 time: float, rate: float) -> None:
        self.detector = EventDetector(events, p.ventilator_missed_inspiration_probability,
                                      p.ventilator_extra_inspiration_probability, p.ventilator_inspiration_stop_time)
        self.readout = RateReadout(p.ventilator_rate_noise, noise, p.ventilator_stop_time)
        self.inspiration = False
        self.resp_rate = self.readout.measure(time, rate)

    # --- state (fmu_common.state); the event and the rate shown are set by every update ---------------
    def state_fields(self) -> tuple[Field, ...]:
        return (*prefixed("detector.", self.detector.state_fields()), *prefixed("readout.", self.readout.state_fields()))

    def state(self) -> dict:
        return {**nested("detector.", self.detector.state()), **nested("readout.", self.readout.state())}

    def load_state(self, values: dict) -> None:
        self.detector.load_state(part("detector.", values))
        self.readout.load_state(part("readout.", values))

    def update(self, start: float, dt: float, offsets: list[float], rate: float) -> None:
        self.inspiration = bool(self.detector.detect(start, dt, offsets, 1.0 / rate))
        self.resp_rate = self.readout.measure(start + dt, rate)
