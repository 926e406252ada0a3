"""A track through a MotionFilter: the predictions by lead (scoring's layout), the rates, E and the gate."""
from __future__ import annotations

import numpy as np

from .direct import DirectPredictor
from .motion import MotionFilter, Settings
from .scoring import LEADS


def replay(z: np.ndarray, dt: float, settings: Settings, heart_rate: float | None = None,
           resp_rate: float | None = None, direct: dict | None = None) -> dict:
    """`direct`: the DirectPredictor's settings, one per lead on top of the filter's forecasts (None: the filter's own)."""
    n = len(z)
    f = MotionFilter(settings, z[0], dt)
    stacked = {L: DirectPredictor(L, dt, **direct) for L in LEADS} if direct is not None else None
    predictions = {L: np.tile(z[0], (n, 1)) for L in LEADS}
    heart, pitch, E, used = np.zeros(n), np.zeros(n), np.zeros((n, 3)), np.zeros(n, dtype=bool)
    for k in range(n):
        used[k] = f.step(z[k], dt, heart_rate, resp_rate)
        heart[k], pitch[k], E[k] = f.heart_rate, f.pitch_rate, f.E
        for L in LEADS:
            if k + L < n:
                forecast = f.ahead(L)
                predictions[L][k + L] = stacked[L].add(z[k], forecast, f.E) if stacked else forecast
            elif stacked:
                stacked[L].add(z[k], f.ahead(L), f.E)
    return {"predictions": predictions, "heart_rate": heart, "pitch": pitch, "E": E,
            "rejected": int(np.sum(~used)), "filter": f}
