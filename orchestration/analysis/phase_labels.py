"""The true phases of a record labelled from its track alone, as the paper labelled its trials
(section III-D): the track filtered without phase lag (scipy.signal.filtfilt), end-expiration
and end-diastole picked from the filtered motion, the phases interpolated between them.

On the axis the phases are read from (y, the paper's IS axis and the estimator's
`phase_axis`), the Shechter phases of the motion are

- respiration: the motion low-passed below the heartbeat; its maxima are end-expiration
  (theta_r = 0, the slide's s = cos(pi theta_r) at +1), its minima end-inspiration
  (theta_r = +-1); theta_r runs 0 -> 1 from end-expiration to end-inspiration (inspiration)
  and -1 -> 0 back to end-expiration, linearly in time within each;
- cardiac: the motion band-passed about the heartbeat's fundamental (the respiration and
  the higher harmonics and the sensor noise removed); its maxima are end-diastole
  (theta_c = 0: the fundamental of the heartbeat on y peaks there), theta_c runs 0 -> 1
  linearly from one end-diastole to the next.

The slide's waveform is a cosine in time at I:E 1:1 (the phantom's); at another ratio its
low-passed extremes move off end-expiration and end-inspiration (by about 2 % of a breath at
1:2). The rates, where not given, are the track's spectral peaks. Samples before the first and
after the last picked event have no label (nan).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

RESPIRATION_BAND = (0.1, 0.7)  # Hz: where the respiration rate is looked for
CARDIAC_BAND = (1.0, 3.0)  # Hz: where the heart rate is looked for (above the in vivo record's breath harmonics, 5 x 0.17 Hz)
# Butterworth orders (filtfilt doubles each, with no phase lag) and the cardiac band-pass in
# multiples of the heart rate: narrow, since the tracker's noise (1.4 mm on the test bed) is of
# the heartbeat's size (2 mm peak to peak) and each end-diastole is picked from one beat
RESPIRATION_ORDER = 4
CARDIAC_ORDER = 2
FUNDAMENTAL_BAND = (0.9, 1.1)


@dataclass(frozen=True)
class PhaseLabels:
    resp_phase: np.ndarray  # Shechter respiration phase, -1..1, nan where unlabelled
    cardiac_phase: np.ndarray  # Shechter cardiac phase, 0..1, nan where unlabelled
    resp_rate: float  # Hz, the rate the filters were set to
    heart_rate: float  # Hz
    end_expiration: np.ndarray  # sample indices picked
    end_diastole: np.ndarray


def dominant_rate(x: np.ndarray, fs: float, band: tuple[float, float]) -> float:
    """The frequency [Hz] of the largest peak of the signal's power spectrum within `band`."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = 1 << int(np.ceil(np.log2(max(len(x), 8) * 8)))  # zero-padded: a fine frequency grid
    power = np.abs(np.fft.rfft(x * np.hanning(len(x)), n)) ** 2
    freq = np.fft.rfftfreq(n, 1.0 / fs)
    inside = (freq >= band[0]) & (freq <= band[1])
    if not inside.any():
        raise ValueError(f"no frequency of the record lies in {band[0]}-{band[1]} Hz")
    return float(freq[inside][np.argmax(power[inside])])


def zero_phase(x: np.ndarray, fs: float, cutoff, btype: str, order: int) -> np.ndarray:
    """The signal through a Butterworth filter forwards and backwards: no phase lag."""
    b, a = signal.butter(order, np.asarray(cutoff) / (fs / 2.0), btype=btype)
    return signal.filtfilt(b, a, x)


def maxima(x: np.ndarray, fs: float, rate: float) -> np.ndarray:
    """Indices of the cycle maxima: peaks at least 0.7 of a cycle apart."""
    peaks, _ = signal.find_peaks(x, distance=max(1, int(0.7 * fs / rate)))
    return peaks


def interpolate(n: int, events: np.ndarray, start: float, end: float) -> np.ndarray:
    """A phase rising linearly from `start` at each event to `end` at the next; nan outside."""
    phase = np.full(n, np.nan)
    for a, b in zip(events[:-1], events[1:]):
        phase[a:b] = start + (end - start) * np.arange(b - a) / (b - a)
    return phase


def respiration_labels(x: np.ndarray, fs: float, resp_rate: float, heart_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta_r per sample, end-expiration indices) from the motion on the phase axis."""
    slow = zero_phase(x, fs, np.sqrt(resp_rate * heart_rate), "lowpass", RESPIRATION_ORDER)
    expiration_ends, inspiration_ends = maxima(slow, fs, resp_rate), maxima(-slow, fs, resp_rate)
    phase = np.full(len(x), np.nan)
    events = sorted([(i, 0) for i in expiration_ends] + [(i, 1) for i in inspiration_ends])
    for (a, kind_a), (b, kind_b) in zip(events[:-1], events[1:]):
        if kind_a == kind_b:
            continue  # two extremes of one kind in a row: the half-cycle between is not labelled
        start = 0.0 if kind_a == 0 else -1.0  # from end-expiration, inspiration; else expiration
        phase[a:b] = start + np.arange(b - a) / (b - a)
    return phase, expiration_ends


def cardiac_labels(x: np.ndarray, fs: float, resp_rate: float, heart_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta_c per sample, end-diastole indices) from the motion on the phase axis."""
    low, high = (heart_rate * f for f in FUNDAMENTAL_BAND)
    beat = zero_phase(x, fs, (max(low, np.sqrt(resp_rate * heart_rate)), min(high, 0.45 * fs)), "bandpass", CARDIAC_ORDER)
    diastole_ends = maxima(beat, fs, heart_rate)
    return interpolate(len(x), diastole_ends, 0.0, 1.0), diastole_ends


def label(t: np.ndarray, x: np.ndarray, resp_rate: float | None = None, heart_rate: float | None = None) -> PhaseLabels:
    """The Shechter phases of the motion `x` (the track on the phase axis) sampled at times `t`."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    resp_rate = dominant_rate(x, fs, RESPIRATION_BAND) if resp_rate is None else resp_rate
    heart_rate = dominant_rate(x, fs, CARDIAC_BAND) if heart_rate is None else heart_rate
    if not (0.0 < resp_rate < heart_rate < 0.45 * fs):
        raise ValueError(f"cannot label: rates {resp_rate:g} Hz (respiration) and {heart_rate:g} Hz (heart) "
                         f"must be positive, in that order, and below the sampling's {0.45 * fs:g} Hz")
    if t[-1] - t[0] < 2.0 / resp_rate:
        raise ValueError(f"cannot label: the record's {t[-1] - t[0]:g} s is shorter than two breaths")
    resp, expiration_ends = respiration_labels(x, fs, resp_rate, heart_rate)
    cardiac, diastole_ends = cardiac_labels(x, fs, resp_rate, heart_rate)
    return PhaseLabels(resp, cardiac, resp_rate, heart_rate, expiration_ends, diastole_ends)
