"""How honest the estimator's standard deviations are (estimator_fmu.uncertainty).

* The test bed: the shipped `stationary` (phantom) and `porcine` scenarios in the cores' closed
  loop (tests/closed_loop.py), 8 seeds each, over each scenario's duration, after 10 s: per
  axis, the share of steps whose truth lies within 1.96 standard deviations of E, F and
  F_ahead (truth.E, truth.F, and truth.F one prediction.horizon later), and E's normalized
  estimation error squared, sum_j (E_j - truth.E_j)^2 / E_std_j^2, averaged. Goals: every
  coverage 90-98 %, the NEES 2.5-3.5. Beside them, without a goal, the cardiac phase's and
  the heart rate's coverage against the plant's truth.
* The recorded tracks: the estimator FMU over the four points of the phantom and of the in vivo
  record (orchestration/runs/data, replayed as benchmarks/recorded_motion.py does: a still
  robot, no rate readouts), prediction.horizon one to four frames (0.04-0.16 s): the share of
  frames after 10 s that F_ahead's 95 % predictive interval, written h earlier, covers: 1.96
  F_ahead_predictive_std, the spread of the tracker position about F_ahead (a frame carries the
  tracker's noise, which F_ahead_std, the true position's, leaves out). Goal 90-98 % on each
  record, pooled over its points and horizons.

    python benchmarks/uncertainty.py [--seeds 8] [--fmus DIR] [--json PATH] [--strict]

Prints the tables and writes JSON (default benchmarks/results/uncertainty.json); exits 1 when a
goal fails only with --strict. Without --fmus the FMUs are built into a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from closed_loop import DT, shipped_run

from orchestration.analysis import metrics as m
from orchestration.runs import replay
from orchestration.runs.recorded_motion import read
from orchestration.runs.scenarios import SHIPPED, Scenario, load

Z95 = 1.96
AFTER = 10.0  # s
COVERAGE_GOAL, NEES_GOAL = (0.90, 0.98), (2.5, 3.5)
SCENARIOS = {"phantom": "stationary", "porcine": "porcine"}
RECORDS = {"phantom": "heart-phantom-stereo.csv", "in vivo": "heart-invivo-stereo-600.csv"}
FRAMES = (1, 2, 3, 4)  # horizons of the recorded tracks, in frames
QUANTITIES = ("E", "F", "F_ahead")


def _within(error: np.ndarray, std: np.ndarray) -> np.ndarray:
    return np.abs(error) <= Z95 * std


def testbed_run(r: dict, horizon: float) -> dict[str, np.ndarray]:
    """One run's per-step hits (steps after AFTER, by quantity: (steps, 3) booleans) and E's NEES."""
    late = np.nonzero(r["time"] > AFTER)[0]
    shift = int(round(horizon / DT))
    ahead = late[late + shift < len(r["time"])]
    E, E_std = m.vectors(r, "E.")[late], m.vectors(r, "E_std.")[late]
    error = E - m.vectors(r, "truth.E.")[late]
    hits = {"E": _within(error, E_std),
            "F": _within(m.vectors(r, "F.")[late] - m.vectors(r, "truth.F.")[late], m.vectors(r, "F_std.")[late]),
            "F_ahead": _within(m.vectors(r, "F_ahead.")[ahead] - m.vectors(r, "truth.F.")[ahead + shift],
                               m.vectors(r, "F_ahead_std.")[ahead])}
    hits["cardiac_phase"] = _within(m.cardiac_phase_error(r["cardiac_phase"][late], r["truth.cardiac_phase"][late]),
                                    r["cardiac_phase_std"][late])
    hits["heart_rate"] = _within(r["heart_rate_est"][late] - r["truth.heart_rate"][late], r["heart_rate_std"][late])
    hits["nees"] = np.sum((error / E_std) ** 2, axis=1)
    return hits


def testbed(name: str, seeds: int) -> dict:
    scenario = SCENARIOS[name]
    duration = load(scenario).duration
    pooled: dict[str, list] = {}
    for seed in range(1, seeds + 1):
        r, _ = shipped_run(scenario, duration, seed)
        for key, value in testbed_run(r, r["estimator"].params.prediction_horizon).items():
            pooled.setdefault(key, []).append(value)
    joined = {k: np.concatenate(v) for k, v in pooled.items()}
    row = {q: [float(c) for c in joined[q].mean(axis=0)] for q in QUANTITIES}
    row.update({"E NEES": float(joined["nees"].mean()),
                "cardiac_phase": float(joined["cardiac_phase"].mean()),
                "heart_rate": float(joined["heart_rate"].mean()),
                "scenario": scenario, "duration_s": duration, "seeds": seeds})
    return row


def recorded(estimator_fmu: Path, name: str) -> dict:
    """F_ahead's coverage of the recorded frame h later, per horizon (frames) and pooled."""
    from fmpy import read_model_description
    path = SHIPPED.parent / "data" / RECORDS[name]
    track = read(path)
    inputs = [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]
    per_horizon, hits = {}, []
    for frames in FRAMES:
        horizon = frames * track.frame_step
        covered = []
        for point in range(len(track.points)):
            scenario = Scenario(name=f"point{point}", kind="replay", duration=float(track.time[-1]) + 1.0,
                                step_size=track.frame_step, replay={"file": path.name, "point": point},
                                estimator={"prediction.horizon": horizon})
            table = replay.simulate(estimator_fmu, replay.replay_inputs(scenario, inputs), scenario.step_size,
                                    scenario.start_values("estimator"))
            late = np.nonzero(np.asarray(table.time) > AFTER)[0]
            late = late[late + frames < len(track.time)]
            error = m.vectors(table, "F_ahead.")[late] - track.point(point)[late + frames]
            # the frame carries the tracker's noise: F_ahead's predictive interval for it
            covered.append(_within(error, m.vectors(table, "F_ahead_predictive_std.")[late]))
        joined = np.concatenate(covered)
        per_horizon[f"{horizon:.2f}"] = [float(c) for c in joined.mean(axis=0)]
        hits.append(joined)
    pooled = np.concatenate(hits)
    return {"per_horizon": per_horizon, "pooled": [float(c) for c in pooled.mean(axis=0)],
            "pooled_all_axes": float(pooled.mean()), "points": len(track.points)}


