"""A direct predictor for each lead, learned online: the model's own forecast combined with the
recent motion by recursive least squares (RLS), per axis.

For lead L (the position L samples past the last one seen), at sample k:

    y_k+L - E_k ~ beta^T phi_k,   phi_k = [m_k - E_k, z_k - E_k, z_k-s - E_k, ..., z_k-(p-1)s - E_k, 1]

with m_k the motion model's forecast of frame k + L (MotionFilter.ahead), z the samples, s the
lag step (LAG_STEP seconds, so that the same p lags span the same time at 25 fps and at 100 Hz)
and E_k the filter's E. beta starts at [1, 0, ..., 0] (the model's forecast) with a prior that
lets the data move it, and is fitted by RLS with forgetting (time constant `memory`): at sample
k + L, once y_k+L is seen, phi_k's row is fitted. It is the AR(p) direct predictor of each lead,
fitted online, with the model's forecast as one more regressor: where the model explains the
motion, beta stays near the forecast; where it does not, the recent motion takes over.
"""
from __future__ import annotations

from collections import deque

import numpy as np

LAG_STEP = 0.04  # s between lags
ORDER = 12       # lags
MEMORY = 60.0    # s: RLS forgetting time constant
PRIOR = 1.0      # prior variance of each weight (the forecast's weight starts at 1)
BLEND_TIME = 5.0  # s: averaging time of the two forecasts' squared errors that weigh them


class DirectPredictor:
    """One lead's online direct predictor (module docstring), the three axes at once."""

    def __init__(self, lead: int, dt: float, order: int = ORDER, memory: float = MEMORY,
                 prior: float = PRIOR, blend: bool = True, blend_time: float = BLEND_TIME,
                 cross: bool = False) -> None:
        self.lead = lead
        self.step = max(1, int(round(LAG_STEP / dt)))
        self.order = order
        self.lam = 1.0 - dt / memory
        self.cross = cross  # every axis's lags in each axis's fit (a VAR), else the axis's own
        m = (3 if cross else 1) * order + 2
        self.beta = np.zeros((3, m))
        self.beta[:, 0] = 1.0
        self.Pinv = np.tile(np.eye(m) * prior, (3, 1, 1))  # RLS's P (inverse information)
        self.history: deque = deque(maxlen=(order - 1) * self.step + 1)
        self.pending: deque = deque()  # (phi, E, model forecast, direct forecast) awaiting their targets
        self.blend = blend
        self.rate = dt / blend_time
        self.errors = np.ones((2, 3))  # averaged squared errors of the model's and the direct forecasts

    def regressors(self, forecast: np.ndarray, E: np.ndarray) -> np.ndarray | None:
        """(3, m) phi for the newest sample, or None until the lags are there."""
        if len(self.history) < self.history.maxlen:
            return None
        lags = (np.array(self.history)[::-1][::self.step][:self.order] - E).T  # (3, order), newest first
        if self.cross:
            lags = np.tile(lags.ravel(), (3, 1))
        return np.column_stack([forecast - E, lags, np.ones(3)])

    def add(self, z: np.ndarray, forecast: np.ndarray, E: np.ndarray) -> np.ndarray:
        """The newest sample z and the model's forecast of L samples on; returns the direct forecast."""
        self._fit(z)
        self.history.append(np.asarray(z, dtype=float))
        phi = self.regressors(forecast, E)
        direct = forecast if phi is None else E + np.einsum("am,am->a", self.beta, phi)
        self.pending.append((phi, E.copy(), forecast.copy(), direct))
        if not self.blend:
            return direct
        e_model, e_direct = self.errors  # inverse-variance weights of the two forecasts, per axis
        return (forecast * e_direct + direct * e_model) / (e_model + e_direct)

    def _fit(self, z: np.ndarray) -> None:
        """The forecast made L samples ago meets its target z."""
        if len(self.pending) < self.lead:
            return
        phi, E, model, direct = self.pending.popleft()
        if phi is None:
            return
        self.errors += self.rate * (np.array([(z - model) ** 2, (z - direct) ** 2]) - self.errors)
        y = z - E
        Pphi = np.einsum("amn,an->am", self.Pinv, phi)
        gain = Pphi / (self.lam + np.einsum("am,am->a", phi, Pphi))[:, None]
        error = y - np.einsum("am,am->a", self.beta, phi)
        self.beta += gain * error[:, None]
        self.Pinv = (self.Pinv - gain[:, :, None] * Pphi[:, None, :]) / self.lam
