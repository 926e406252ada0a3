"""The issue's scores: a prediction of frame k made from frames 0..k-L (lead L frames past the last
frame seen), 3-D RMS over the scored targets k = split..N-1.

Leads: 1 frame (0.04 s, "one frame ahead"), 3 frames (0.12 s past the last frame seen: the
replay's `prediction.horizon` 0.08 s) and 5 frames (0.2 s: horizon 0.16 s).

Baselines, fitted on the targets before `split` only:
* hold: frame k - L;
* AR(p) direct for each lead: x_k = c + sum_{i<p} a_i x_{k-L-i}, least squares per axis
  (for L = 1 it is orchestration.analysis.predictors.ar_one_frame).
"""
from __future__ import annotations

import numpy as np

LEADS = (1, 3, 5)  # frames past the last frame seen: 0.04, 0.12, 0.2 s at 25 fps


def rms3(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.asarray(error) ** 2, axis=1))))


def score(z: np.ndarray, predictions: dict[int, np.ndarray], split: int) -> dict[int, float]:
    """`predictions[L]` (N, 3): row k is the prediction of frame k made from frames 0..k-L."""
    return {L: rms3(p[split:] - z[split:]) for L, p in predictions.items()}


def hold(z: np.ndarray, lead: int) -> np.ndarray:
    out = np.empty_like(z)
    out[lead:] = z[:-lead]
    out[:lead] = z[0]
    return out


def ar_direct(z: np.ndarray, lead: int, split: int, order: int = 12) -> np.ndarray:
    """Row k: c + sum_i a_i z_{k-lead-i}, fitted per axis on the targets k < split."""
    n = len(z)
    first = lead + order - 1  # first target with a full history
    out = np.tile(z[0], (n, 1))
    for j in range(3):
        x = z[:, j]
        rows = np.column_stack([x[first - lead - i:n - lead - i] for i in range(order)] + [np.ones(n - first)])
        targets = x[first:]
        fitted = np.arange(first, n) < split
        a, *_ = np.linalg.lstsq(rows[fitted], targets[fitted], rcond=None)
        out[first:, j] = rows @ a
    return out


def baselines(z: np.ndarray, split: int) -> dict[str, dict[int, float]]:
    return {"hold": score(z, {L: hold(z, L) for L in LEADS}, split),
            "AR(12)": score(z, {L: ar_direct(z, L, split) for L in LEADS}, split)}
