"""A cycle's rate from the motion alone, at any sample rate: a harmonic-sum pitch tracker with a
subharmonic check (the robust pitch trackers' test of a candidate against its half and its double).

Over the last `window` seconds of the three axes y_k (each less its mean and its linear trend),
the power of candidate line f is P(f) = sum_j |sum_k w_k y_jk e^(-2 pi i f t_k)|^2 (w a Hann taper),
evaluated at the frequencies asked, so the sample step is only a constant of the sums. The score
of a candidate fundamental f is the harmonic sum

    S(f) = sum_{h=1..H(f)} P(h f) / sum_{h=1..H(f)} 1,   H(f) = the harmonics below `top` Hz,

(a mean over the harmonics, not a sum, so that f / 2, which has every line of f among its own,
does not win by counting more lines). The best candidate f* of the grid is then checked against
its neighbours an octave away, as subharmonic-to-harmonic-ratio trackers do:

* its half f*/2 wins when the half's odd lines (f*/2, 3 f*/2, ...), which f* does not explain,
  hold more than `subharmonic` of the power of f*'s own lines: the motion repeats over two of f*'s
  periods;
* its double 2 f* wins when f*'s odd lines hold less than `subharmonic` of the power of its even
  ones (2 f*, 4 f*, ...): f* is then a subharmonic of the motion.

Both tests compare powers measured on the same window, so they do not depend on the sample rate,
the amplitude or the noise level. `rate()` returns the pitch (the motion's fundamental) and a
relative precision from the peak's width.
"""
from __future__ import annotations

import math

import numpy as np

LOW, HIGH = 0.5, 3.5        # Hz: the candidates of the cardiac search
TOP = 6.0                   # Hz: no line above this is summed (nor above 0.45 of the sample rate)
RESOLUTION = 0.005          # relative grid step
PAD_BIN = 0.005             # Hz: the padded spectrum's bin
WINDOW = 8.0                # s of motion searched
SUBHARMONIC = 0.5           # the octave test's power ratio
INTERVAL = 0.5              # s between searches
AGREEMENT = 0.05            # relative spread of the searches that must agree
PERSIST = 4                 # searches in a row an octave jump must be found in (2 s)
MIN_WINDOW = 4.0            # s of motion before the first search


