"""The rate of a cycle whose readout has stopped, searched in the tracked motion.

While the ventilator or the ECG reads a rate, the filter takes the cycle's frequency from
it (eq. 8): the position measurements reach the frequency only through the O(dt)
Jacobian that the filter drops (estimator_fmu.ekf). Once a readout stops, a change of the
rate shows only as a drift of the cycle's phase, which the Fourier coefficients follow
slowly and the frequency not at all. This search stands in for the readout. It keeps
the last few periods of the cycle's own motion as the filter separates it,

    y_k = z_k - E_k - (the other cycle's displacement)_k,

and scores candidate frequencies f by how well the cycle's waveform, as the filter's
own coefficients draw it, fits the window at that rate: with the waveform on axis j
written sum_h Re(A_jh e^(i h theta)), A_jh = d_jh - i c_jh, its correlation with y at
rate f and starting phase theta_0 is

    S(f, theta_0) = Re sum_h e^(i h theta_0) Z_h(f),   Z_h(f) = sum_j A_jh conj(X_jh(f)),
    X_jh(f) = sum_k y_jk exp(-2 pi i h f k dt),

and the score of f is its largest value over theta_0. The best theta_0 also gives the
cycle's phase now, theta_0 + 2 pi f (m - 1) dt at the newest of m samples, in the
filter's own phase convention (that of its coefficients). Summing the harmonics and the axes
coherently, with the phases the waveform gives them, uses all of the heartbeat's
shape (a fifth of its power and more lies above its fundamental).

The grid is logarithmic, within a factor `SPAN` of the rate at the start (which keeps
the half rate, whose even harmonics are the rate's own, out of reach); the peak is
interpolated on it. The Fourier basis is computed once per start, so a search costs
one (3, window) by (window, 2 grid H) product.
"""
from __future__ import annotations

import math

import numpy as np

SPAN = 1.45            # the grid covers f0 / SPAN .. f0 * SPAN
RESOLUTION = 0.01      # relative spacing of the grid
PERIODS = 4.0          # window length, in periods of the rate at the start
PRECISION = 0.01       # relative standard deviation of the rate found on a window
INTERVAL = 0.1         # s between searches
PHASES = 64            # starting phases tried


class RateSearch:
    """A cycle's rate found in the tracked motion (module docstring).

    Parameters
    ----------
    harmonics : int
        Harmonics of the cycle's waveform fitted (at least one).
    dt : float
        The sample step [s].
    """

    def __init__(self, harmonics: int, dt: float) -> None:
        self.harmonics = max(1, harmonics)
        self.dt = dt
        self.running = False

    def start(self, frequency: float, keep: float = 0.0, window_rate: float | None = None) -> None:
        """Begin a search around `frequency` [Hz], keeping the newest `keep` of the window,
        with a window of PERIODS periods of `window_rate` (default: `frequency`)."""
        kept = self.recent(keep) if self.running and keep > 0.0 else np.zeros((0, 4))
        self.build(frequency, max(8, int(round(PERIODS / ((window_rate or frequency) * self.dt)))))
        self._buffer = np.zeros((self.window, 4))  # y (3) and whether the sample counts
        kept = kept[-self.window:]
        self._buffer[:len(kept)] = kept
        self._count = len(kept)
        self._since = 0
        self.running = True

    def build(self, frequency: float, window: int) -> None:
        """The grid around `frequency` [Hz] and the Fourier basis of a window of `window` samples."""
        self.frequency = frequency
        n = int(round(math.log(SPAN) / RESOLUTION))
        self.grid = frequency * np.exp(RESOLUTION * np.arange(-n, n + 1))
        self.window = window
        h = np.arange(1, self.harmonics + 1)
        lines = np.outer(self.grid, h).ravel()  # (grid x H,)
        angles = 2.0 * math.pi * self.dt * np.outer(np.arange(self.window), lines)  # (window, grid x H)
        # exp(-i angle) as two real blocks: one real product instead of a slow complex-by-real one
        self._basis = np.ascontiguousarray(np.hstack((np.cos(angles), -np.sin(angles))))
        theta = np.linspace(0.0, 2.0 * math.pi, PHASES, endpoint=False)
        self._turns = np.exp(1j * np.outer(h, theta))  # (H, PHASES): e^(i h theta_0)
        self._every = max(1, int(round(INTERVAL / self.dt)))

    def recent(self, fraction: float) -> np.ndarray:
        """The newest samples (y and whether each counts), a fraction of the window, oldest first."""
        m = min(self._count, int(fraction * self.window))
        start = self._count % self.window
        return np.concatenate((self._buffer[start:], self._buffer[:start]))[self.window - m:] if m else np.zeros((0, 4))

    def stop(self) -> None:
        self.running = False
        self._basis = self._buffer = None

    def add(self, y: list[float], counts: bool = True) -> None:
        """The next sample; one that does not count (taken while the robot moves, when E is
        least certain) keeps its place in time with zero weight."""
        row = self._buffer[self._count % self.window]
        row[:3] = y
        row[3] = 1.0 if counts else 0.0
        self._count += 1
        self._since += 1

    def due(self) -> bool:
        """A full window and INTERVAL since the last search."""
        return self._count >= self.window and self._since >= self._every

    def estimate(self, amplitudes: np.ndarray) -> tuple[float, float, float]:
        """The rate [Hz] at which the waveform of complex harmonic amplitudes (3, H) fits the
        window best, its relative standard deviation, and the cycle's phase [rad] at the
        newest sample."""
        self._since = 0
        samples = self.recent(1.0)  # the full window (due), oldest first
        weight = samples[:, 3:]
        if not weight.any():
            weight = np.ones_like(weight)
        y = samples[:, :3]
        y = (y - (weight * y).sum(axis=0) / weight.sum()) * weight
        real, imaginary = np.split(y.T @ self._basis, 2, axis=1)  # (3, grid x H) each
        X = (real + 1j * imaginary).reshape(3, len(self.grid), self.harmonics)
        Z = (X.conj() * amplitudes[:, None, :]).sum(axis=0)  # (grid, H)
        fits = (Z @ self._turns).real  # (grid, PHASES)
        score = fits.max(axis=1)
        i = int(np.argmax(score))
        offset = _vertex(*score[i - 1:i + 2]) if 0 < i < len(score) - 1 else 0.0
        frequency = float(self.grid[i] * math.exp(offset * RESOLUTION))
        j = int(np.argmax(fits[i]))  # the phases wrap around: no edge
        theta_0 = (j + _vertex(fits[i, j - 1], fits[i, j], fits[i, (j + 1) % PHASES])) * 2.0 * math.pi / PHASES
        phase = (theta_0 + 2.0 * math.pi * frequency * (len(samples) - 1) * self.dt) % (2.0 * math.pi)
        return frequency, PRECISION, phase


def _vertex(a: float, b: float, c: float) -> float:
    """Offset, in grid steps from b, of the peak of the parabola through three equally
    spaced values around a maximum b (0 where they do not bend down)."""
    curvature = a - 2.0 * b + c
    return 0.5 * (a - c) / curvature if curvature < 0.0 else 0.0
