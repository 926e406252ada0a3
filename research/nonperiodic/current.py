"""The shipped estimator core (estimator_fmu.estimator.Estimator) replayed as a still robot's tracker,
in process, as orchestration/runs/replay.py replays the FMU: the filter starts from frame 0, then
step k takes frame k's inputs, and the outputs after it (row k + 1) predict frame k + 1.

Used only as the reference the candidates are measured against; nothing here changes it.
"""
from __future__ import annotations

import numpy as np

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.parameters import declared

from .scoring import LEADS

STILL = {"tracker.qw": 1.0, "tracker.qx": 0.0, "tracker.qy": 0.0, "tracker.qz": 0.0, "drive.vL": 0.0,
         "drive.vR": 0.0, "suction.front": True, "suction.back": True, "step_request": False,
         "tracker.valid": True, "ventilator.valid": False, "ecg.valid": False}
REJECTED = 4


def parameters(by_name: dict) -> EstimatorParameters:
    names = {meta["name"]: f.name for f, meta in declared(EstimatorParameters())}
    return EstimatorParameters(**{names[k]: v for k, v in by_name.items()})


def replay(z: np.ndarray, dt: float, readouts: dict | None = None, estimator: dict | None = None) -> dict:
    """Predictions by lead (scoring.score's layout), heart_rate_est, status and E per frame.
    `readouts`: e.g. {"ecg.valid": True, "heart_rate": 1.7, "ventilator.valid": True, "resp_rate": 0.167}."""
    horizons = {L: (L - 1) * dt for L in LEADS}  # row k has seen frame k - 1: lead L is a horizon of (L - 1) frames
    runs = {}
    for L, horizon in horizons.items():
        inputs = dict(INPUT_STARTS) | STILL | (readouts or {})
        settings = dict(estimator or {}) | {"prediction.horizon": horizon}
        inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), z[0]))
        e = Estimator(parameters(settings), inputs)
        rows = [dict(e.outputs)]
        for k in range(len(z) - 1):
            inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), z[k]))
            e.step(inputs, dt)
            rows.append(dict(e.outputs))
        runs[L] = rows
    n = len(z)
    predictions = {}
    for L, rows in runs.items():
        ahead = np.array([[r[f"F_ahead.{a}"] for a in "xyz"] for r in rows])
        p = np.tile(z[0], (n, 1))
        p[L - 1:] = ahead[:n - L + 1]  # row k's F_ahead targets frame k + L - 1
        predictions[L] = p
    rows = runs[LEADS[0]]
    return {"predictions": predictions,
            "heart_rate": np.array([r["heart_rate_est"] for r in rows]),
            "status": np.array([r["status"] for r in rows]),
            "E": np.array([[r[f"E.{a}"] for a in "xyz"] for r in rows])}