class PitchTracker:
    """The motion's fundamental in [low, high] Hz (module docstring).

    Parameters
    ----------
    dt : float
        The sample step [s].
    low, high : float
        The candidates' range [Hz].
    window : float
        The searched stretch of motion [s].
    """

    def __init__(self, dt: float, low: float = LOW, high: float = HIGH, window: float = WINDOW,
                 top: float = TOP, subharmonic: float = SUBHARMONIC, min_window: float = MIN_WINDOW,
                 agree: int = 1) -> None:
        self.dt = dt
        self.size = max(16, int(round(window / dt)))
        self.minimum = max(16, int(round(min_window / dt)))
        self.agree = agree  # searches in a row that must agree within AGREEMENT before an estimate is given
        self._recent: list[float] = []
        self.top = min(top, 0.45 / dt)
        self.subharmonic = subharmonic
        n = int(math.ceil(math.log(high / low) / RESOLUTION))
        self.grid = low * np.exp(RESOLUTION * np.arange(n + 1))
        self.buffer = np.zeros((self.size, 3))
        self.count = 0
        self.every = max(1, int(round(INTERVAL / dt)))
        self.estimate: tuple[float, float] | None = None  # (Hz, relative precision)
        self._jumps = 0  # searches in a row that found an octave away from the estimate

    def add(self, z) -> bool:
        """The next sample (x, y, z); returns whether a new estimate was made."""
        self.buffer[self.count % self.size] = z
        self.count += 1
        if self.count < self.minimum or self.count % self.every:
            return False
        found = self.search()
        self._recent = (self._recent + [found[0]])[-self.agree:]
        if len(self._recent) < self.agree or max(self._recent) > (1.0 + AGREEMENT) * min(self._recent):
            return False
        if self.estimate is not None and _octave_apart(found[0], self.estimate[0]):
            self._jumps += 1  # an octave jump is taken only once it persists
            if self._jumps < PERSIST:
                return False
        self._jumps = 0
        self.estimate = found
        return True

    def samples(self) -> np.ndarray:
        m = min(self.count, self.size)
        start = self.count % self.size if self.count >= self.size else 0
        y = np.roll(self.buffer, -start, axis=0)[:m] if self.count >= self.size else self.buffer[:m]
        t = np.arange(m) * self.dt
        design = np.column_stack([np.ones(m), t - t.mean()])
        y = y - design @ np.linalg.lstsq(design, y, rcond=None)[0]  # mean and linear trend out
        return y * np.hanning(m)[:, None]

    def spectrum(self, y: np.ndarray) -> None:
        """The summed axes' power on a fine frequency grid (zero-padded FFT, bins of at most
        PAD_BIN Hz), which `power` interpolates: one FFT per search, at any sample rate."""
        n = 1 << int(math.ceil(math.log2(max(len(y), 1.0 / (PAD_BIN * self.dt)))))
        self._bin = 1.0 / (n * self.dt)
        self._power = np.sum(np.abs(np.fft.rfft(y, n=n, axis=0)) ** 2, axis=1)

    def power(self, frequencies: np.ndarray) -> np.ndarray:
        """P(f) summed over the axes at any frequencies [Hz] (linear between the fine bins)."""
        return np.interp(frequencies / self._bin, np.arange(len(self._power)), self._power)

    def search(self) -> tuple[float, float]:
        self.spectrum(self.samples())
        H = np.maximum(1, np.floor(self.top / self.grid)).astype(int)
        hmax = int(H.max())
        lines = np.outer(self.grid, np.arange(1, hmax + 1))  # (grid, hmax)
        used = np.arange(1, hmax + 1)[None, :] <= H[:, None]
        P = np.zeros_like(lines)
        P[used] = self.power(lines[used])
        score = P.sum(axis=1) / H
        i = int(np.argmax(score))
        f = float(self.grid[i])
        f = self._octave(f)
        f = self._refine(f)
        width = self._precision(score, i)
        return f, width

    def _lines(self, f: float) -> tuple[float, float]:
        """Mean power of the odd and of the even harmonics of f below `top`."""
        h = np.arange(1, max(2, int(self.top / f)) + 1)
        P = self.power(h * f)
        return float(P[h % 2 == 1].mean()), float(P[h % 2 == 0].mean())

    def _octave(self, f: float) -> float:
        for _ in range(2):  # at most an octave each way
            half_odd, half_even = self._lines(0.5 * f)  # the half's even lines are f's own
            if half_odd > self.subharmonic * half_even and 0.5 * f >= self.grid[0]:
                f *= 0.5
                continue
            odd, even = self._lines(f)
            if odd < self.subharmonic * even and 2.0 * f <= self.grid[-1]:
                f *= 2.0
                continue
            break
        return f

    def _refine(self, f: float) -> float:
        """The harmonic sum's peak near f on a fine grid (its harmonics weigh by their power)."""
        fine = f * np.exp(np.linspace(-2 * RESOLUTION, 2 * RESOLUTION, 17))
        h = np.arange(1, max(1, int(self.top / f)) + 1)
        score = self.power(np.outer(fine, h).ravel()).reshape(len(fine), len(h)).sum(axis=1)
        return float(fine[int(np.argmax(score))])

    def _precision(self, score: np.ndarray, i: int) -> float:
        """Relative standard deviation of the rate: the peak's half width, at least a grid step."""
        peak = score[i]
        lo = i
        while lo > 0 and score[lo] > 0.5 * peak:
            lo -= 1
        hi = i
        while hi < len(score) - 1 and score[hi] > 0.5 * peak:
            hi += 1
        return max(RESOLUTION, 0.5 * (hi - lo) * RESOLUTION / 2.0)


def _octave_apart(f: float, g: float) -> bool:
    """Whether f and g are an octave or more apart (a ratio beyond 1.6)."""
    return max(f, g) > 1.6 * min(f, g)
