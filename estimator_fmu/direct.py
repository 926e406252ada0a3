"""F and F_ahead predicted directly: each lead's model forecast combined online with the recent
motion by recursive least squares (RLS), then blended with the model's own forecast.

For each output lead L (F: L = 1 sample past the last one seen; F_ahead: L = 1 + h / dt, h the
`prediction.horizon`; between samples, its target y is the two samples around it interpolated
linearly) and each axis j, with m_k,j the model's forecast of that lead made at
sample k and E_k the filter's E:

    y_k+L,j - E_k,j ~ beta_j^T phi_k,j                                                     (1)
    phi_k,j = [m_k,j - E_k,j,  z_k - E_k,  z_k-s - E_k, ..., z_k-(p-1)s - E_k,  1]

the lags z of all three axes (p = `prediction.direct_lags`, s the sample count of
`prediction.direct_lag_spacing`, so that the lags span the same time at 25 fps and at 100 Hz):
m = 3 p + 2 weights per lead and axis. beta starts at [1, 0, ..., 0] (the model's forecast) with
the prior covariance P = `prediction.direct_prior` x I, and is fitted once every
`prediction.direct_fit_spacing` (f samples), when the target y_k+L arrives, with the
forgetting factor lambda = 1 - f dt / `prediction.direct_memory`:

    g = P phi / (lambda + phi^T P phi),   beta += g (y - beta^T phi),   P <- (P - g phi^T P) / lambda   (2)

P is kept as k Q, a scalar k times Q: P - g (P phi)^T = k (Q - g (Q phi)^T), and the division
by lambda is k <- k / lambda (one pass over Q a fit); Q takes k back when k grows large.

The output is the blend of the model's forecast and the direct one, d = E + beta^T phi, with the
least mean squared miss of two correlated forecasts (Bates and Granger):

    out = m + w (d - m),   w = clip((e_m - s) / (e_m + e_d - 2 s) - u, 0, 1)              (3)

with e_m and e_d their squared misses of the samples and s the product of the two misses, each
averaged over `prediction.direct_blend_time`. The tracker's noise is in both misses alike and
cancels from w; where the direct forecast misses more than the model's (a noisy tracker, whose
samples the lags carry), w goes to 0. u = sqrt(e_m / (n (e_m + e_d - 2 s))) is one standard
error of that estimate from the n = 2 / (a fit's weight in the averages) misses they hold: the
direct forecast takes over only where it is better beyond doubt. The weights start alike (w = 0,
the model's forecast). The blend's own misses e_b are averaged the same way: the variances the
filter's covariance gives F and F_ahead (estimator_fmu.uncertainty) scale by
((e_b - r)+ + 0.1 r) / ((e_m - r)+ + 0.1 r), r the tracker's variance the filter learns (the
0.1 r keeps the ratio near 1 where both misses are mostly the tracker's noise); F_ahead's
learned misses are the blend's own.

The 2 leads x 3 axes are fitted at once: beta (6, m), P (6, m, m). The samples, with the model's
forecasts and E made after each, sit in a ring written twice (row i and i + size, packed into
its buffer by `struct`: no numpy call), so that the rows a fit reads are at fixed offsets from
the newest. Once every lag spacing (s samples) eq. (3) is evaluated, one fancy index and one
product with the weights folded in (`refresh`); between, the blend's correction out - m is held
and added to the model's forecasts (at 25 fps it is evaluated every sample; at 100 Hz the
correction is at most 0.03 s old). A sample not given (missing, or an outlier far beyond the
gate: `Estimator`) enters the lags as the F that predicted it and is no target.
"""
from __future__ import annotations

import math
import struct

import numpy as np

# the ring's columns: the sample z (x, y, z), the model's forecasts m (F x, y, z, F_ahead x, y, z),
# E (x, y, z), a one, a zero, and whether z was a sample the filter took
Z, M, EC, ONE, ZERO, SEEN, WIDTH = 0, 3, 9, 12, 13, 14, 15
MIN_ERROR = 1e-12  # mm2: the floor of an averaged squared miss (the blend's weights divide by them)
SHRINK = 1.0  # standard errors taken off the blend's weight
NOISE_SHARE = 0.1  # of the tracker's variance added to both errors of the deviations' ratio
MAX_ROWS = 10_000  # the longest ring: 2 s of horizon at 1 kHz is 2442 rows
DT_TOLERANCE = 1e-9  # relative: a step this close to the ring's is the same step
MAX_SCALE = 1e100  # k beyond which Q takes it back (P = k Q)
_ROW = struct.Struct(f"{WIDTH}d")
ROW_BYTES = _ROW.size
_SIX = np.arange(6)
_AXES6 = np.array([0, 1, 2, 0, 1, 2])


