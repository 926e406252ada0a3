"""A cycle's rate from the motion alone, at any sample rate: a harmonic-sum pitch tracker with
an octave test (the robust pitch trackers' check of a candidate against its half and its double).

The samples y_k (the tracked position less E, three axes) are averaged in blocks of `stride`
samples, so that the searched sequence has a step ds = stride dt of at most MAX_STEP at any
sample rate (at 100 Hz four samples a block; the lines searched lie far below its Nyquist rate).
Every INTERVAL, over the last `window` seconds (at least `min_window`), each axis less its mean
and linear trend and Hann tapered (w_k), one zero-padded FFT (bins of at most `pad_bin`) gives

    P(f) = sum_j |sum_k w_k y_jk e^(-2 pi i f k ds)|^2,

read between its bins by linear interpolation. On a logarithmic grid of relative step
RESOLUTION over [low, high] the score of a candidate fundamental f is the harmonic mean power

    S(f) = (1 / H(f)) sum_{h=1..H(f)} P(h f),   H(f) = the harmonics below min(top, 0.45 / ds)

(a mean, not a sum, so that f / 2, which has every line of f among its own, does not win by
counting more lines). The best candidate f* then takes the octave test (at most twice):

* to f*/2 when the mean power of the half's odd lines (f*/2, 3 f*/2, ...), which f* does not
  explain, exceeds `subharmonic` times that of its even lines (f*'s own): the motion repeats
  over two of f*'s periods;
* to 2 f* when f*'s own odd lines hold less than `subharmonic` times its even ones (2 f*, 4 f*,
  ...): f* is then a subharmonic of the motion.

Both compare powers of one window, so they depend on neither the sample rate, the amplitude
nor the noise level. The pitch is then refined to the peak of sum_h P(h f) on a 17-point grid
within +-2 RESOLUTION, and its relative standard deviation is the score's peak half-width (at
least RESOLUTION). An estimate an octave or more from the last (a ratio beyond OCTAVE) is taken
only once PERSIST searches in a row find it; with `agree` > 1 the first estimate waits for that
many searches within AGREEMENT of each other.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.fft import rfft  # imported with the module: numpy loads its fft package on first use

MAX_STEP = 0.04         # s: the searched sequence's step at most (block means of the samples)
RESOLUTION = 0.005      # relative step of the candidates' grid
INTERVAL = 0.5          # s between searches
AGREEMENT = 0.05        # relative spread of the searches that must agree before the first estimate
PERSIST = 4             # searches in a row an octave jump must be found in (2 s)
OCTAVE = 1.6            # a ratio of two rates beyond this is an octave apart
MIN_SIZE = 16           # samples of the shortest window


class PitchTracker:
    """The motion's fundamental in [low, high] Hz (module docstring). `start(dt)` sizes it for the
    sample step; `add` takes the samples and searches when one is due.

    Parameters
    ----------
    low, high : float
        The candidates' range [Hz].
    window, min_window : float
        The searched stretch of motion and the shortest one searched [s].
    top : float
        No line above this is summed [Hz].
    subharmonic : float
        The octave test's power ratio; 0: no octave test.
    agree : int
        Searches that must agree before the first estimate.
    pad_bin : float
        The padded spectrum's bin at most [Hz]: a small share of the lowest candidate, as the
        peak is read between the bins.
    """

    def __init__(self, low: float, high: float, window: float, min_window: float, top: float,
                 subharmonic: float, agree: int = 1, pad_bin: float = 0.04) -> None:
        self.low, self.high, self.window, self.min_window = low, high, window, min_window
        self.top_line, self.subharmonic, self.agree, self.pad_bin = top, subharmonic, agree, pad_bin
        n = int(math.ceil(math.log(high / low) / RESOLUTION))
        self.grid = low * np.exp(RESOLUTION * np.arange(n + 1))
        self.dt = 0.0  # the sample step; 0 until `start`
        self.estimate: tuple[float, float] | None = None  # (Hz, relative standard deviation)

    def start(self, dt: float) -> None:
        """Size the tracker for samples dt [s] apart; what it had seen is forgotten."""
        self.dt = dt
        self.stride = max(1, int(MAX_STEP / dt + 1e-9))
        step = self.stride * dt
        self.size = max(MIN_SIZE, int(round(self.window / step)))
        self.minimum = min(self.size, max(MIN_SIZE, int(round(self.min_window / step))))
        self.every = max(1, int(round(INTERVAL / step)))
        self.top = min(self.top_line, 0.45 / step)
        self.padded = 1 << int(math.ceil(math.log2(max(self.size, 1.0 / (self.pad_bin * step)))))
        self.bin = 1.0 / (self.padded * step)
        # each candidate's harmonics below `top` as linear interpolation weights between the
        # padded bins, once for every search: a score is then two gathers and a bincount
        self._counts = np.maximum(1, np.floor(self.top / self.grid)).astype(int)
        harmonics = np.arange(1, int(self._counts.max()) + 1)
        used = harmonics[None, :] <= self._counts[:, None]
        at = (np.outer(self.grid, harmonics) / self.bin)[used]
        self._low_bin = at.astype(int)
        self._above = at - self._low_bin
        self._candidate = np.nonzero(used)[0]
        self._bins = np.arange(self.padded // 2 + 1)
        self.buffer = np.zeros((self.size, 3))  # block means, a ring
        self.count = 0  # block means taken
        self.block = [0.0, 0.0, 0.0]  # the sum of the block being taken
        self.held = 0  # samples in it
        self.jumps = 0  # searches in a row that found an octave away from the estimate
        self.recent: list[float] = []  # the last searches' pitches, while the first estimate waits
        self.estimate = None
        self._taper: np.ndarray | None = None

    def add(self, y: list[float], search: bool = True) -> bool | None:
        """The next sample (three axes); returns None where no search was made, else whether the
        search's pitch became the estimate. `search`: whether a due search is made (else the
        samples are only kept)."""
        block = self.block
        block[0] += y[0]
        block[1] += y[1]
        block[2] += y[2]
        self.held += 1
        if self.held < self.stride:
            return None
        scale = 1.0 / self.held
        self.buffer[self.count % self.size] = (block[0] * scale, block[1] * scale, block[2] * scale)
        self.block, self.held = [0.0, 0.0, 0.0], 0
        self.count += 1
        if not search or self.count < self.minimum or self.count % self.every:
            return None
        return self._take(self.search())

    def _take(self, found: tuple[float, float]) -> bool:
        """Whether the search's pitch becomes the estimate (the agreement and the octave persistence)."""
        if self.agree > 1 and self.estimate is None:
            self.recent = (self.recent + [found[0]])[-self.agree:]
            if len(self.recent) < self.agree or max(self.recent) > (1.0 + AGREEMENT) * min(self.recent):
                return False
        if self.estimate is not None and octave_apart(found[0], self.estimate[0]):
            self.jumps += 1
            if self.jumps < PERSIST:
                return False
        self.jumps = 0
        self.estimate = found
        return True

    def samples(self) -> np.ndarray:
        """The window's block means, oldest first, less each axis's mean and trend, tapered."""
        m = min(self.count, self.size)
        if self.count >= self.size:
            start = self.count % self.size
            y = np.concatenate((self.buffer[start:], self.buffer[:start]))
        else:
            y = self.buffer[:m].copy()
        if self._taper is None or len(self._taper) != m:  # rebuilt while the window fills
            t = np.arange(m) - 0.5 * (m - 1)
            self._taper, self._slope = np.hanning(m)[:, None], (t / (t @ t), t[:, None])
        weights, t = self._slope
        y -= y.mean(axis=0)
        y -= t * (weights @ y)  # the least-squares line out
        y *= self._taper
        return y

    def search(self) -> tuple[float, float]:
        """The pitch [Hz] of the window and its relative standard deviation."""
        spectrum = rfft(self.samples(), n=self.padded, axis=0).view(float)  # (bins, re im x 3)
        P = self._power = np.einsum("ij,ij->i", spectrum, spectrum)
        low, above = P[self._low_bin], P[self._low_bin + 1]
        lines = low + self._above * (above - low)
        score = np.bincount(self._candidate, lines, len(self.grid)) / self._counts
        i = int(np.argmax(score))
        f = float(self.grid[i])
        if self.subharmonic > 0.0:
            f = self._octave(f)
        return self._refine(f), _half_width(score, i)

    def power(self, frequencies: np.ndarray) -> np.ndarray:
        """P(f) summed over the axes at any frequencies [Hz] (linear between the bins)."""
        return np.interp(frequencies / self.bin, self._bins, self._power)

    def _lines(self, f: float) -> tuple[float, float]:
        """Mean power of the odd and of the even harmonics of f below `top` (a few lines: read one
        by one, linear between the bins)."""
        item, sums, counts = self._power.item, [0.0, 0.0], [0, 0]
        for h in range(1, max(2, int(self.top / f)) + 1):
            x = h * f / self.bin
            i = int(x)
            low = item(i)
            sums[h % 2] += low + (x - i) * (item(i + 1) - low)
            counts[h % 2] += 1
        return sums[1] / counts[1], sums[0] / counts[0]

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
        """The harmonic sum's peak near f on a fine grid (its harmonics weighed by their power)."""
        fine = f * np.exp(np.linspace(-2 * RESOLUTION, 2 * RESOLUTION, 17))
        h = np.arange(1, max(1, int(self.top / f)) + 1)
        score = self.power(np.outer(fine, h).ravel()).reshape(len(fine), len(h)).sum(axis=1)
        return float(fine[int(np.argmax(score))])


def _half_width(score: np.ndarray, i: int) -> float:
    """Relative standard deviation of the pitch: the score's peak half-width, at least a grid step."""
    half = 0.5 * score[i]
    lo = i
    while lo > 0 and score[lo] > half:
        lo -= 1
    hi = i
    while hi < len(score) - 1 and score[hi] > half:
        hi += 1
    return max(RESOLUTION, 0.25 * (hi - lo) * RESOLUTION)


def octave_apart(f: float, g: float) -> bool:
    """Whether two rates are an octave or more apart (a ratio beyond OCTAVE)."""
    return max(f, g) > OCTAVE * min(f, g)
