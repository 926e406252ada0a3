"""Following a rate change with its readout stopped, through the FMUs, over several seeds.

The readout stops at 10 s and the rate steps at 15 s (heart) or 20 s (respiration); the
time to within 2 % is the time after the step from which the estimate stays within 2 %
of the truth to the end of the run. The requirement is the first line: a 20 %
heart-rate step with the ECG stopped, within 2 % in 5 s (the suite asserts it on three
seeds, tests/test_faults.py).

    python benchmarks/rate_tracking.py [--seeds 10] [--fmus fmus] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fmu_common.build import build_all, stale
from orchestration.analysis import metrics as m
from orchestration.runs.simulation import simulate

LIMIT_S, TOLERANCE = 5.0, 0.02
CASES = {
    "heart +20 %, ECG stopped, robot still": (
        "heart", 15.0, {"ecg.stop_time": 10.0, "cardiac.step_time": 15.0, "cardiac.step_factor": 1.2}),
    "heart -20 %, ECG stopped, robot still": (
        "heart", 15.0, {"ecg.stop_time": 10.0, "cardiac.step_time": 15.0, "cardiac.step_factor": 0.8}),
    "heart +20 %, both stopped, stepping every 3 s": (
        "heart", 15.0, {"ecg.stop_time": 10.0, "ventilator.stop_time": 10.0, "cardiac.step_time": 15.0,
                        "cardiac.step_factor": 1.2, "operator.start_time": 12.0, "operator.step_interval": 3.0,
                        "robot.turn_angle": 10.0}),
    "heart -20 %, both stopped, stepping every 3 s": (
        "heart", 15.0, {"ecg.stop_time": 10.0, "ventilator.stop_time": 10.0, "cardiac.step_time": 15.0,
                        "cardiac.step_factor": 0.8, "operator.start_time": 12.0, "operator.step_interval": 3.0,
                        "robot.turn_angle": 10.0}),
    "respiration +20 %, ventilator stopped": (
        "resp", 20.0, {"ventilator.stop_time": 10.0, "respiration.step_time": 20.0, "respiration.step_factor": 1.2}),
}
STOP = {"heart": 35.0, "resp": 70.0}


def time_to_tolerance(result, cycle: str, step_time: float) -> float:
    estimate, truth = (("heart_rate_est", "truth.heart_rate") if cycle == "heart" else ("resp_rate_est", "truth.resp_rate"))
    error = np.abs(result[estimate] / result[truth] - 1.0)
    outside = np.nonzero((error > TOLERANCE) & (result.time >= step_time))[0]
    return float(result.time[outside[-1]] + result.time[1] - step_time) if len(outside) else 0.0


def phase_error_after(result, cycle: str, after: float) -> float:
    late = result.time >= after
    if cycle == "heart":
        return float(np.abs(m.cardiac_phase_error(result["cardiac_phase"], result["truth.cardiac_phase"])[late]).mean())
    return float(np.abs(m.respiration_phase_error(result["resp_phase"], result["truth.resp_phase"])[late]).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--fmus", type=Path, default=Path("fmus"))
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "rate_tracking.json")
    args = parser.parse_args()
    if stale(args.fmus):
        build_all(args.fmus)
    rows = {}
    print(f"{'case (' + str(args.seeds) + ' seeds)':<48}{'to 2 % median':>15}{'worst':>8}{'within 5 s':>12}{'phase err after':>17}")
    for name, (cycle, step_time, plant) in CASES.items():
        times, phases = [], []
        for seed in range(1, args.seeds + 1):
            stop = STOP[cycle]
            result = simulate(args.fmus / "HeartLanderPlant.fmu", args.fmus / "HeartLanderEstimator.fmu", stop, 0.01,
                              {**plant, "seed": seed})
            times.append(time_to_tolerance(result, cycle, step_time))
            phases.append(phase_error_after(result, cycle, stop - 10.0))
        within = sum(t <= LIMIT_S for t in times)
        rows[name] = {"seconds_to_2_percent": times, "phase_error_last_10_s": phases}
        print(f"{name:<48}{np.median(times):>13.2f} s{max(times):>6.2f} s{within:>8}/{len(times)}{np.mean(phases):>16.2%}")
    required = rows[next(iter(CASES))]["seconds_to_2_percent"]
    verdict = max(required) <= LIMIT_S
    print(f"requirement (first line, every seed within {LIMIT_S:g} s): {'yes' if verdict else 'NO'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "rate_tracking", "seeds": args.seeds, "cases": rows,
                                     "requirement_met": verdict}, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