def _lead(dt: float, horizon: float) -> tuple[int, float]:
    """F_ahead's lead in samples past the last one seen (the sample at or after t + dt + h) and
    the share of that sample in its target: a horizon between samples takes the two around it,
    linearly."""
    steps = horizon / dt
    after = math.ceil(steps - 1e-9)
    return 1 + after, min(1.0, 1.0 - (after - steps))


class DirectPredictor:
    """The direct predictor of F and F_ahead (module docstring): `forecast` once a step."""

    def __init__(self, lags: int, spacing: float, fit_spacing: float, memory: float, prior: float,
                 blend_time: float) -> None:
        self.lags, self.spacing, self.fit_spacing = lags, spacing, fit_spacing
        self.memory, self.blend_time = memory, blend_time
        m = 3 * lags + 2
        self.beta = np.zeros((6, m))
        self.beta[:, 0] = 1.0
        self.Q = np.tile(np.eye(m) * prior, (6, 1, 1))
        self.scale = 1.0  # k of P = k Q
        # averaged squared misses of the model's, the direct and the blended forecasts, and the
        # averaged product of the model's and the direct misses: at first all alike (w = 0, the
        # model's forecast, until the direct one has shown itself better)
        self.errors = np.ones((4, 6))
        self.dt, self.horizon, self.lead = 0.0, 0.0, 0  # the pace the ring is laid out for (`configure`)
        self.count, self.since, self.since_blend = 0, 0, 0  # samples in the ring; since the last fit, blend
        self.rate = 1.0  # of a fit in the misses' averages (`lay_out`)
        self.correction = [0.0] * 6  # out - m of the last blend (eq. 3)
        self._misses = np.empty((4, 6))
        self.scales = [1.0] * 6
        self.variance_scales = [1.0] * 6  # the squares of `scales`
        self.noise: list[float] | float = 0.0  # the tracker's variance per axis [mm2], the filter's (`Estimator`)
        self.fit_noise = np.zeros(6)  # the same per lead and axis at the last fit
        self._fold, self._fold_c = _fold_maps(lags)

    @property
    def P(self) -> np.ndarray:
        """RLS's covariance of the weights, (6, m, m)."""
        return self.scale * self.Q

    def configure(self, dt: float, horizon: float) -> bool:
        """Lay the ring out for this step and horizon; a change empties it (what is learned stays).
        False for a step too short for a ring of at most MAX_ROWS: no pace of samples (the ring
        is kept, and the model's forecasts are the outputs)."""
        if abs(dt - self.dt) > DT_TOLERANCE * dt or horizon != self.horizon:  # a host's t1 - t0 varies in its last bits
            if self.ring_size(dt, horizon) > MAX_ROWS:
                return False
            self.lay_out(dt, horizon)
        return True

    def ring_size(self, dt: float, horizon: float) -> int:
        """The rows the ring keeps at this step and horizon: the lags of the oldest forecast."""
        return (self.lags - 1) * max(1, round(self.spacing / dt)) + _lead(dt, horizon)[0] + 1

    def lay_out(self, dt: float, horizon: float) -> None:
        """An empty ring for this step and horizon, and the index maps into it."""
        step, every = max(1, round(self.spacing / dt)), max(1, round(self.fit_spacing / dt))
        lead, share = _lead(dt, horizon)
        self.dt, self.horizon, self.lead, self.step, self.every = dt, horizon, lead, step, every
        self.span = span = (self.lags - 1) * step
        self.size = size = span + lead + 1
        self._buffer = bytearray(2 * size * WIDTH * 8)
        self.ring = np.frombuffer(self._buffer, dtype=float).reshape(2 * size, WIDTH)  # a view of the buffer
        self._flat = self.ring.reshape(-1)
        self.pos = 2 * size - 1  # the newest row, in the ring's second copy
        self.count, self.since, self.since_blend = 0, 0, 0
        self.correction = [0.0] * 6
        self.lam = 1.0 - every * dt / self.memory
        self.rate = min(1.0, every * dt / self.blend_time)
        self._values, self._subtracted = _gather_map(self.lags, step, (1, lead))
        self._now = _now_map(self.lags, step)
        self._share = share  # of the newest sample in F_ahead's target (the one before: the rest)
        self.refresh()

    def samples(self) -> np.ndarray:
        """The ring's rows, oldest first (`count`, WIDTH)."""
        return self.ring[self.pos - self.count + 1:self.pos + 1].copy()

    def load_samples(self, rows: np.ndarray, last: list[float]) -> None:
        """Rows of `samples()` into the laid-out ring; `last`: the F written after the newest."""
        count, size = len(rows), self.size
        self.count, self.pos = count, size + count - 1
        self.ring[size:size + count] = rows
        self.ring[:count] = rows
        self._last = list(last)

    def clear(self) -> None:
        """A restarted filter: its forecasts and E start afresh, the weights learned are kept."""
        self.count, self.since, self.since_blend = 0, 0, 0
        self.correction = [0.0] * 6

    def forecast(self, z: list[float] | None, model: list[float], E: list[float]) -> list[float]:
        """The sample z the filter took at this step (None: none), the model's forecasts (F x, y, z,
        F_ahead x, y, z) made after it, and E; returns the blended forecasts, in the same order."""
        seen = z is not None
        if not seen:  # the lags take the F that predicted this sample
            z = self._last if self.count else E
        size, pos = self.size, self.pos + 1
        if pos == 2 * size:
            pos = size
        self.pos = pos
        row = (*z, *model, *E, 1.0, 0.0, seen)
        pack, buffer = _ROW.pack_into, self._buffer
        pack(buffer, ROW_BYTES * pos, *row)
        pack(buffer, ROW_BYTES * (pos - size), *row)
        count = self.count
        if count < size:
            self.count = count = count + 1
        self.since += 1
        self.since_blend += 1
        if seen and count == size and self.since >= self.every:
            self._fit(pos)
        if count > self.span and self.since_blend >= self.step:
            self._correct(pos, model)
        c0, c1, c2, c3, c4, c5 = self.correction
        m0, m1, m2, m3, m4, m5 = model
        out = [m0 + c0, m1 + c1, m2 + c2, m3 + c3, m4 + c4, m5 + c5]
        self._last = out[:3]
        return out

    def _correct(self, pos: int, model: list[float]) -> None:
        """Eq. (3) now: the correction out - m = w (beta^T phi - (m - E)), held until the next: one
        product of the folded weights (`refresh`) with the newest sample's lags, m, E and a one."""
        self.since_blend = 0
        self.correction = (self._folded @ self._flat[pos * WIDTH - self._now]).tolist()

    def _fit(self, pos: int) -> None:
        """Eq. (2) for the forecasts made one lead before this sample, and the misses' averages."""
        self.since = 0
        flat, at = self._flat, pos * WIDTH
        values = flat[at - self._values]  # (6, m + 1): phi and y before E is subtracted
        if self._share < 1.0:  # F_ahead's target between the newest sample and the one before
            share = self._share
            values[3:, -1] = share * values[3:, -1] + (1.0 - share) * flat[at - WIDTH + Z:at - WIDTH + Z + 3]
        D = values - flat[at - self._subtracted]
        phi, y = D[:, :-1], D[:, -1]
        beta, Q, c = self.beta, self.Q, self.scale
        Qphi = Q @ phi[:, :, None]  # (6, m, 1)
        gain = Qphi * (c / (self.lam + c * (phi[:, None, :] @ Qphi)))  # g = P phi / (lambda + phi^T P phi)
        direct = (beta * phi).sum(axis=1)
        error = y - direct
        self._average_misses(y, phi[:, 0], direct)
        beta += gain[:, :, 0] * error[:, None]
        Q -= gain * Qphi.transpose(0, 2, 1)  # P - g (P phi)^T = c (Q - g (Q phi)^T)
        c /= self.lam
        if c > MAX_SCALE:
            Q *= c
            c = 1.0
        self.scale = c
        self.fit_noise = np.resize(np.asarray(self.noise, dtype=float), 6)
        self.refresh()

    def _average_misses(self, y: np.ndarray, model: np.ndarray, direct: np.ndarray) -> None:
        misses = self._misses
        np.subtract(y, model, out=misses[0])
        np.subtract(y, direct, out=misses[1])
        np.subtract(misses[0], self._w * (direct - model), out=misses[2])
        np.multiply(misses[0], misses[1], out=misses[3])
        np.multiply(misses[:3], misses[:3], out=misses[:3])
        errors = self.errors
        errors += self.rate * (misses - errors)
        np.maximum(errors[:3], MIN_ERROR, out=errors[:3])

    def refresh(self) -> None:
        """The blend's weights w (eq. 3) from the averaged misses, folded with beta into the
        correction's matrix on [lags (3 p, oldest first), m (6), E (3), 1]:
        out - m = c m - c E + w beta_lags^T (lags - E) + w beta_1,  c = w (beta_0 - 1)."""
        e_model, e_direct, e_blend, shared = self.errors
        spread = np.maximum(e_model + e_direct - 2.0 * shared, MIN_ERROR)  # the mean square of their difference
        # the weight less SHRINK standard errors of its estimate from about 2 / rate samples, so that
        # the direct forecast takes over only where it is better beyond doubt
        error = np.sqrt(np.maximum(e_model, MIN_ERROR) * (0.5 * self.rate) / spread)
        self._w = w = np.clip((e_model - shared) / spread - SHRINK * error, 0.0, 1.0)
        # sqrt((e_b - r) / (e_m - r)) per lead and axis (F x, y, z, F_ahead x, y, z): the blend's
        # averaged error beyond the tracker's noise against the model's, by which the model's
        # deviations scale
        r = self.fit_noise
        floor = NOISE_SHARE * r + MIN_ERROR  # both excesses within the noise's few per cent: alike
        ratios = (np.maximum(e_blend - r, 0.0) + floor) / (np.maximum(e_model - r, 0.0) + floor)
        self.variance_scales = ratios.tolist()
        self.scales = np.sqrt(ratios).tolist()
        weighted = w[:, None] * self.beta
        self._folded = weighted @ self._fold + (weighted[:, 0] - w)[:, None] * self._fold_c


