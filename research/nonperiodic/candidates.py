"""The candidate motion models, as MotionFilter settings and direct-predictor settings."""
from __future__ import annotations

from dataclasses import dataclass, replace

from .motion import Settings


@dataclass(frozen=True)
class Candidate:
    name: str
    description: str
    settings: Settings
    direct: dict | None = None  # DirectPredictor settings; None: the filter's own forecasts


BASE = Settings()

CANDIDATES = (
    Candidate("periodic", "the paper's series (8 harmonics of the motion's pitch), phase from the motion, no aperiodic part",
              replace(BASE, aperiodic=False)),
    Candidate("coefficient-rw", "the series with the coefficients' random walk learned from the innovations",
              replace(BASE, aperiodic=False, learn_coefficients=True)),
    Candidate("aperiodic-ar2", "the series + a damped resonance D (AR(2)) per axis, its driving noise learned",
              BASE),
    Candidate("ar2+direct", "aperiodic-ar2, each lead's forecast combined online (RLS) with the axis's own last 12 lags",
              BASE, {"cross": False}),
    Candidate("ar2+direct-xyz", "aperiodic-ar2, each lead's forecast combined online (RLS) with all three axes' last 12 lags",
              BASE, {"cross": True}),
)
CHOSEN = "ar2+direct-xyz"


def by_name(name: str) -> Candidate:
    return next(c for c in CANDIDATES if c.name == name)