def _in(value: float, goal: tuple[float, float]) -> bool:
    return goal[0] <= value <= goal[1]


def verdicts(bed: dict, records: dict) -> dict[str, bool]:
    out = {}
    for name, row in bed.items():
        for q in QUANTITIES:
            out[f"{name} {q} coverage"] = all(_in(c, COVERAGE_GOAL) for c in row[q])
        out[f"{name} E NEES"] = _in(row["E NEES"], NEES_GOAL)
    for name, row in records.items():
        out[f"{name} record F_ahead coverage"] = all(_in(c, COVERAGE_GOAL) for c in row["pooled"])
    return out


def _cells(values: list[float]) -> str:
    return " ".join(f"{100 * v:5.1f}" for v in values)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--fmus", type=Path, help="folder of built FMUs (default: build into a temporary folder)")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "uncertainty.json")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    args = parser.parse_args()
    bed = {name: testbed(name, args.seeds) for name in SCENARIOS}
    with tempfile.TemporaryDirectory() as scratch:
        fmus = args.fmus or Path(scratch)
        if args.fmus is None:
            from fmu_common.build import build_all
            build_all(fmus)
        records = {name: recorded(fmus / "HeartLanderEstimator.fmu", name) for name in RECORDS}
    passed = verdicts(bed, records)
    print(f"test bed, {args.seeds} seeds, after {AFTER:g} s: share within 1.96 sigma [%] (x y z); goal "
          f"{100 * COVERAGE_GOAL[0]:g}-{100 * COVERAGE_GOAL[1]:g} %, E NEES {NEES_GOAL[0]}-{NEES_GOAL[1]}")
    print(f"{'':<10}{'E':>18}{'F':>18}{'F_ahead':>18}{'E NEES':>8}{'cardiac phase':>15}{'heart rate':>12}")
    for name, row in bed.items():
        print(f"{name:<10}" + "".join(f"{_cells(row[q]):>18}" for q in QUANTITIES)
              + f"{row['E NEES']:>8.2f}{100 * row['cardiac_phase']:>15.1f}{100 * row['heart_rate']:>12.1f}")
    print("\nrecorded tracks, after 10 s: F_ahead's 95 % predictive interval covering the frame h later [%] (x y z)")
    print(f"{'':<10}" + "".join(f"{f'h = {k * 0.04:.2f} s':>18}" for k in FRAMES) + f"{'pooled':>18}")
    for name, row in records.items():
        print(f"{name:<10}" + "".join(f"{_cells(v):>18}" for v in row["per_horizon"].values())
              + f"{_cells(row['pooled']):>18}")
    print()
    for goal, ok in passed.items():
        print(f"  {goal:<36} {'PASS' if ok else 'FAIL'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "uncertainty", "seeds": args.seeds, "after_s": AFTER,
                                     "coverage_goal": COVERAGE_GOAL, "nees_goal": NEES_GOAL, "testbed": bed,
                                     "recorded": records, "goals": passed, "passed": all(passed.values())},
                                    indent=2) + "\n")
    print(f"wrote {args.json}")
    return 1 if args.strict and not all(passed.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
