"""F and F_ahead predicted directly: each lead's model forecast combined online with the recent
motion by recursive least squares (RLS), then blended with the model's own forecast.

For each output lead L (F: L = 1 sample past the last one seen; F_ahead: L = 1 + h / dt, h the
`prediction.horizon`) and each axis j, with m_k,j the model's forecast of that lead made at
sample k and E_k the filter's E:

    y_k+L,j - E_k,j ~ beta_j^T phi_k,j                                                     (1)
    phi_k,j = [m_k,j - E_k,j,  z_k - E_k,  z_k-s - E_k, ..., z_k-(p-1)s - E_k,  1]

the lags z of all three axes (p = `prediction.direct_lags`, s the sample count of
`prediction.direct_lag_spacing`, so that the lags span the same time at 25 fps and at 100 Hz):
m = 3 p + 2 weights per lead and axis. beta starts at [1, 0, ..., 0] (the model's forecast) with
the prior covariance P = `prediction.direct_prior` x I, and is fitted once every s samples, when
the target y_k+L arrives, with the forgetting factor lambda = 1 - s dt / `prediction.direct_memory`:

    g = P phi / (lambda + phi^T P phi),   beta += g (y - beta^T phi),   P <- (P - g phi^T P) / lambda   (2)

The output is the inverse-variance blend of the model's forecast and the direct one, d = E + beta^T phi,

    out = m + w (d - m),   w = e_m / (e_m + e_d)                                           (3)

with e_m and e_d their squared misses averaged over `prediction.direct_blend_time`; the blend's
own misses e_b are averaged the same way (the outputs' deviations scale by e_b / e_m).

The 2 leads x 3 axes are fitted at once: beta (6, m), P (6, m, m). The samples sit in a ring
written twice (row i and i + size), so the last size rows are always one contiguous slice.
A sample not given (missing, or an outlier far beyond the gate: `Estimator`) enters the lags as
the F that predicted it and is no target. Per sample: one row write and one product (6, m + 5) x (m + 5); per fit,
about 25 numpy calls on (6, m, m).
"""
from __future__ import annotations

import numpy as np

# the ring's columns: the sample z (x, y, z), the model's forecasts m (F x, y, z, F_ahead x, y, z),
# E twice (x, y, z, x, y, z: one per lead), and whether z was a sample the filter took
Z, M, EE, SEEN, WIDTH = slice(0, 3), slice(3, 9), slice(9, 15), 15, 16
_AXES6 = np.array([0, 1, 2, 0, 1, 2])
MIN_ERROR = 1e-12  # mm2: the floor of an averaged squared miss (the blend's weights divide by them)


