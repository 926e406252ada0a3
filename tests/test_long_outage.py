"""After a long outage of the tracker the filter starts afresh, as at the first sample
(`gate.cold_start_time`): it comes back as fast as a cold start does."""
from __future__ import annotations

import math

import numpy as np

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

DT = 0.01
TRACKER = ("tracker.x", "tracker.y", "tracker.z", "tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")


def _after_outage(start: float, outage: float, after: float, **settings) -> tuple[float, float, list[Status]]:
    """F's mean error [mm] over `after` seconds from the end of an all-NaN tracker outage of
    `outage` seconds in the closed loop (the robot stepping at the `stepping` scenario's pace,
    blind through the outage), for the filter that lived through it and for one started cold at
    its end; and the first's statuses from then on."""
    plant = Plant(PlantParameters(operator_direct=False, operator_start_time=10.0, operator_step_interval=7.9))
    inputs = lambda: {name: plant.outputs.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES}  # noqa: E731
    estimator, cold = Estimator(EstimatorParameters(**settings), inputs()), None
    end = start + outage
    errors, cold_errors, statuses = [], [], []
    for i in range(int(round((end + after) / DT))):
        t = i * DT
        now = inputs()
        if start <= t < end:
            now.update(dict.fromkeys(TRACKER, math.nan))
        elif t >= end and cold is None:
            cold = Estimator(EstimatorParameters(), now)  # the cold start, from the first sample after it
        command = bool(estimator.outputs["step_command"])
        estimator.step(dict(now), DT)
        if cold is not None:
            cold.step(dict(now), DT)
            statuses.append(Status(estimator.status))
        plant.step(DT, command)
        if cold is not None:
            truth = np.array([plant.outputs[f"truth.F.{a}"] for a in "xyz"])
            errors.append(np.linalg.norm([estimator.outputs[f"F.{a}"] for a in "xyz"] - truth))
            cold_errors.append(np.linalg.norm([cold.outputs[f"F.{a}"] for a in "xyz"] - truth))
    return float(np.mean(errors)), float(np.mean(cold_errors)), statuses


def test_after_60_s_without_positions_F_comes_back_as_fast_as_a_cold_start():
    error, cold, statuses = _after_outage(start=10.0, outage=60.0, after=10.0)
    assert statuses[0] == Status.RESTARTED
    assert error <= 1.5 * cold, (error, cold)  # measured: 0.44 against 0.46 mm
    # the filter that resumes where it stopped misses by far more (measured: 1.31 mm)
    resumed, cold, statuses = _after_outage(start=10.0, outage=60.0, after=10.0, gate_cold_start_time=1e6)
    assert resumed > 1.5 * cold and Status.RESTARTED not in statuses


def test_a_short_outage_is_coasted_through_without_a_restart():
    error, cold, statuses = _after_outage(start=10.0, outage=3.0, after=5.0)
    assert Status.RESTARTED not in statuses and statuses[0] != Status.COASTING
    assert error <= 1.5 * cold, (error, cold)  # measured: 0.64 against 0.61 mm, a step taken blind
