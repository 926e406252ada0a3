"""Each cycle's rate from the tracked motion, fused with the rate readouts.

A `pitch.PitchTracker` per cycle searches the tracked position less the robot's travel,
y_k = z_k - T_k (the heart's tracker: less the filter's respiration R_k too, whose harmonics
would lie among the heart's lines), every 0.5 s, with T the front foot's displacement by the
drive wires alone (T <- T + dt Edot while the front foot is free): the tracker takes each
window's mean and trend out, so y needs no E, and the filter's E, which a misfitting model drags
with the heart, cannot bend the spectrum. The trackers search the heart's on 0.5-3.5 Hz over
8 s (its lines below 6 Hz, with the octave test), the breath's on 0.1-0.6 Hz over 20 s (lines below 1 Hz, no octave test, six agreeing searches before
the first estimate; searched only while the ventilator's readout is stopped, its window kept
throughout so that it is full when the readout stops). What the filter's
Fourier series takes as the cardiac fundamental f_c = w_c / 2 pi is the motion's: on a heart
whose motion repeats every two beats (a strong second harmonic, in vivo) that is half the beat
rate.

A pitch f of relative standard deviation p is fused into its cycle's (phi, w) filter
(`blocks.FrequencyBlock`):

* |f / f_w - 1| <= `pitch.change` (f_w = w / 2 pi): a measurement of w, H = [0 1], of variance
  r_p = (2 pi max(p, `pitch.precision`) f)^2; without a readout, one beyond CHANGE_SIGMAS
  standard deviations of the innovation of a pitch of the floor precision (nu^2 > CHANGE_SIGMAS^2 (P_w + (2 pi
  `pitch.precision` f)^2)) is a change of the rate: P_w is first widened by nu^2 (as a readout's
  change is caught, `FrequencyBlock.update`) and the pitch taken at that floor precision. A wide
  peak (the breath's, a few periods in its window) is an imprecise rate, but one that moves away
  from w moves w;
* further off: w is set to 2 pi f (variance (2 pi RESET_SPREAD f)^2, the heart's phase variance
  RESET_PHASE_VARIANCE) and the cycle's coefficients go back to their prior variances, their
  values kept (`FourierEKF.reopen`): they were learned at a wrong rate.

A heart-rate readout f_ecg stands for the fundamental f_ecg / k, with k the beats per motion
period: k = 2 once the pitch lies within BEAT_PAIR of f_ecg / 2, k = 1 once it lies within
BEAT_PAIR of f_ecg (or before any pitch), else k as it was; the readout then chooses the octave:
a pitch an octave from w is not fused. A change of k resets w to f_ecg / k as above. The readout is a measurement of w at every step; its variance is learned by covariance
matching against the motion: at each pitch f (variance r_p) the difference d = f_ecg / k - f has
E[d^2] = r + r_p for a readout of variance r, so

    r <- r + (INTERVAL / READOUT_TIME_CONSTANT) (d^2 - r_p - r)   (in rad2/s2, negative kept),

and the readout weighs at each step as r INTERVAL / dt (`FrequencyBlock.motion_disagreement`):
a reading repeated every step is one reading, as informative per pitch interval as one pitch,
at any sample rate. A readout the motion contradicts thus loses weight to the pitch; one it
confirms keeps the nominal variance (and the one learned from the readout's own innovations,
`FrequencyBlock.update`, whichever is larger). A readout that jumps by READOUT_JUMP from the last
is a change of the rate that the pitch's window shows only once the window has passed: for that
long the heart's pitch is neither fused nor compared with the readout.

heart_rate_est: with a readout, k w_c / 2 pi; without, once a pitch has come, the pitch averaged
in log (time constant RATE_TIME_CONSTANT: log f_s <- log f_s + (dt / tau) log(f / f_s), restarted
at an octave jump) times the beats per period, 2 where f_s is below `pitch.heart_min_rate` (a
beat pair: an assumption the motion alone cannot check), else 1; its standard deviation that
rate times max(2 p, `pitch.precision`), the peak's half-width at half its height: the spread of
the rates of the window's beats, which a heart that varies from beat to beat widens (p, a
quarter of the peak's full width, is the precision of the window's mean rate).
"""
from __future__ import annotations

import math

from .blocks import FrequencyBlock
from .cycles import CARDIAC, RESPIRATION
from .ekf import TWO_PI, FourierEKF
from .parameters import EstimatorParameters
from .pitch import INTERVAL, PitchTracker, octave_apart

