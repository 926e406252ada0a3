"""F and F_ahead predicted directly: each lead's model forecasts combined online with the recent
motion by exponentially weighted least squares, then blended with the model's own forecast.

For each output lead L (F: L = 1 sample past the last one seen; F_ahead: L = 1 + h / dt, h the
`prediction.horizon`; between samples, its target y is the two samples around it interpolated
linearly), with m_k the model's forecast of that lead made at sample k (x, y, z) and E_k the
filter's E, the three axes share one regressor phi:

    y_k+L - E_k ~ beta^T phi_k                          (y, E, m: x, y, z; beta: n x 3)   (1)
    phi_k = [m_k - E_k,  z_k - E_k,  z_k-s - E_k, ..., z_k-(p-1)s - E_k,  1]

the lags z of all three axes (p = `prediction.direct_lags`, s the sample count of
`prediction.direct_lag_spacing`, so that the lags span the same time at 25 fps and at 100 Hz):
n = 3 p + 4 weights per lead and axis. Once every `prediction.direct_fit_spacing` (f samples),
when the target y_k+L arrives, the normal equations of phi and y, psi = [phi, y - E] (n + 3),
take it with the forgetting factor lambda = 1 - f dt / `prediction.direct_memory`:

    N <- lambda N + psi psi^T,   a <- lambda a                                            (2)

and the weights are their solution with the prior beta_0 = [I, 0, ..., 0] (the model's
forecast) of weight a / `prediction.direct_prior` (a starts at 1, floored at PRIOR_FLOOR so that
N stays regular):

    (N_phi,phi + a / prior I) beta = N_phi,y + a / prior beta_0                            (3)

the minimum of sum_k lambda^(K-k) |y_k - E_k - beta^T phi_k|^2 + a / prior |beta - beta_0|^2:
what recursive least squares (RLS) from the prior with this forgetting gives. A fit only notes
its sample; BATCH_FITS fits (at the first fit, one) are taken at once, eqs. (2)-(4) and the
misses' averages over the batch's psi (one gather, a few batched products and one solve), so
that beta, w and the deviations' scales change once a batch (1.68 s at the defaults).

The output is the blend of the model's forecast and the direct one, d = E + beta^T phi, with the
least mean squared miss of two correlated forecasts (Bates and Granger), per lead and axis:

    out = m + w (d - m),   w = clip((e_m - s) / (e_m + e_d - 2 s) - u, 0, 1)              (4)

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

The 2 leads are fitted at once: beta (2, n, 3), N (2, n + 3, n + 3). The samples, with the
model's forecasts and E made after each, sit in a ring (each row packed into its buffer by
`struct`: no numpy call) that holds the rows of a batch's oldest fit until it is taken. Once
every lag spacing (s samples) eq. (4) is evaluated: one fancy index (by a table of the ring's
offsets for each newest row) and one product with the matrix w G that folds w and beta into the
correction (`solve`); between, the blend's
correction out - m is held and added to the model's forecasts (at 25 fps it is evaluated every
sample; at 100 Hz the correction is at most 0.03 s old). A sample not given (missing, or an
outlier far beyond the gate: `Estimator`) enters the lags as the F that predicted it and is no
target.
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
BATCH_FITS = 14  # fits taken at once (eqs. 2-4)
PRIOR_FLOOR = 1e-6  # the least weight a of the prior (eq. 3): N + a / prior I stays regular
_ROW = struct.Struct(f"{WIDTH}d")
ROW_BYTES = _ROW.size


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
        self.memory, self.blend_time, self.prior = memory, blend_time, prior
        n = 3 * lags + 4
        self._start = np.zeros((2, n, 3))  # beta_0: the model's forecast
        self._start[:, :3, :] = np.eye(3)
        self.beta = self._start.copy()
        self.normal = np.zeros((2, n + 3, n + 3))  # N (eq. 2), phi's rows and columns first, then y's
        self.prior_weight = 1.0  # a (eq. 3)
        # averaged squared misses of the model's, the direct and the blended forecasts, and the
        # averaged product of the model's and the direct misses, per lead and axis: at first all
        # alike (w = 0, the model's forecast, until the direct one has shown itself better)
        self.errors = np.ones((4, 6))
        self.dt, self.horizon, self.lead = 0.0, 0.0, 0  # the pace the ring is laid out for (`configure`)
        self.count, self.since, self.since_blend = 0, 0, 0  # samples in the ring; since the last fit, blend
        self.pending: list[int] = []  # the ring's rows of the fits not yet taken, oldest first
        self.rate = 1.0  # of a fit in the misses' averages (`lay_out`)
        self.correction = [0.0] * 6  # out - m of the last blend (eq. 4)
        self.scales = [1.0] * 6
        self.variance_scales = [1.0] * 6  # the squares of `scales`
        self.noise: list[float] | float = 0.0  # the tracker's variance per axis [mm2], the filter's (`Estimator`)
        self.fit_noise = np.zeros(6)  # the same per lead and axis at the last batch
        self._eye = np.eye(n) / prior
        self._fold, self._fold_c = _fold_maps(lags)
        self._w = np.zeros(6)
        self._G = np.zeros((6, 3 * lags + 10))
        self._wG = self._G.copy()

    def configure(self, dt: float, horizon: float) -> bool:
        """Lay the ring out for this step and horizon; a change empties it (what is learned stays).
        False for a step too short for a ring of at most MAX_ROWS: no pace of samples (the ring
        is kept, and the model's forecasts are the outputs)."""
        if dt == self.dt and horizon == self.horizon:
            return True
        if abs(dt - self.dt) > DT_TOLERANCE * dt or horizon != self.horizon:  # a host's t1 - t0 varies in its last bits
            if self.ring_size(dt, horizon) > MAX_ROWS:
                return False
            self.lay_out(dt, horizon)
        return True

    def fit_rows(self, dt: float, horizon: float) -> int:
        """The rows a fit reads at this step and horizon: its sample and the lags of its oldest forecast."""
        return (self.lags - 1) * max(1, round(self.spacing / dt)) + _lead(dt, horizon)[0] + 1

    def ring_size(self, dt: float, horizon: float) -> int:
        """The rows the ring keeps at this step and horizon: those of a batch's oldest fit."""
        return self.fit_rows(dt, horizon) + BATCH_FITS * max(1, round(self.fit_spacing / dt))

    def lay_out(self, dt: float, horizon: float) -> None:
        """An empty ring for this step and horizon, and the index maps into it (the fits noted in
        the ring before are taken first)."""
        if self.pending:
            self._take()
        step, every = max(1, round(self.spacing / dt)), max(1, round(self.fit_spacing / dt))
        lead, share = _lead(dt, horizon)
        self.dt, self.horizon, self.lead, self.step, self.every = dt, horizon, lead, step, every
        self.span = (self.lags - 1) * step
        self.size = self.fit_rows(dt, horizon)
        self.rows = rows = self.ring_size(dt, horizon)
        self._buffer = bytearray(rows * WIDTH * 8)
        self.ring = np.frombuffer(self._buffer, dtype=float).reshape(rows, WIDTH)  # a view of the buffer
        self._flat = self.ring.reshape(-1)
        self.pos = rows - 1  # the newest row
        self.count, self.since, self.since_blend = 0, 0, 0
        self.correction = [0.0] * 6
        self.lam = 1.0 - every * dt / self.memory
        self.rate = min(1.0, every * dt / self.blend_time)
        self._decay_cache: dict[int, tuple] = {}
        self._gather_back, self._gather_column = _gather_map(self.lags, step, (1, lead))
        back, column = _now_map(self.lags, step)
        self._now = list(((np.arange(rows)[:, None] - back) % rows) * WIDTH + column)  # per newest row: v's offsets
        self._share = share  # of the newest sample in F_ahead's target (the one before: the rest)
        self.fold()

    def samples(self) -> np.ndarray:
        """The ring's rows, oldest first (`count`, WIDTH)."""
        return self.ring[(np.arange(self.pos - self.count + 1, self.pos + 1)) % self.rows]

    def load_samples(self, rows: np.ndarray, last: list[float], pending: list[int]) -> None:
        """Rows of `samples()` into the laid-out ring; `last`: the F written after the newest;
        `pending`: the fits not yet taken, as rows back from the newest."""
        count = len(rows)
        self.count, self.pos = count, count - 1
        self.ring[:count] = rows
        self._last = list(last)
        self.pending = [count - 1 - back for back in pending]

    def pending_backs(self) -> list[int]:
        """The fits not yet taken, as rows back from the newest."""
        return [(self.pos - p) % self.rows for p in self.pending]

    def clear(self) -> None:
        """A restarted filter: its forecasts and E start afresh, the weights learned are kept (the
        fits noted are taken)."""
        if self.pending:
            self._take()
        self.count, self.since, self.since_blend = 0, 0, 0
        self.correction = [0.0] * 6

    def forecast(self, z: list[float] | None, model: list[float], E: list[float]) -> list[float]:
        """The sample z the filter took at this step (None: none), the model's forecasts (F x, y, z,
        F_ahead x, y, z) made after it, and E; returns the blended forecasts, in the same order."""
        pos = self.pos + 1
        if pos == self.rows:
            pos = 0
        self.pos = pos
        seen = z is not None
        if not seen:  # the lags take the F that predicted this sample
            z = self._last[:3] if self.count else E
            if self.pending and (pos - self.pending[0]) % self.rows >= (BATCH_FITS - 1) * self.every:
                self._take()  # before the ring drops the oldest fit's rows
        _ROW.pack_into(self._buffer, ROW_BYTES * pos, *z, *model, *E, 1.0, 0.0, seen)
        count = self.count
        if count < self.rows:
            self.count = count = count + 1
        self.since += 1
        self.since_blend += 1
        if seen and self.since >= self.every and count >= self.size:
            self._fit(pos)
        if self.since_blend >= self.step and count > self.span:
            self.since_blend = 0
            self.correction = self._wG.dot(self._flat[self._now[pos]]).tolist()  # eq. (4) now, held until the next
        c0, c1, c2, c3, c4, c5 = self.correction
        m0, m1, m2, m3, m4, m5 = model
        self._last = out = [m0 + c0, m1 + c1, m2 + c2, m3 + c3, m4 + c4, m5 + c5]
        return out

    def _fit(self, pos: int) -> None:
        """Note the fit of the forecasts made one lead before this sample; take a full batch (or,
        before the first, this fit alone), or one whose oldest fit's rows the ring would drop."""
        self.since = 0
        pending = self.pending
        pending.append(pos)
        if (len(pending) >= BATCH_FITS or self.prior_weight == 1.0
                or (pos - pending[0]) % self.rows >= (BATCH_FITS - 1) * self.every):
            self._take()

    def _take(self) -> None:
        """Eq. (2) for the batch's fits, the misses' averages (with the beta and w the batch's
        forecasts were blended with), eq. (3) and w."""
        flat, rows = self._flat, self.rows
        at = np.array(self.pending)
        self.pending = []
        gathered = flat[(at[:, None, None, None] - self._gather_back) % rows * WIDTH + self._gather_column]
        values, subtracted = gathered[:, 0], gathered[:, 1]  # (b, 2, n + 3) each
        if self._share < 1.0:  # F_ahead's target between the newest sample and the one before
            before = flat[((at[:, None] - 1) % rows) * WIDTH + np.arange(Z, Z + 3)]
            values[:, 1, -3:] = self._share * values[:, 1, -3:] + (1.0 - self._share) * before
        psi = values - subtracted  # (b, 2, n + 3)
        b, n = len(at), psi.shape[2] - 3
        lam_b, decay, keep_b, weighing = self._decays(b)
        self._average_misses(psi, b, n, keep_b, weighing)
        self.normal *= lam_b
        self.normal += (psi * decay).transpose(1, 2, 0) @ psi.transpose(1, 0, 2)
        self.prior_weight = max(PRIOR_FLOOR, self.prior_weight * lam_b)
        noise = self.noise
        self.fit_noise = np.array(noise * 2 if isinstance(noise, list) else [noise] * 6, dtype=float)
        self.solve()

    def _decays(self, b: int) -> tuple[float, np.ndarray, float, np.ndarray]:
        """lambda^b, lambda^(b - 1 - k) (b, 1, 1), (1 - rate)^b and rate (1 - rate)^(b - 1 - k) (b,):
        b fits' forgetting and the misses' averaging, the newest fit last."""
        cached = self._decay_cache.get(b)
        if cached is None:
            ages, keep = np.arange(b - 1, -1, -1), 1.0 - self.rate
            cached = self._decay_cache[b] = (self.lam ** b, (self.lam ** ages)[:, None, None], keep ** b,
                                             self.rate * keep ** ages)
        return cached

    def _average_misses(self, psi: np.ndarray, b: int, n: int, keep_b: float, weighing: np.ndarray) -> None:
        """The misses of the batch's b forecasts into their averages: e <- e + rate (miss - e) each."""
        direct = (psi[:, :, None, :n] @ self.beta).reshape(b, 6)  # beta^T phi
        y, model = psi[:, :, n:].reshape(b, 6), psi[:, :, :3].reshape(b, 6)
        misses = np.empty((4, b, 6))
        miss_m, miss_d = np.subtract(y, model, out=misses[0]), np.subtract(y, direct, out=misses[1])
        np.multiply(miss_m, miss_d, out=misses[3])
        misses[2] = miss_m - self._w * (direct - model)
        misses[:3] *= misses[:3]
        errors = self.errors
        errors *= keep_b
        errors += weighing @ misses
        np.maximum(errors[:3], MIN_ERROR, out=errors[:3])

    def solve(self) -> None:
        """Eq. (3), and the blend's matrices (`fold`)."""
        normal, n, a = self.normal, self.beta.shape[1], self.prior_weight
        left, right = normal[:, :n, :n] + a * self._eye, normal[:, :n, n:] + (a / self.prior) * self._start
        # numpy's LU solve of both leads at once (a standalone FMU carries numpy, not scipy)
        self.beta = np.linalg.solve(left, right)
        self.fold()

    def fold(self) -> None:
        """G (6, 3 p + 10) that folds beta into d - m on v = [lags (3 p, oldest first), m (6),
        E (3), 1]: d - m = beta^T T_L v - (m - E) (T_L: phi of lead L from v); w (`refresh`)."""
        self._G = (self.beta.transpose(0, 2, 1) @ self._fold).reshape(6, -1) - self._fold_c
        self.refresh()

    def refresh(self) -> None:
        """The blend's weights w (eq. 4) and the deviations' scales from the averaged misses, and
        the correction's matrix w G (float arithmetic on the 6 leads and axes: fewer numpy calls)."""
        half_rate, weights, ratios = 0.5 * self.rate, [], []
        for em, ed, eb, s, r in zip(*self.errors.tolist(), self.fit_noise.tolist()):
            spread = max(em + ed - 2.0 * s, MIN_ERROR)  # the mean square of their difference
            # the weight less SHRINK standard errors of its estimate from about 2 / rate samples, so
            # that the direct forecast takes over only where it is better beyond doubt
            w = (em - s) / spread - SHRINK * math.sqrt(max(em, MIN_ERROR) * half_rate / spread)
            weights.append(0.0 if w < 0.0 else 1.0 if w > 1.0 else w)
            # (e_b - r) / (e_m - r): the blend's averaged error beyond the tracker's noise against
            # the model's, by which the model's variances scale
            floor = NOISE_SHARE * r + MIN_ERROR  # both excesses within the noise's few per cent: alike
            ratios.append((max(eb - r, 0.0) + floor) / (max(em - r, 0.0) + floor))
        self.variance_scales, self.scales = ratios, [math.sqrt(x) for x in ratios]
        self._w = w = np.array(weights)
        self._wG = w[:, None] * self._G


def _fold_maps(lags: int) -> tuple[np.ndarray, np.ndarray]:
    """T (2, n, 3 p + 10), phi of each lead from v = [lags, m (6), E (3), 1], and C (6, 3 p + 10),
    m - E of each lead and axis from v: G = beta^T T - C (`solve`)."""
    k = 3 * lags
    fold = np.zeros((2, k + 4, k + 10))
    for lead in range(2):
        for a in range(3):
            fold[lead, a, k + 3 * lead + a] = 1.0  # m
            fold[lead, a, k + 6 + a] = -1.0  # less E
        fold[lead, 3 + np.arange(k), np.arange(k)] = 1.0  # the lags
        fold[lead, 3 + np.arange(k), k + 6 + np.arange(k) % 3] = -1.0  # less E
        fold[lead, -1, -1] = 1.0  # the constant
    fold_c = np.zeros((6, k + 10))
    fold_c[np.arange(6), k + np.arange(6)] = 1.0
    fold_c[np.arange(6), k + 6 + np.arange(6) % 3] = -1.0
    return fold, fold_c


def _now_map(lags: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows back from the newest and columns of v: its lags (oldest first), m (6), E (3) and one."""
    back = [(lags - 1 - i) * step for i in range(lags) for a in range(3)] + [0] * 10
    column = [Z + a for i in range(lags) for a in range(3)] + list(range(M, M + 6)) + [EC, EC + 1, EC + 2, ONE]
    return np.array(back, dtype=np.intp), np.array(column, dtype=np.intp)


def _gather_map(lags: int, step: int, backs: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Rows back from a fit's newest row and columns, each (2, 2, n + 3): of the values and of the E
    subtracted from them that give each lead's psi = [phi (n), y (3)] for the forecasts made
    `backs` rows back (F's, F_ahead's); y is the fit's sample."""
    n = 3 * lags + 4
    back = np.zeros((2, 2, n + 3), dtype=np.intp)
    column = np.zeros((2, 2, n + 3), dtype=np.intp)
    for lead, ahead in enumerate(backs):
        back[:, lead, :] = ahead  # the forecast's row, but for the lags and y
        for a in range(3):
            column[0, lead, a], column[1, lead, a] = M + 3 * lead + a, EC + a  # m - E
            back[0, lead, n + a] = 0  # the fit's sample
            column[0, lead, n + a], column[1, lead, n + a] = Z + a, EC + a  # y - E
            for i in range(lags):  # oldest first
                back[0, lead, 3 + 3 * i + a] = ahead + (lags - 1 - i) * step
                column[0, lead, 3 + 3 * i + a], column[1, lead, 3 + 3 * i + a] = Z + a, EC + a
        column[0, lead, n - 1], column[1, lead, n - 1] = ONE, ZERO
    return back, column
