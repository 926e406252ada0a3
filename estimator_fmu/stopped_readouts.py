"""What the estimator does for a cycle whose rate readout has stopped.

For each such cycle a `RateSearch` looks at the cycle's own motion: the tracked position
less E and the other cycle's displacement as the filter predicts them for now. E is the
filter's when the searching starts, then moved on by the drive wires alone (and taken
from the filter again whenever a search finds it locked on): once a cycle's phase is
lost, the filter's own E takes up some of that cycle's motion. What a search finds:

* within RATE_CHANGE of the rate held: a measurement of the frequency (with the search's
  standard deviation), and the phase pulled PHASE_GAIN of the way to the one found;
* further off: a suspected change. The search starts again around the rate held (wrong
  finds cannot walk the grid to the half rate), keeping the newest CHANGE_SEEN of its
  window, which already shows the change, over periods of the rate it found. If the
  fresh window finds a change again, the frequency and the phase are set to what it
  found; if not, the suspicion lapses. Until a readout has timed the cycle or a search
  has found the filter locked on, its waveform was learned at a rate never confirmed: a
  confirmed change then also sends its coefficients back to their prior variances, to be
  relearned at the rate found (the phantom record's heart, 1.49 Hz against the 1.16 Hz
  start, with no readout at all).

The waveform a search looks for is the filter's own, as it was when the filter was last
locked on: while the phase is lost, the coefficients' random walk bends it.
"""
from __future__ import annotations

import math

import numpy as np

from .cycles import CYCLES, Cycle
from .ekf import TWO_PI, FourierEKF
from .rate_search import RateSearch

RATE_CHANGE = 0.05  # relative difference of a found rate that suggests a change
CHANGE_SEEN = 0.25  # the newest part of a window that shows a change when it is first suspected
PHASE_GAIN = 0.5    # share of the phase difference found that a search within RATE_CHANGE applies
LOCKED = 0.1        # rad: a phase found this near the filter's means the filter is locked on
# A confirmed change was found on a window that may still straddle it: its frequency
# starts with this many times the search's variance.
CHANGE_VARIANCE = 4.0


class StoppedReadouts:
    """The rates of the cycles whose readout is stopped, searched in the motion (module docstring).

    Parameters
    ----------
    harmonics : tuple
        (respiration, cardiac) harmonic counts per axis; a cycle with none is not searched.
    enabled : bool
        Whether to search at all (`rate_search`).
    """

    def __init__(self, harmonics: tuple[tuple[int, int, int], tuple[int, int, int]], enabled: bool) -> None:
        self.searches = [RateSearch(max(counts), dt=0.0) if enabled and any(counts) else None
                         for counts in harmonics]
        self._suspected = [False, False]  # a rate change awaits confirmation
        self._templates: list[np.ndarray | None] = [None, None]  # the waveform each search looks for
        self._E: np.ndarray | None = None  # E as the searches see it
        # whether the filter's waveform of each cycle was learned at a rate that a readout
        # gave (set by the estimator) or a search found it locked on: until then a change
        # found says it was not
        self.timed = [False, False]

    @property
    def idle(self) -> bool:
        resp, cardiac = self.searches
        return not ((resp is not None and resp.running) or (cardiac is not None and cardiac.running))

    def moved(self, displacement: np.ndarray) -> None:
        """The drive wires moved the front foot by this much (dead reckoning of E)."""
        if self._E is not None:
            self._E += displacement

    def step(self, ekf: FourierEKF, predicted: dict, position: np.ndarray, read: list[bool], dt: float,
             counts: bool) -> None:
        """One tracker sample for each cycle whose readout was not read (`read` per cycle);
        `predicted`: the estimator's outputs for now (R.*, C.*); `counts`: whether the sample
        is fit to search (not while the front foot moves)."""
        if self.idle:
            self._E = ekf.E.copy()
        E = self._E
        for cycle, search in zip(CYCLES, self.searches):
            if search is None:
                continue
            if read[cycle]:
                if search.running:
                    search.stop()
                continue
            if not search.running:
                search.dt = dt
                search.start(ekf.frequencies.omega[cycle] / TWO_PI)
                self._suspected[cycle] = False
                self._templates[cycle] = ekf.harmonic_amplitudes(cycle)
            other = "C." if cycle == Cycle.RESPIRATION else "R."  # the other cycle's displacement
            search.add([position[j] - E[j] - predicted[other + a] for j, a in enumerate("xyz")], counts)
            if search.due():
                self._judge(ekf, cycle, search)

    def _judge(self, ekf: FourierEKF, cycle: Cycle, search: RateSearch) -> None:
        frequencies = ekf.frequencies
        frequency = frequencies.omega[cycle] / TWO_PI
        found, relative_std, phase = search.estimate(self._templates[cycle])
        variance = (TWO_PI * relative_std * found) ** 2
        changed = abs(found / frequency - 1.0) > RATE_CHANGE
        if changed and self._suspected[cycle]:
            frequencies.reset(cycle, TWO_PI * found, CHANGE_VARIANCE * variance)
            ekf.phi[cycle] = phase  # the waveform where the samples put it
            if not self.timed[cycle]:
                # the waveform was learned at a rate never confirmed, now found wrong: its
                # coefficients followed a sliding phase, and their variance does not say so
                ekf.reopen(cycle)
        elif changed:
            self._suspected[cycle] = True
            search.start(frequency, keep=CHANGE_SEEN, window_rate=found)
            return
        else:
            frequencies.measure(cycle, TWO_PI * found, variance)
            lag = (phase - ekf.phi[cycle] + math.pi) % TWO_PI - math.pi
            ekf.phi[cycle] = (ekf.phi[cycle] + PHASE_GAIN * lag) % TWO_PI
            if abs(lag) < LOCKED:  # locked on: the filter's waveform and E are the ones to go by
                self.timed[cycle] = True
                self._templates[cycle] = ekf.harmonic_amplitudes(cycle)
                self._E = ekf.E.copy()
        self._suspected[cycle] = False
