"""The rates found in the motion (estimator_fmu.motion_rates): heart_rate_est without readouts.

The estimator core at its defaults, replayed in process as a still robot's tracker (as the
`replay` scenario plays the FMU), after 10 s:

  in vivo   orchestration/runs/data/heart-invivo-stereo-600.csv, 4 points, 25 fps; the goal:
            heart_rate_est within 3 % of the batch fit's 1.66-1.73 Hz (the mean distance to that
            band), also with the readouts (heart_rate 1.695 Hz, resp_rate 0.167 Hz)
  porcine   the plant's truth.F under porcine.toml's plant settings with no steps, 0.1 mm of
            noise, seeds 1-8, at 25 fps and at 100 Hz (research/nonperiodic/records.py); the goal:
            within 3 % of truth.heart_rate. Both readings are scored: the mean rate against the
            truth's mean, and sample by sample (the mean relative error), beside the truth's own
            spread about its median (the floor of any estimate that does not time each beat)
  octave    samples more than an octave (a ratio beyond 1.6) from the true rate (in vivo 1.695 Hz,
            porcine the truth's median over the last 5 s): never

at 5 and at 8 cardiac harmonics per axis.

    python benchmarks/motion_rates.py [--json PATH] [--strict]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from estimator_fmu.estimator import Estimator  # noqa: E402
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS  # noqa: E402
from estimator_fmu.parameters import EstimatorParameters  # noqa: E402
from fmu_common.parameters import declared  # noqa: E402
from orchestration.runs.recorded_motion import DATA, read  # noqa: E402
from orchestration.runs.replay import STILL_NO_READOUTS  # noqa: E402

INVIVO = DATA.parent / "heart-invivo-stereo-600.csv"
INVIVO_BAND = (1.66, 1.73)  # Hz: the batch fit's heart rate
INVIVO_READOUTS = {"ecg.valid": True, "heart_rate": 1.695, "ventilator.valid": True, "resp_rate": 0.167}
AFTER = 10.0  # s
GOAL = 0.03
OCTAVE = 1.6
HARMONICS = (5, 8)
JSON = ROOT / "benchmarks" / "results" / "motion_rates.json"


def parameters(harmonics: int | None = None, **by_name) -> EstimatorParameters:
    names = {meta["name"]: f.name for f, meta in declared(EstimatorParameters())}
    if harmonics is not None:
        by_name.update({f"harmonics.cardiac.{a}": harmonics for a in "xyz"})
    return EstimatorParameters(**{names[k]: v for k, v in by_name.items()})


def heart_rate_est(track: np.ndarray, dt: float, params: EstimatorParameters,
                   readouts: dict | None = None) -> np.ndarray:
    """heart_rate_est in row k, frame k taken as the replay takes it (the filter starts on frame 0)."""
    inputs = {**{n: INPUT_STARTS[n] for n in INPUT_NAMES}, **STILL_NO_READOUTS, **(readouts or {})}
    inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[0].tolist()))
    estimator = Estimator(params, inputs)
    rates = [estimator.outputs["heart_rate_est"]]
    for k in range(len(track) - 1):
        inputs.update(zip(("tracker.x", "tracker.y", "tracker.z"), track[k].tolist()))
        estimator.step(inputs, dt)
        rates.append(estimator.outputs["heart_rate_est"])
    return np.array(rates)


def octave_errors(estimate: np.ndarray, truth: np.ndarray) -> int:
    ratio = estimate / truth
    return int(np.count_nonzero((ratio > OCTAVE) | (ratio < 1.0 / OCTAVE)))


def invivo_row(point: int, harmonics: int | None = None, readouts: dict | None = None) -> dict:
    record = read(INVIVO)
    rates = heart_rate_est(record.point(point), record.frame_step, parameters(harmonics), readouts)
    after = rates[int(round(AFTER / record.frame_step)):]
    low, high = INVIVO_BAND
    distance = np.where(after < low, (low - after) / low, np.where(after > high, (after - high) / high, 0.0))
    return {"mean": float(after.mean()), "low": float(after.min()), "high": float(after.max()),
            "distance": float(distance.mean()), "octave": octave_errors(after, np.full(len(after), sum(INVIVO_BAND) / 2))}


def porcine_row(seed: int, frame_step: float, harmonics: int | None = None) -> dict:
    from research.nonperiodic.records import porcine
    track = porcine(range(seed, seed + 1), frame_step)[0]
    rates = heart_rate_est(track.z, frame_step, parameters(harmonics))
    k, window = int(round(AFTER / frame_step)), int(round(5.0 / frame_step))
    after, truth = rates[k:], track.heart_rate[k:]
    median = np.array([np.median(track.heart_rate[max(0, i - window):i + 1]) for i in range(k, len(rates))])
    return {"mean": abs(float(after.mean() / truth.mean()) - 1.0), "sample": float(np.abs(after / truth - 1.0).mean()),
            "spread": float(np.abs(truth / np.median(truth) - 1.0).mean()), "octave": octave_errors(after, median)}


def measure() -> dict:
    results: dict = {}
    for h in HARMONICS:
        results[f"invivo-h{h}"] = [invivo_row(p, h) for p in range(4)]
        results[f"invivo-readouts-h{h}"] = [invivo_row(p, h, INVIVO_READOUTS) for p in range(4)]
        for step, tag in ((0.04, "25fps"), (0.01, "100hz")):
            results[f"porcine-{tag}-h{h}"] = [porcine_row(s, step, h) for s in range(1, 9)]
    return results


def verdicts(results: dict) -> list[tuple[str, bool, str]]:
    rows = []
    for h in HARMONICS:
        for case in ("invivo", "invivo-readouts"):
            r = results[f"{case}-h{h}"]
            worst = max(x["distance"] for x in r)
            rows.append((f"{case}, {h} harmonics: mean distance to 1.66-1.73 Hz <= 3 %", worst <= GOAL,
                         f"{100 * min(x['distance'] for x in r):.2f}-{100 * worst:.2f} %, "
                         f"{min(x['mean'] for x in r):.3f}-{max(x['mean'] for x in r):.3f} Hz"))
        for tag in ("25fps", "100hz"):
            r = results[f"porcine-{tag}-h{h}"]
            rows.append((f"porcine {tag}, {h} harmonics: the mean rate within 3 % of the truth's", max(x["mean"] for x in r) <= GOAL,
                         f"{100 * min(x['mean'] for x in r):.2f}-{100 * max(x['mean'] for x in r):.2f} %"))
            rows.append((f"porcine {tag}, {h} harmonics: per sample within 3 % (mean relative error)",
                         max(x["sample"] for x in r) <= GOAL,
                         f"{100 * min(x['sample'] for x in r):.2f}-{100 * max(x['sample'] for x in r):.2f} % "
                         f"(the truth about its median: {100 * min(x['spread'] for x in r):.2f}-"
                         f"{100 * max(x['spread'] for x in r):.2f} %)"))
    octaves = sum(x["octave"] for rows_ in results.values() for x in rows_)
    rows.append(("never a half or a double, any record, seed, harmonics", octaves == 0, f"{octaves} samples"))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=JSON)
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    args = parser.parse_args()
    results = measure()
    rows = verdicts(results)
    print("| goal | result | measured |\n| --- | --- | --- |")
    for goal, ok, measured in rows:
        print(f"| {goal} | {'PASS' if ok else 'FAIL'} | {measured} |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"results": results, "goals": [dict(goal=g, passed=ok, measured=m) for g, ok, m in rows]},
                                    indent=1))
    return 1 if args.strict and not all(ok for _, ok, _ in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
