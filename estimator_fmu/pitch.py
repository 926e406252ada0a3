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
from array import array

import numpy as np
from numpy.fft import rfft  # imported with the module: numpy loads its fft package on first use

MAX_STEP = 0.04         # s: the searched sequence's step at most (block means of the samples)
RESOLUTION = 0.005      # relative step of the candidates' grid
INTERVAL = 0.5          # s between searches
AGREEMENT = 0.05        # relative spread of the searches that must agree before the first estimate
PERSIST = 4             # searches in a row an octave jump must be found in (2 s)
OCTAVE = 1.6            # a ratio of two rates beyond this is an octave apart
MIN_SIZE = 16           # samples of the shortest window
FINE = np.exp(np.linspace(-2 * RESOLUTION, 2 * RESOLUTION, 17))  # the refining grid, relative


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
        self.grid_list = self.grid.tolist()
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
        # the bins any line read lies between: the octave test reads up to twice the highest candidate
        self._nbins = min(self.padded // 2 + 1, int(max(self.top, 2.0 * self.high) / self.bin) + 3)
        self._bins = np.arange(self._nbins)
        self._scores = self._scoring()
        self._detrend: dict[int, tuple] = {}  # by window length: its taper and trend's projection
        self._refining: dict[int, np.ndarray] = {}  # by harmonic count: the fine grid's lines over f
        # block means by axis, a ring written twice (any window is one slice), kept in an array of
        # doubles that a block is written to without numpy and that numpy reads in place
        self._store = array("d", bytes(8 * 6 * self.size))
        self._ring = np.frombuffer(self._store).reshape(3, 2 * self.size)
        self._padded = np.zeros((3, self.padded))  # the searched window, zero-padded (beyond a shorter one too)
        self.count = 0  # block means taken
        self.block = [0.0, 0.0, 0.0]  # the sum of the block being taken
        self.held = 0  # samples in it
        self.jumps = 0  # searches in a row that found an octave away from the estimate
        self.recent: list[float] = []  # the last searches' pitches, while the first estimate waits
        self.estimate = None

    def _scoring(self) -> np.ndarray:
        """S(f) as one matrix over the bins below `top`: each candidate's harmonics as linear
        interpolation weights between the padded bins, over their count."""
        counts = np.maximum(1, np.floor(self.top / self.grid)).astype(int)
        harmonics = np.arange(1, int(counts.max()) + 1)
        used = harmonics[None, :] <= counts[:, None]
        at = (np.outer(self.grid, harmonics) / self.bin)[used]
        low, candidate = at.astype(int), np.nonzero(used)[0]
        read = low + 1 < self._nbins  # all of them but at sample steps far too long for a heart
        at, low, candidate = at[read], low[read], candidate[read]
        weights = np.zeros((len(self.grid), int(low.max(initial=0)) + 2))
        np.add.at(weights, (candidate, low), (1.0 - (at - low)) / counts[candidate])
        np.add.at(weights, (candidate, low + 1), (at - low) / counts[candidate])
        return weights

    def _detrending(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For m block means: the taper w, and A, B with y A B the mean and linear trend of y."""
        found = self._detrend.get(m)
        if found is None:
            t = np.arange(m) - 0.5 * (m - 1)
            taper = np.hanning(m)
            A = np.column_stack((np.full(m, 1.0 / m), t / (t @ t)))
            found = self._detrend[m] = (taper, A, np.vstack((np.ones(m), t)) * taper)
        return found

    @property
    def buffer(self) -> np.ndarray:
        """The block means' ring (`size` rows, the next written at count % size)."""
        return self._ring[:, :self.size].T.copy()

    @buffer.setter
    def buffer(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=float).T
        self._ring[:, :self.size] = values
        self._ring[:, self.size:] = values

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
        return self.take_block(search)

    def take_block(self, search: bool = True) -> bool | None:
        """The block's mean into the window (`add` once `held` reaches `stride`), and a search if due."""
        block, scale = self.block, 1.0 / self.held
        store, size = self._store, self.size
        at = self.count % size
        store[at] = store[at + size] = block[0] * scale
        at += 2 * size
        store[at] = store[at + size] = block[1] * scale
        at += 2 * size
        store[at] = store[at + size] = block[2] * scale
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

    def _power(self, m: int) -> np.ndarray:
        """P at the read bins of the last m block means."""
        start = (self.count - m) % self.size
        window = self._ring[:, start:start + m]
        taper, A, B = self._detrending(m)
        padded = self._padded
        y = padded[:, :m]
        np.multiply(window, taper, out=y)
        y -= (window @ A) @ B  # the mean and least-squares line out, tapered; zeros beyond
        spectrum = rfft(padded)[:, :self._nbins].view(float)  # 3 axes, (re, im) by bin
        P = np.einsum("ij,ij->j", spectrum, spectrum)
        self._P = P = P[0::2] + P[1::2]
        return P

    def _score(self, P: np.ndarray) -> np.ndarray:
        scores = self._scores
        return scores @ P[:scores.shape[1]]

    def search(self) -> tuple[float, float]:
        """The pitch [Hz] of the window and its relative standard deviation."""
        score = self._score(self._power(min(self.count, self.size)))
        i = int(score.argmax())
        f = self.grid_list[i]
        if self.subharmonic > 0.0:
            f = self._octave(f)
        return self._refine(f), _half_width(score, i)

    def _lines(self, f: float) -> tuple[float, float]:
        """Mean power of the odd and of the even harmonics of f below `top` (a few lines: read one
        by one, linear between the bins)."""
        item, sums, counts = self._P.item, [0.0, 0.0], [0, 0]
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
            if half_odd > self.subharmonic * half_even and 0.5 * f >= self.grid_list[0]:
                f *= 0.5
                continue
            odd, even = self._lines(f)
            if odd < self.subharmonic * even and 2.0 * f <= self.grid_list[-1]:
                f *= 2.0
                continue
            break
        return f

    def _refine(self, f: float) -> float:
        """The harmonic sum's peak near f on a fine grid (its harmonics weighed by their power)."""
        count = max(1, int(self.top / f))
        lines = self._refining.get(count)
        if lines is None:
            lines = self._refining[count] = np.outer(FINE, np.arange(1, count + 1)).ravel() / self.bin
        score = np.interp(f * lines, self._bins, self._P).reshape(len(FINE), count).sum(axis=1)
        return f * FINE.item(int(score.argmax()))


def _half_width(score: np.ndarray, i: int) -> float:
    """Relative standard deviation of the pitch: the score's peak half-width (from the last grid
    point at or below half the peak's score before it to the first after it, or the grid's ends),
    at least a grid step."""
    low = (score <= 0.5 * score.item(i)).tolist()
    lo = i - low[i::-1].index(True) if True in low[:i + 1] else 0
    hi = i + low[i:].index(True) if True in low[i:] else len(low) - 1
    return max(RESOLUTION, 0.25 * (hi - lo) * RESOLUTION)


def octave_apart(f: float, g: float) -> bool:
    """Whether two rates are an octave or more apart (a ratio beyond OCTAVE)."""
    return max(f, g) > OCTAVE * min(f, g)
