"""The filter HeartLander used before the EKF (paper section III-C), as the baseline.

A third-order Chebyshev type II low-pass with 20 dB of attenuation from 1.0 Hz removes
the heartbeat; two second-order IIR notches at the first and second respiration
harmonics (0.25 and 0.5 Hz) remove the breathing. It runs causally, sample by sample
as it would on the robot, on the tracker positions. The notches' quality factor is not
given in the paper; Q = 2 is used.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

NOTCH_Q = 2.0


def design(sample_rate: float, respiration_rate: float = 0.25) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cascade's (b, a) sections: the low-pass, then the two notches."""
    sections = [signal.cheby2(3, 20.0, 1.0, btype="low", fs=sample_rate)]
    for harmonic in (1, 2):
        sections.append(signal.iirnotch(harmonic * respiration_rate, NOTCH_Q, fs=sample_rate))
    return sections


def apply(samples: np.ndarray, sample_rate: float, respiration_rate: float = 0.25) -> np.ndarray:
    """Filter each column of `samples` causally, each section started at rest on the first sample."""
    out = np.array(samples, dtype=float, copy=True)
    for b, a in design(sample_rate, respiration_rate):
        zi = signal.lfilter_zi(b, a)
        out = np.column_stack([signal.lfilter(b, a, column, zi=zi * column[0])[0] for column in out.T])
    return out
