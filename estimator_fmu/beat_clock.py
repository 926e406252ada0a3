"""The heart's physiological phase from the ECG's R waves: a clock reset at each beat.

The cardiac phase theta_c is 0 at end-diastole, which follows the R wave by the
electromechanical delay d, and runs uniformly in time over the beat to the next
end-diastole (the plant's truth, plant_fmu.cycles). An R wave is exact timing (within a
communication step), so the clock restarts at R + d and runs at 1 / L, L the beat's
predicted length; once the next R wave arrives, the d left of the beat is known exactly
(theta = 1 - (d - since) / L with the completed R-R interval L).

The beat's length is predicted from the recent normal beats (measured on the test bed:
the motion's own timing of the beat, the Fourier phase or the filter's rate, predicts it
worse than the beats' mean, docs/estimator-adaptive.md):

* their mean mu and spread sd over the last WINDOW beats, a beat more than OUTLIER off
  their median being ectopic (left out);
* the beat-to-beat correlation rho, learned from the same beats: the next is
  mu + rho (L_last - mu) (a heart whose beats are independent learns rho near 0);
* after a premature beat, the compensatory pause: the two together last two normal beats.

While the next R wave has not come, the beat is known to be longer than the time since
this one: the length used is the median of the prediction given that (a normal
distribution truncated below), so that a long beat's phase approaches 1 but does not wrap.
An R wave sooner than REFRACTORY of the predicted beat is no beat (a T wave or an artefact).
CHANGE_RUN beats in a row beyond OUTLIER on one side (on a steady heart, beyond CHANGE_SPREADS
of its beats' spread and at least CHANGE_FLOOR, where that is less) are a new rhythm (a step
of the rate): the older beats are dropped.
Until the first R-R interval is measured, the heart-rate readout gives the beat's length.
`live` says whether the clock is usable: an R wave seen, the detection valid, and the last
R wave within STALE beats.
"""
from __future__ import annotations

import math
from statistics import NormalDist
from typing import NamedTuple

WINDOW = 32        # normal beats the prediction is learned from
FIRST_SPREAD = 0.1  # relative spread of a beat's length before the beats have shown theirs
PRIOR_BEATS = 4    # beats that FIRST_SPREAD counts for in the first beats' spread
OUTLIER = 0.2      # relative deviation from the median beyond which a beat is not normal
MAX_CORRELATION = 0.9
MIN_SPREAD = 0.01  # relative: the spread of the predicted length stays above this
REFRACTORY = 0.5   # of the predicted beat: an R wave sooner is rejected
STALE = 2.5        # predicted beats without an R wave after which the clock is not used
CHANGE_RUN = 3     # beats in a row off the normal ones, on one side, that make a new rhythm
CHANGE_SPREADS = 4.0  # how far off (in the normal beats' spread) they are, if less than OUTLIER,
CHANGE_FLOOR = 0.05   # and at least this (relative): a steady heart's beats differ by its sampling
_NORMAL = NormalDist()


class ClockReading(NamedTuple):
    """What the beat clock says at the output."""
    phase: float   # theta_c [cycle fraction]
    rate: float    # the current beat's rate [Hz] (`BeatClock.rate_and_spread`)
    spread: float  # the relative spread of its length [1]