class DirectPredictor:
    """The direct predictor of F and F_ahead (module docstring): `forecast` once a step."""

    def __init__(self, lags: int, spacing: float, memory: float, prior: float, blend_time: float) -> None:
        self.lags, self.spacing, self.memory, self.blend_time = lags, spacing, memory, blend_time
        m = 3 * lags + 2
        self.beta = np.zeros((6, m))
        self.beta[:, 0] = 1.0
        self.P = np.tile(np.eye(m) * prior, (6, 1, 1))
        self.errors = np.ones((3, 6))  # averaged squared misses of the model's, the direct and the blended forecasts
        self.dt, self.lead = 0.0, 0  # the pace the ring is laid out for (`configure`)
        self.count, self.since = 0, 0  # samples in the ring; samples since the last fit
        self._x = np.zeros(m + 5)  # [m - E (6), lags - E (3 p), 1]
        self._x[-1] = 1.0
        self._x3 = self._x[6:-1].reshape(lags, 3)
        self._phi = np.zeros((6, m))
        self._phi[:, -1] = 1.0
        self.refresh()

    def configure(self, dt: float, horizon: float) -> None:
        """Lay the ring out for this step and horizon; a change empties it (what is learned stays)."""
        lead = 1 + round(horizon / dt)
        if dt != self.dt or lead != self.lead:
            self.lay_out(dt, lead)

    def ring_size(self, dt: float, lead: int) -> int:
        """The rows the ring keeps at this step and F_ahead's lead: the lags of the oldest forecast."""
        return (self.lags - 1) * max(1, round(self.spacing / dt)) + lead + 1

    def lay_out(self, dt: float, lead: int) -> None:
        """An empty ring for this step and F_ahead's lead (in samples past the last one seen)."""
        step = max(1, round(self.spacing / dt))
        self.dt, self.lead, self.step = dt, lead, step
        self.span = (self.lags - 1) * step
        self.size = self.span + lead + 1
        self.ring = np.zeros((2 * self.size, WIDTH))
        self.pos = self.size - 1  # the newest row, in the ring's second copy
        self.count, self.since = 0, 0
        self.lam = 1.0 - step * dt / self.memory
        self.rate = min(1.0, step * dt / self.blend_time)
        leads = np.array([1, lead])
        self._base = leads  # rows back of the two leads' forecasts
        self._rel = leads[:, None] + step * np.arange(self.lags - 1, -1, -1)[None, :]  # their lags, oldest first

    def samples(self) -> np.ndarray:
        """The ring's rows, oldest first (`count`, WIDTH)."""
        if not self.count:
            return np.zeros((0, WIDTH))
        return self.ring[self.pos - self.count + 1:self.pos + 1].copy()

    def load_samples(self, rows: np.ndarray, last: list[float]) -> None:
        """Rows of `samples()` into the laid-out ring; `last`: the F written after the newest."""
        count = len(rows)
        self.count, self.pos = count, self.size + count - 1
        self.ring[self.size:self.size + count] = rows
        self.ring[:count] = rows
        self._last = list(last)

    def clear(self) -> None:
        """A restarted filter: its forecasts and E start afresh, the weights learned are kept."""
        self.count, self.since = 0, 0

    def forecast(self, z: list[float] | None, model: list[float], E: list[float]) -> list[float]:
        """The sample z the filter took at this step (None: none), the model's forecasts (F x, y, z,
        F_ahead x, y, z) made after it, and E; returns the blended forecasts, in the same order."""
        seen = z is not None
        if not seen:  # the lags take the F that predicted this sample
            z = self._last if self.count else E
        size, pos = self.size, self.pos + 1
        if pos == 2 * self.size:
            pos = size
        self.pos = pos
        ring = self.ring
        ring[pos] = (*z, *model, *E, *E, seen)
        ring[pos - size] = ring[pos]
        self.count = count = min(self.count + 1, size)
        self.since += 1
        if seen and count == size and self.since >= self.step:
            self._fit(pos)
        if count <= self.span:
            out = model
        else:
            x = self._x
            np.subtract(ring[pos, M], ring[pos, EE], out=x[:6])
            np.subtract(ring[pos - self.span:pos + 1:self.step, Z], ring[pos, 9:12], out=self._x3)
            out = (ring[pos, M] + self._blend @ x).tolist()
        self._last = out[:3]
        return out

    def _fit(self, pos: int) -> None:
        """Eq. (2) for the forecasts made one lead before this sample, and the misses' averages."""
        self.since = 0
        ring, phi = self.ring, self._phi
        base = ring[pos - self._base]  # (2, WIDTH): the rows of the forecasts
        E = base[:, EE].ravel()[[0, 1, 2, 9, 10, 11]]  # (6,): each lead's E
        model = base[:, M].ravel()[[0, 1, 2, 9, 10, 11]]
        lags = ring[pos - self._rel][:, :, Z] - base[:, None, 9:12]  # (2, p, 3)
        phi[:, 1:-1] = np.repeat(lags.reshape(2, -1), 3, axis=0)
        phi[:, 0] = model - E
        y = ring[pos, _AXES6] - E
        beta, P = self.beta, self.P
        direct = np.einsum("am,am->a", beta, phi)
        blended = phi[:, 0] + self._w * (direct - phi[:, 0])
        misses = np.stack([y - phi[:, 0], y - direct, y - blended])
        errors = self.errors
        errors += self.rate * (misses * misses - errors)
        np.maximum(errors, MIN_ERROR, out=errors)
        Pphi = np.einsum("amn,an->am", P, phi)
        gain = Pphi / (self.lam + np.einsum("am,am->a", phi, Pphi))[:, None]
        beta += gain * (y - direct)[:, None]
        P -= gain[:, :, None] * Pphi[:, None, :]
        P *= 1.0 / self.lam
        self.refresh()

    def refresh(self) -> None:
        """The blend's weights (eq. 3) from the misses, folded into one product with the per-sample
        regressors: out = m + w (beta_0 - 1)(m - E) + w beta_rest^T [lags - E, 1]."""
        e_model, e_direct = self.errors[0], self.errors[1]
        self._w = w = e_model / (e_model + e_direct)
        blend = np.zeros((6, self._x.size))
        blend[np.arange(6), np.arange(6)] = w * (self.beta[:, 0] - 1.0)
        blend[:, 6:] = w[:, None] * self.beta[:, 1:]
        self._blend = blend
        # sqrt(e_b / e_m) per lead and axis (F x, y, z, F_ahead x, y, z): the blend's averaged miss
        # against the model's, by which the model's deviations scale
        self.scales = np.sqrt(self.errors[2] / e_model).tolist()
