"""An hour of simulated time at 100 Hz, the robot stepping every few seconds, through the FMUs.

Accuracy holds (E's RMS error in the last ten minutes no worse than in the first ten,
after convergence; the covariance stays healthy) and the process's memory stays flat.
The loop keeps only running sums, so that what it measures is the FMUs' memory.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from estimator_fmu.status import Status
from orchestration.cosim.fmi import Component

pytestmark = pytest.mark.slow  # an hour of simulated time

DT = 0.01
MINUTES = 60
PLANT = {"operator.start_time": 60.0, "operator.step_interval": 4.0, "operator.jitter": 0.5,
         "robot.turn_angle": 20.0, "operator.direct": False}
SCORED = ("E.x", "E.y", "E.z")
TRUTH = ("truth.E.x", "truth.E.y", "truth.E.z")


def resident_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def test_an_hour_holds_its_accuracy_and_its_memory(fmu_dir):
    plant = Component(fmu_dir / "HeartLanderPlant.fmu", "plant", PLANT)
    estimator = Component(fmu_dir / "HeartLanderEstimator.fmu", "estimator")
    try:
        shared = [n for n in estimator.names("input") if n in plant.variables]
        sources, targets = plant.signals(shared), estimator.signals(shared)
        command_out, = estimator.signals(["step_command"])
        command_in, = plant.signals(["step_command"])
        estimate, = estimator.signals(SCORED)
        truth, = plant.signals(TRUTH)
        status, = estimator.signals(["status"])
        plant.exit_initialization()
        for source, target in zip(sources, targets):
            plant.get(source)
            target.array[:] = source.array
            estimator.set(target)
        estimator.exit_initialization()

        squared = np.zeros(MINUTES)  # E's squared error summed per minute
        memory = []
        steps_per_minute = int(round(60.0 / DT))
        k = 0
        for minute in range(MINUTES):
            for _ in range(steps_per_minute):
                for source, target in zip(sources, targets):
                    plant.get(source)
                    target.array[:] = source.array
                    estimator.set(target)
                estimator.get(command_out)
                command_in.array[:] = command_out.array
                plant.set(command_in)
                plant.do_step(k * DT, DT)
                estimator.do_step(k * DT, DT)
                k += 1
                estimator.get(estimate)
                plant.get(truth)
                squared[minute] += float(np.sum((estimate.array - truth.array) ** 2))
            estimator.get(status)
            assert status.array[0] != Status.RESTARTED, f"the filter restarted in minute {minute}"
            memory.append(resident_kb())
        rms = np.sqrt(squared / steps_per_minute)
        count, = plant.signals(["truth.step_count"])
        plant.get(count)
        steps = int(count.array[0])
    finally:
        plant.close()
        estimator.close()
    assert steps >= 700  # stepping every few seconds for 59 minutes
    # "no worse": the last ten minutes' mean squared error is not significantly above the
    # first ten's (after the first minute of convergence), by two standard errors
    early, late = rms[1:11] ** 2, rms[-10:] ** 2
    spread = math.sqrt(early.var(ddof=1) / len(early) + late.var(ddof=1) / len(late))
    assert late.mean() <= early.mean() + 2.0 * spread, (
        f"E RMS {math.sqrt(early.mean()):.4f} mm in minutes 2-11, {math.sqrt(late.mean()):.4f} mm in the last ten")
    assert np.all(rms < 1.0)
    growth_mb = (memory[-1] - memory[1]) / 1024
    assert growth_mb < 10.0, f"resident memory grew {growth_mb:.1f} MB"