class BeatClock:
    """The physiological cardiac phase from R waves (`step` each sample, then `phase`).

    Parameters
    ----------
    delay : float
        The electromechanical delay from the R wave to end-diastole [s].
    """

    def __init__(self, delay: float) -> None:
        self.delay = delay          # R wave to end-diastole [s]
        self.lengths: list[float] = []  # recent R-R intervals [s], oldest first
        self.since = math.inf       # time from the last R wave to the output [s]
        self.last_length = 0.0      # the last completed R-R interval [s]
        self.predicted = 0.0        # this beat's predicted length [s]
        self.spread = 0.0           # its standard deviation [s]
        self.last_level = False
        self.valid = False

    @property
    def live(self) -> bool:
        return self.valid and self.predicted > 0.0 and self.since < STALE * self.predicted

    def step(self, level: bool, valid: bool, dt: float, lag: float, readout: float = 0.0) -> None:
        """One sample of the R-wave signal (true for the step in which an R wave happened);
        the output that follows is `lag` after the sample. `readout`: the heart-rate readout
        [Hz] (0 if none), the beat's length until an R-R interval is measured."""
        self.since += dt
        if not self.lengths and readout > 0.0:
            self.predicted, self.spread = 1.0 / readout, FIRST_SPREAD / readout
        rising = valid and level and not self.last_level
        self.last_level, self.valid = (level if valid else False), valid
        if not rising:
            return
        since = lag + 0.5 * dt  # the R wave happened half a step before the sample, on average
        length = self.since - since
        if math.isfinite(length) and self.lengths and length < REFRACTORY * self.predicted:
            return  # no beat: too soon after the last one
        self.since = since
        if math.isfinite(length):
            self._learn(length)

    def _learn(self, length: float) -> None:
        self.last_length = length
        self.lengths = (self.lengths + [length])[-WINDOW:]
        if _changed(self.lengths):  # the rhythm changed: only its new beats say what comes next
            self.lengths = self.lengths[-CHANGE_RUN:]
        normal = _normal(self.lengths)
        mu = sum(normal) / len(normal)
        squares = sum((x - mu) ** 2 for x in normal)
        var = squares / max(len(normal) - 1, 1)
        # few beats say little of the spread: FIRST_SPREAD counts as PRIOR_BEATS beats at first,
        # fading out over WINDOW / 2 beats
        prior = PRIOR_BEATS * max(0.0, 1.0 - 2.0 * len(normal) / WINDOW)
        spread_sq = (squares + prior * (FIRST_SPREAD * mu) ** 2) / (len(normal) - 1 + prior)
        self.spread = max(math.sqrt(spread_sq), MIN_SPREAD * mu)
        if length < (1.0 - OUTLIER) * mu:  # premature: a compensatory pause follows
            self.predicted = max(2.0 * mu - length, mu)
        else:
            rho = _correlation(self.lengths, mu, var)
            self.predicted = mu + rho * (length - mu) if abs(length / mu - 1.0) < OUTLIER else mu

    def length(self, elapsed: float) -> float:
        """The beat's length given that it lasts beyond `elapsed` since its R wave: the median
        of the prediction (normal: predicted, spread) truncated below there."""
        mu, sd = self.predicted, self.spread
        z = (elapsed - mu) / sd
        if z < -3.0:
            return mu
        if z > 5.0:  # far in the tail: the rest is nearly exponential, of rate z / sd
            return elapsed + math.log(2.0) * sd / z
        below = _NORMAL.cdf(z)
        return mu + sd * _NORMAL.inv_cdf(below + 0.5 * (1.0 - below))

    def phase(self, ahead: float = 0.0, lag: float = 0.0) -> float:
        """theta_c at the output (`ahead` later), the R waves seen up to `lag` before it."""
        since = self.since + ahead
        if since < self.delay:  # the last beat's end, whose length is known (after one interval)
            return (1.0 + (since - self.delay) / (self.last_length or self.predicted)) % 1.0
        return ((since - self.delay) / self.length(since - ahead - lag)) % 1.0

    def reading(self, lag: float) -> ClockReading:
        """The phase at the output, the R waves seen up to `lag` before it, with the current beat's
        rate and spread."""
        rate, spread = self.rate_and_spread()
        return ClockReading(self.phase(lag=lag), rate, spread)

    def rate(self) -> float:
        """The rate [Hz] of the beat that `phase` is in: the last completed one, whose length
        is known, until its end-diastole (the electromechanical delay after this R wave), then
        this one's: 1 / its predicted length, or the time since its R wave once it outlasts that."""
        if self.since < self.delay and self.last_length:
            return 1.0 / self.last_length
        return 1.0 / max(self.predicted, self.since)

    def rate_and_spread(self) -> tuple[float, float]:
        """The current beat's rate [Hz] and the relative spread of its predicted length (its
        standard deviation relative to it; a beat that already runs past its prediction adds how
        far: its end is then less certain than the spread says), from one evaluation of its length."""
        length = self.length(self.since)
        spread = (self.spread + length - self.predicted) / length if length > self.predicted else self.spread / self.predicted
        return 1.0 / length, spread


def _normal(lengths: list[float]) -> list[float]:
    """The beats within OUTLIER of the median (all of them while there are few)."""
    if len(lengths) < 3:
        return lengths
    median = sorted(lengths)[len(lengths) // 2]
    return [x for x in lengths if abs(x / median - 1.0) < OUTLIER]


def _changed(lengths: list[float]) -> bool:
    """Whether the last CHANGE_RUN beats all lie beyond OUTLIER of the others' median on the
    same side (or CHANGE_SPREADS of the others' spread, not less than CHANGE_FLOOR, where that
    is less: a steady heart's step of its rate), and within as much of each other (the beat in
    which the rate changed is not yet one of the new rhythm): a new rhythm (a premature beat and
    its pause lie on either side)."""
    if len(lengths) < 2 * CHANGE_RUN:
        return False
    earlier, run = lengths[:-CHANGE_RUN], lengths[-CHANGE_RUN:]
    median = sorted(earlier)[len(earlier) // 2]
    normal = [x / median for x in _normal(earlier)]  # relative to the median
    mean = sum(normal) / len(normal)
    sd = math.sqrt(sum((x - mean) ** 2 for x in normal) / max(len(normal) - 1, 1))
    off = min(OUTLIER, max(CHANGE_SPREADS * sd, CHANGE_FLOOR))
    offs = [x / median - 1.0 for x in run]
    same_side = all(o > off for o in offs) or all(o < -off for o in offs)
    return same_side and max(run) < (1.0 + off) * min(run)


def _correlation(lengths: list[float], mu: float, var: float) -> float:
    """Lag-1 correlation of successive normal beats, clipped to [0, MAX_CORRELATION]."""
    pairs = [(a - mu) * (b - mu) for a, b in zip(lengths, lengths[1:])
             if abs(a / mu - 1.0) < OUTLIER and abs(b / mu - 1.0) < OUTLIER]
    if len(pairs) < 4 or var <= 0.0:
        return 0.0
    return min(max(sum(pairs) / len(pairs) / var, 0.0), MAX_CORRELATION)