RATE_TIME_CONSTANT = 2.0   # s: heart_rate_est's average of the pitch
BEAT_PAIR = 0.2            # a pitch this near half the readout makes the readout a beat pair
RESET_SPREAD = 0.02        # relative standard deviation of a rate reset to the pitch
RESET_PHASE_VARIANCE = 0.5  # rad2: the heart's phase variance after a reset (its waveform relearned)
CHANGE_SIGMAS = 1.5  # a pitch this many standard deviations from w is a change of the rate
READOUT_TIME_CONSTANT = 5.0  # s: of a readout's variance learned against the pitch
STEP_TOLERANCE = 1e-6  # relative: a sample step this near the trackers' is theirs
READOUT_JUMP = 0.1  # a readout this far (relative) from the last one is a rate change the pitch has yet to see


def cardiac_tracker() -> PitchTracker:
    return PitchTracker(low=0.5, high=3.5, window=8.0, min_window=4.0, top=6.0, subharmonic=0.5)


def respiration_tracker() -> PitchTracker:
    return PitchTracker(low=0.1, high=0.6, window=20.0, min_window=12.0, top=1.0, subharmonic=0.0, agree=6,
                        pad_bin=0.005)


class MotionRates:
    """The rates found in the motion and their fusion with the readouts (module docstring).

    Parameters
    ----------
    params : EstimatorParameters
        `rate_search` (and not the paper's filter) turns the search on; `pitch.*` its settings.
    """

    def __init__(self, params: EstimatorParameters) -> None:
        self.enabled = params.rate_search and params.noise_preset == 0
        self.change, self.precision = params.pitch_change, params.pitch_precision
        self.heart_min_rate = params.pitch_heart_min_rate
        self.trackers = (respiration_tracker(), cardiac_tracker())  # by Cycle
        self.beat_ratio = 1  # heart beats per period of the motion's fundamental (a readout's choice)
        self.smoothed = 0.0  # [Hz] the cardiac pitch averaged in log; 0 until a pitch has come
        self.travel = [0.0, 0.0, 0.0]  # [mm] T, the front foot's displacement by the drive wires
        self.disagreement = 0.0  # [rad2/s2] the heart-rate readout's variance learned against the pitch
        self.readout = 0.0  # [Hz] the last usable heart-rate readout, as the fundamental it stands for
        self.readout_ratio = 1  # the beats per period the last readout was taken with
        self.readout_jumped = 0.0  # [s] left until the pitch's window has passed a readout's jump
        self._read_rate, self._read_pitch = 0.0, None  # the readout and the pitch `fundamental` last took

    def fundamental(self, ekf: FourierEKF, heart_rate: float) -> float:
        """The cardiac fundamental [Hz] that a usable heart-rate readout stands for; a change of the
        beats per period resets the filter's rate to it."""
        pitch = self.trackers[CARDIAC].estimate
        if heart_rate == self._read_rate and pitch is self._read_pitch:
            return self.readout  # as at the last step: the same readout of the same pitch
        self._read_rate, self._read_pitch = heart_rate, pitch
        ratio = self.beat_ratio
        if pitch and abs(2.0 * pitch[0] / heart_rate - 1.0) < BEAT_PAIR:
            ratio = 2
        elif not pitch or abs(pitch[0] / heart_rate - 1.0) < BEAT_PAIR:
            ratio = 1
        if ratio != self.beat_ratio:
            self.beat_ratio = ratio
            self._reset(ekf, CARDIAC, heart_rate / ratio)
        fundamental = heart_rate / ratio
        if self.readout and abs(heart_rate / (self.readout * self.readout_ratio) - 1.0) > READOUT_JUMP:
            self.readout_jumped = self.trackers[CARDIAC].window
        self.readout, self.readout_ratio = fundamental, ratio
        return fundamental

    def moved(self, displacement: list[float]) -> None:
        """The drive wires moved the front foot by this much [mm] (T's dead reckoning)."""
        if self.enabled:
            travel = self.travel
            travel[0] += displacement[0]
            travel[1] += displacement[1]
            travel[2] += displacement[2]

    def step(self, ekf: FourierEKF, position: list[float], respiration: tuple[float, float, float],
             read: list[bool], dt: float) -> None:
        """One tracker position z with the sample step dt [s] and the filter's respiration R for it;
        `read`: each cycle's readout was used this step."""
        if not self.enabled:
            return
        if self.readout_jumped > 0.0:
            self.readout_jumped -= dt
        resp, cardiac = self.trackers
        if abs(dt - cardiac.dt) > STEP_TOLERANCE * dt:  # a host's steps differ by rounding: the same step
            cardiac.start(dt)
            resp.start(dt)
        (t0, t1, t2), (r0, r1, r2) = self.travel, respiration
        z0, z1, z2 = position[0] - t0, position[1] - t1, position[2] - t2
        # both trackers' blocks taken here (`PitchTracker.add`, inline): they share the stride
        block = resp.block
        block[0] += z0
        block[1] += z1
        block[2] += z2
        block = cardiac.block
        block[0] += z0 - r0
        block[1] += z1 - r1
        block[2] += z2 - r2
        cardiac.held = resp.held = held = cardiac.held + 1
        if held >= cardiac.stride:
            self._take_blocks(ekf, read, dt)

    def _take_blocks(self, ekf: FourierEKF, read: list[bool], dt: float) -> None:
        """The trackers' blocks into their windows, their searches where due, and the pitches found."""
        resp, cardiac = self.trackers
        taken = cardiac.take_block()
        if taken is not None:  # searched
            if taken:
                self._fuse(ekf, CARDIAC, *cardiac.estimate, read[CARDIAC], dt)
            if cardiac.estimate:
                self._smooth(cardiac.estimate[0], dt * cardiac.stride * cardiac.every)
        if resp.take_block(search=not read[RESPIRATION]):
            self._fuse(ekf, RESPIRATION, *resp.estimate, False, dt)

    def _smooth(self, f: float, interval: float) -> None:
        """The log average of the pitch, one search interval on (a first pitch, or an octave jump,
        starts it afresh)."""
        if not self.smoothed or octave_apart(f, self.smoothed):
            self.smoothed = f
        else:
            self.smoothed *= math.exp(min(1.0, interval / RATE_TIME_CONSTANT) * math.log(f / self.smoothed))

    def _fuse(self, ekf: FourierEKF, cycle: int, f: float, relative_std: float, read: bool, dt: float) -> None:
        frequencies = ekf.frequencies
        now = frequencies.omega[cycle] / TWO_PI
        if cycle == CARDIAC and read and (octave_apart(f, now) or self.readout_jumped > 0.0):
            return  # the readout has chosen the octave, or the pitch has yet to see its change
        variance = (TWO_PI * max(relative_std, self.precision) * f) ** 2
        if read:  # the heart's (the breath's pitch is searched only while its readout is stopped)
            self._learn_disagreement(frequencies, f, variance, dt)
        if abs(f / now - 1.0) > self.change:
            # the waveform learned at a rate this far off is kept, as the phase that timed it: it
            # is relearned only where it was learned before any pitch, or an octave away
            self._reset(ekf, cycle, f, reopen=octave_apart(f, now) or not frequencies.motion_measured[cycle])
        else:
            nu = TWO_PI * f - frequencies.omega[cycle]
            floor = (TWO_PI * self.precision * f) ** 2
            if not read and nu * nu > CHANGE_SIGMAS * CHANGE_SIGMAS * (frequencies.P[cycle] + floor):
                frequencies.P[cycle] += nu * nu  # a change of the rate
                variance = floor
            frequencies.measure(cycle, TWO_PI * f, variance)
        frequencies.motion_measured[cycle] = True

    def _learn_disagreement(self, frequencies: FrequencyBlock, f: float, variance: float, dt: float) -> None:
        """The heart-rate readout's variance from its difference with a pitch f [Hz] of the given
        variance [rad2/s2]."""
        d = TWO_PI * (self.readout - f)
        learned = self.disagreement = self.disagreement + INTERVAL / READOUT_TIME_CONSTANT * (d * d - variance - self.disagreement)
        frequencies.motion_disagreement[CARDIAC] = max(0.0, learned) * INTERVAL / dt

    @staticmethod
    def _reset(ekf: FourierEKF, cycle: int, f: float, reopen: bool = True) -> None:
        """w set to 2 pi f and, where `reopen`, the cycle's coefficients back to their prior variances."""
        frequencies = ekf.frequencies
        frequencies.reset(cycle, TWO_PI * f, (TWO_PI * RESET_SPREAD * f) ** 2)
        if frequencies.follows_motion(cycle):
            frequencies.phase_variance[cycle] = RESET_PHASE_VARIANCE
        if reopen:
            ekf.reopen(cycle)

    @property
    def pitched(self) -> bool:
        """Whether a cardiac pitch has come."""
        return self.trackers[CARDIAC].estimate is not None

    def heart_rate(self, fundamental: float, read: bool) -> float:
        """heart_rate_est [Hz] from the filter's cardiac fundamental and whether a readout was used."""
        if read or not self.smoothed:
            return self.beat_ratio * fundamental
        return 2.0 * self.smoothed if self.smoothed < self.heart_min_rate else self.smoothed

    def heart_rate_std(self, fundamental_std: float, read: bool) -> float:
        """heart_rate_std [Hz] of `heart_rate` (the filter's fundamental's standard deviation given)."""
        if read or not self.smoothed:
            return self.beat_ratio * fundamental_std
        f = self.heart_rate(0.0, False)
        return f * max(2.0 * self.trackers[CARDIAC].estimate[1], self.precision)