def _fold_maps(lags: int) -> tuple[np.ndarray, np.ndarray]:
    """T (m, 3 p + 10) and C (6, 3 p + 10): the correction's matrix is (w beta) T + c C (`refresh`)."""
    n = 3 * lags
    fold = np.zeros((n + 2, n + 10))
    fold[1 + np.arange(n), np.arange(n)] = 1.0  # the lags
    fold[1 + np.arange(n), n + 6 + np.arange(n) % 3] = -1.0  # each lag's E
    fold[-1, -1] = 1.0  # the constant
    fold_c = np.zeros((6, n + 10))
    fold_c[_SIX, n + _SIX] = 1.0  # c m
    fold_c[_SIX, n + 6 + _AXES6] = -1.0  # - c E
    return fold, fold_c


def _now_map(lags: int, step: int) -> np.ndarray:
    """Offsets back from the newest row's first item in the flat ring of its lags (oldest first),
    its m (6), E (3) and one."""
    lagged = [(lags - 1 - i) * step * WIDTH - Z - a for i in range(lags) for a in range(3)]
    return np.array(lagged + [-M - r for r in range(6)] + [-EC - a for a in range(3)] + [-ONE], dtype=np.intp)


def _gather_map(lags: int, step: int, backs: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Offsets back from the newest row's first item in the flat ring, each (6, m + 1), of the
    values and of the E subtracted from them that give each row's [phi (m), y] for the forecasts
    made `backs` rows back (F's, F_ahead's); y is the newest sample."""
    m = 3 * lags + 2
    values = np.zeros((6, m + 1), dtype=np.intp)
    subtracted = np.zeros((6, m + 1), dtype=np.intp)
    for row in range(6):
        axis, back = row % 3, backs[row // 3]
        forecast = back * WIDTH  # the forecast's row, back from the newest
        values[row, 0] = forecast - M - row  # m of this lead and axis
        subtracted[row, 0] = forecast - EC - axis
        for i in range(lags):  # oldest first
            lag = (back + (lags - 1 - i) * step) * WIDTH
            for a in range(3):
                values[row, 1 + 3 * i + a] = lag - Z - a
                subtracted[row, 1 + 3 * i + a] = forecast - EC - a
        values[row, m - 1] = forecast - ONE
        subtracted[row, m - 1] = forecast - ZERO
        values[row, m] = -Z - axis  # the newest sample
        subtracted[row, m] = forecast - EC - axis
    return values, subtracted
