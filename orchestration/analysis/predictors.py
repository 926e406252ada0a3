"""Reference predictors of a recorded track, fitted on its first part and scored on the rest.

Each `*_one_frame` function takes a (N, 3) track and the index where its scored part starts,
and returns the predictions of frames split..N-1, each from the frames before it (the
Fourier fit from the fitted part only):
* hold: the last frame;
* AR(p): per axis, x_k = c + sum_i a_i x_(k-i), least squares on the fitted part;
* Fourier: a batch least-squares fit of a constant plus Hr respiration and Hc cardiac
  harmonics, with both frequencies fitted (the cardiac one from the periodogram's peak, the
  respiration one on a grid, then both by Nelder-Mead on the residual), extrapolated in time.

Leads: a prediction of frame k made from frames 0..k-L is L frames past the last frame seen
(L = 1: one frame ahead). `hold_lead` and `ar_direct` give every row k of such a prediction,
`from_replay` puts a replay's outputs in that layout, and `lead_rms` scores it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

RESPIRATION_BAND = (0.15, 0.45)  # Hz, searched for the respiration fundamental
CARDIAC_BAND = (1.0, 2.0)        # Hz


def rms3(error: np.ndarray) -> float:
    """3-D RMS [mm] of (N, 3) errors: sqrt(mean |e|^2)."""
    return float(np.sqrt(np.mean(np.sum(np.asarray(error) ** 2, axis=1))))


def split_index(n: int, fitted: float = 0.8) -> int:
    """The first scored frame when the first `fitted` share of n frames is the fitted part."""
    return int(round(fitted * n))


def hold_one_frame(track: np.ndarray, split: int) -> np.ndarray:
    return track[split - 1:-1]


def ar_one_frame(track: np.ndarray, split: int, order: int = 12) -> np.ndarray:
    return ar_direct(track, 1, split, order)[split:]


@dataclass(frozen=True)
class FourierFit:
    respiration_hz: float
    cardiac_hz: float
    harmonics: tuple[int, int]
    coefficients: np.ndarray  # (1 + 2 Hr + 2 Hc, 3)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return fourier_design(t, self.respiration_hz, self.cardiac_hz, *self.harmonics) @ self.coefficients


def fourier_design(t: np.ndarray, respiration_hz: float, cardiac_hz: float, hr: int, hc: int) -> np.ndarray:
    columns = [np.ones_like(t)]
    for f, count in ((respiration_hz, hr), (cardiac_hz, hc)):
        for h in range(1, count + 1):
            angle = 2.0 * np.pi * h * f * t
            columns += [np.sin(angle), np.cos(angle)]
    return np.column_stack(columns)


def fit_fourier(t: np.ndarray, track: np.ndarray, hr: int = 3, hc: int = 5) -> FourierFit:
    """Least squares over both frequencies (shared by the three axes) and the coefficients."""
    def residual(frequencies) -> float:
        design = fourier_design(t, *frequencies, hr, hc)
        return float(np.sum((track - design @ normal_solve(design, track)) ** 2))
    cardiac = periodogram_peak(t, track, CARDIAC_BAND)
    start = min((residual((fr, cardiac)), fr, cardiac) for fr in np.arange(*RESPIRATION_BAND, 0.01))[1:]
    best = minimize(residual, start, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-12})
    fr, fc = (float(v) for v in best.x)
    coefficients = normal_solve(fourier_design(t, fr, fc, hr, hc), track)
    return FourierFit(fr, fc, (hr, hc), coefficients)


def normal_solve(design: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations, the products by einsum: the Fourier columns are
    nearly orthogonal, and a threaded BLAS on a busy machine costs a hundred times more for
    these small products than the loops do."""
    gram = np.einsum("ki,kj->ij", design, design)
    return np.linalg.solve(gram, np.einsum("ki,kj->ij", design, targets))


def periodogram_peak(t: np.ndarray, track: np.ndarray, band: tuple[float, float]) -> float:
    """The frequency [Hz] of the largest peak of the summed axes' periodogram inside a band
    (zero-padded eightfold)."""
    n = 8 * len(t)
    power = np.sum(np.abs(np.fft.rfft(track - track.mean(axis=0), n=n, axis=0)) ** 2, axis=1)
    frequencies = np.fft.rfftfreq(n, float(np.median(np.diff(t))))
    inside = (frequencies >= band[0]) & (frequencies <= band[1])
    return float(frequencies[inside][np.argmax(power[inside])])


def fourier_one_frame(t: np.ndarray, track: np.ndarray, split: int, hr: int = 3, hc: int = 5) -> np.ndarray:
    return fit_fourier(t[:split], track[:split], hr, hc)(t[split:])


def fourier_residual(t: np.ndarray, track: np.ndarray, hr: int = 3, hc: int = 5) -> float:
    """3-D RMS [mm] of the whole record about its own batch fit."""
    return rms3(track - fit_fourier(t, track, hr, hc)(t))


def ahead_error(t: np.ndarray, track: np.ndarray, prediction: np.ndarray, horizon: float, start: int) -> float:
    """3-D RMS of a prediction made at t_k (row k) against the record at t_k + horizon, over the
    rows from `start` whose target lies inside the record. Between frames the record is
    interpolated linearly, which averages two frames' noise: a horizon that is a whole number
    of frames is scored against the frame itself."""
    rows = np.arange(start, len(t))
    rows = rows[t[rows] + horizon <= t[-1] + 1e-9]
    target = np.column_stack([np.interp(t[rows] + horizon, t, track[:, j]) for j in range(3)])
    return rms3(prediction[rows] - target)


def hold_lead(track: np.ndarray, lead: int) -> np.ndarray:
    """Row k: frame k - lead (the first rows hold frame 0)."""
    out = np.empty_like(np.asarray(track, dtype=float))
    out[lead:] = track[:-lead]
    out[:lead] = track[0]
    return out


def ar_direct(track: np.ndarray, lead: int, split: int, order: int = 12) -> np.ndarray:
    """AR(order) fitted directly for the lead, per axis: row k is c + sum_i a_i x_(k-lead-i),
    least squares on the targets k < split (rows before the first full history hold frame 0).
    At lead 1 it is `ar_one_frame`."""
    track = np.asarray(track, dtype=float)
    n, first = len(track), lead + order - 1
    out = np.tile(track[0], (n, 1))
    for j, x in enumerate(track.T):
        rows = np.column_stack([x[first - lead - i:n - lead - i] for i in range(order)] + [np.ones(n - first)])
        fitted = np.arange(first, n) < split
        coefficients, *_ = np.linalg.lstsq(rows[fitted], x[first:][fitted], rcond=None)
        out[first:, j] = rows @ coefficients
    return out


def from_replay(outputs: np.ndarray, lead: int) -> np.ndarray:
    """A replay's outputs as predictions by lead: replay row k has seen frames up to k - 1, so
    an output `lead - 1` frames ahead of its row (F at lead 1, F_ahead at a horizon of lead - 1
    frames) in row k predicts frame k + lead - 1. Row k of the result predicts frame k (NaN
    where no row did)."""
    outputs = np.asarray(outputs, dtype=float)
    out = np.full_like(outputs, np.nan)
    out[lead - 1:] = outputs[:len(outputs) - lead + 1]
    return out


def lead_rms(track: np.ndarray, prediction: np.ndarray, split: int) -> float:
    """3-D RMS of the predictions of frames split..N-1 (rows in the layout of `hold_lead`)."""
    return rms3(np.asarray(prediction)[split:] - np.asarray(track)[split:])
