"""Recorded heart motion: the estimator FMU against reference predictors, one frame ahead.

On each of the four points of orchestration/data/heart-phantom-stereo.csv (a beating-heart
phantom tracked at 25 fps), scored side by side on the same frames, the last fifth of the
record (3-D RMS against the recorded frame, mm):
  F        the estimator FMU's F output, replayed as a still robot's tracker with default
           settings and no rate readouts (orchestration/replay.py)
  hold     the last frame
  AR(12)   per axis, fitted by least squares on the first four fifths
  Fourier  a batch fit (3 respiration, 5 cardiac harmonics, both frequencies fitted) of the
           first four fifths, extrapolated; and the whole record's residual about its own fit
The issue's goal on every point: F <= 0.9 x hold and F <= 1.1 x AR(12). The baselines are
checked against the data README's (hold 0.82-1.19 mm, AR(12) 0.35-0.57 mm, Fourier residual
0.36-0.80 mm).

    python benchmarks/recorded_motion.py [--fmus DIR] [--json PATH] [--strict]

Exits 1 when a goal fails only with --strict. Without --fmus the FMUs are built from the
current sources into a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from orchestration import predictors as p
from orchestration import replay
from orchestration.build import build_all
from orchestration.record import Record
from orchestration.recorded_motion import DATA, read
from orchestration.scenarios import Scenario

MAX_TO_HOLD, MAX_TO_AR = 0.9, 1.1  # the goal
README = {"hold": (0.82, 1.19), "AR(12)": (0.35, 0.57), "Fourier residual": (0.36, 0.80)}


def replay_point(estimator_fmu: Path, point: int, estimator: dict | None = None) -> Record:
    """The estimator FMU over one recorded point: the result's columns by name."""
    scenario = Scenario(name=f"point{point}", kind="replay", duration=1e9, step_size=0.04,
                        replay={"file": DATA.name, "point": point}, estimator=dict(estimator or {}))
    names = [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]
    result = replay.simulate(estimator_fmu, replay.replay_inputs(scenario, names), scenario.step_size,
                             scenario.start_values("estimator"))
    if result.error:
        raise SystemExit(f"point {point}: {result.error}")
    return result


def score_point(estimator_fmu: Path, point: int) -> dict[str, float]:
    record = read()
    t, track = record.time, record.point(point)
    split = p.split_index(len(t))
    truth = track[split:]
    table = replay_point(estimator_fmu, point)
    F = np.column_stack([table[f"F.{a}"] for a in "xyz"])
    fit = p.fit_fourier(t, track)
    return {
        "F": p.rms3(F[split:] - truth),
        "hold": p.rms3(p.hold_one_frame(track, split) - truth),
        "AR(12)": p.rms3(p.ar_one_frame(track, split) - truth),
        "Fourier": p.rms3(p.fourier_one_frame(t, track, split) - truth),
        "Fourier residual": p.rms3(track - fit(t)),
        "Fourier cardiac Hz": fit.cardiac_hz, "Fourier respiration Hz": fit.respiration_hz,
        "F heart_rate_est Hz": float(table["heart_rate_est"][-1]),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, help="folder of built FMUs (default: build into a temporary folder)")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "recorded_motion.json")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        fmus = args.fmus or Path(scratch)
        if args.fmus is None:
            build_all(fmus)
        scores = {point: score_point(fmus / "HeartLanderEstimator.fmu", point) for point in range(4)}
    columns = ("F", "hold", "AR(12)", "Fourier", "Fourier residual")
    print("one frame ahead (0.04 s) on the last fifth, 3-D RMS [mm]; Fourier residual: whole record")
    print(f"{'point':<7}" + "".join(f"{c:>18}" for c in columns) + f"{'F / hold':>10}{'F / AR':>8}  goal")
    verdicts = {}
    for point, s in scores.items():
        to_hold, to_ar = s["F"] / s["hold"], s["F"] / s["AR(12)"]
        verdicts[point] = {"F_to_hold": to_hold, "F_to_ar12": to_ar,
                           "pass": to_hold <= MAX_TO_HOLD and to_ar <= MAX_TO_AR}
        print(f"{point:<7}" + "".join(f"{s[c]:>18.3f}" for c in columns)
              + f"{to_hold:>10.3f}{to_ar:>8.3f}  {'PASS' if verdicts[point]['pass'] else 'FAIL'}")
    print("\nbaselines against the data README (range over the four points, mm):")
    for name, (low, high) in README.items():
        values = [s[name] for s in scores.values()]
        print(f"  {name:<18} measured {min(values):.3f}-{max(values):.3f}   README {low:.2f}-{high:.2f}")
    cardiac = ", ".join(f"{s['Fourier cardiac Hz']:.4f}" for s in scores.values())
    respiration = ", ".join(f"{s['Fourier respiration Hz']:.3f}" for s in scores.values())
    print(f"  Fourier fit frequencies: cardiac {cardiac} Hz, respiration {respiration} Hz")
    passed = all(v["pass"] for v in verdicts.values())
    print(f"\ngoal (every point: F <= {MAX_TO_HOLD} x hold and <= {MAX_TO_AR} x AR(12)): {'PASS' if passed else 'FAIL'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "recorded_motion", "scores_mm": scores, "goal": verdicts,
                                     "passed": passed, "readme_ranges_mm": README}, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 1 if args.strict and not passed else 0


if __name__ == "__main__":
    sys.exit(main())
