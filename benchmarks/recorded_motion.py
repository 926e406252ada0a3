"""Recorded heart motion: the estimator FMU against reference predictors, one frame ahead.

On each of the four points of orchestration/runs/data/heart-phantom-stereo.csv (a beating-heart
phantom tracked at 25 fps), scored side by side on the same frames, the last fifth of the
record (3-D RMS against the recorded frame, mm):
  F        the estimator FMU's F output, replayed as a still robot's tracker with default
           settings and no rate readouts (orchestration/runs/replay.py)
  hold     the last frame
  AR(12)   per axis, fitted by least squares on the first four fifths
  Fourier  a batch fit (3 respiration, 5 cardiac harmonics, both frequencies fitted) of the
           first four fifths, extrapolated; and the whole record's residual about its own fit
The goal on every point: F <= 0.9 x hold and F <= 1.1 x AR(12). The baselines are
checked against the data README's (hold 0.82-1.19 mm, AR(12) 0.35-0.57 mm, Fourier residual
0.36-0.80 mm).

Prediction ahead: F_ahead (prediction.horizon h = 0.04, 0.1, 0.15 s) against
  the phantom plant's truth.F at t + h, closed loop (the `stationary` scenario, after 10 s),
  beside F itself held for h (no compensation);
  the record h later, beside holding the last frame: at 0.04, 0.08, 0.12 and 0.16 s that is
  a recorded frame; 0.1 and 0.15 s fall between frames, where the record is interpolated
  linearly (which averages two frames' noise, so those two rows read somewhat low).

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

from fmu_common.build import build_all
from orchestration.analysis import predictors as p
from orchestration.analysis.metrics import vectors
from orchestration.cosim.record import Record
from orchestration.runs import replay
from orchestration.runs.recorded_motion import DATA, read
from orchestration.runs.scenarios import Scenario
from orchestration.runs.simulation import simulate

MAX_TO_HOLD, MAX_TO_AR = 0.9, 1.1  # the goal
HORIZONS = (0.04, 0.08, 0.1, 0.12, 0.15, 0.16)  # s: the required 0.04, 0.1, 0.15 and whole frames beside
PLANT_STEP = 0.01  # s
README = {"hold": (0.82, 1.19), "AR(12)": (0.35, 0.57), "Fourier residual": (0.36, 0.80)}


def replay_point(estimator_fmu: Path, point: int, estimator: dict | None = None) -> Record:
    """The estimator FMU over one recorded point: the result's columns by name."""
    scenario = Scenario(name=f"point{point}", kind="replay", duration=1e9, step_size=0.04,
                        replay={"file": DATA.name, "point": point}, estimator=dict(estimator or {}))
    names = [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]
    result = replay.simulate(estimator_fmu, replay.replay_inputs(scenario, names), scenario.step_size,
                             scenario.start_values("estimator"))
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


def plant_ahead(fmus: Path, horizon: float) -> dict[str, float]:
    """Closed loop on the phantom: F_ahead at t and F at t against truth.F at t + h, after 10 s."""
    result = simulate(fmus / "HeartLanderPlant.fmu", fmus / "HeartLanderEstimator.fmu", 30.0, PLANT_STEP,
                      plant_start={"seed": 1}, estimator_start={"prediction.horizon": horizon})
    shift = int(round(horizon / PLANT_STEP))
    late = np.nonzero(result.time > 10.0)[0]
    late = late[late + shift < len(result.time)]
    truth = vectors(result, "truth.F.")[late + shift]
    return {"F_ahead": p.rms3(vectors(result, "F_ahead.")[late] - truth),
            "F held": p.rms3(vectors(result, "F.")[late] - truth)}


def recorded_ahead(estimator_fmu: Path, point: int, horizon: float) -> dict[str, float]:
    """The 25 fps replay: F_ahead at t_k against the record at t_k + h, over the last fifth,
    beside the last frame the filter had (k - 1)."""
    table = replay_point(estimator_fmu, point, {"prediction.horizon": horizon})
    t, track = table.time, read().point(point)
    split = p.split_index(len(t))
    return {"F_ahead": replay.ahead_error(t, track, vectors(table, "F_ahead."), horizon, split),
            "hold": replay.ahead_error(t, track, np.roll(track, 1, axis=0), horizon, split)}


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
        estimator_fmu = fmus / "HeartLanderEstimator.fmu"
        scores = {point: score_point(estimator_fmu, point) for point in range(4)}
        plant = {h: plant_ahead(fmus, h) for h in HORIZONS}
        recorded = {h: {point: recorded_ahead(estimator_fmu, point, h) for point in range(4)} for h in HORIZONS}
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
    print("\nprediction ahead, 3-D RMS [mm]: phantom plant (closed loop, after 10 s) against truth.F(t + h);"
          "\nrecorded points 0-3 (last fifth) against the frame at t + h")
    print(f"{'h [s]':<7}{'plant F_ahead':>14}{'plant F held':>14}" + "".join(f"{f'pt{k} F_ahead':>12}{f'pt{k} hold':>10}" for k in range(4)))
    for h in HORIZONS:
        cells = "".join(f"{recorded[h][k]['F_ahead']:>12.3f}{recorded[h][k]['hold']:>10.3f}" for k in range(4))
        label = f"{h:.2f}" + ("" if abs(h / 0.04 - round(h / 0.04)) < 1e-9 else "*")
        print(f"{label:<7}{plant[h]['F_ahead']:>14.3f}{plant[h]['F held']:>14.3f}{cells}")
    print("  * between recorded frames: the record interpolated linearly (two frames' noise averaged)")
    passed = all(v["pass"] for v in verdicts.values())
    print(f"\ngoal (every point: F <= {MAX_TO_HOLD} x hold and <= {MAX_TO_AR} x AR(12)): {'PASS' if passed else 'FAIL'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "recorded_motion", "scores_mm": scores, "goal": verdicts,
                                     "passed": passed, "readme_ranges_mm": README, "max_to_hold": MAX_TO_HOLD,
                                     "max_to_ar12": MAX_TO_AR, "frame_step_s": read().frame_step,
                                     "ahead_mm": {"plant": plant, "recorded": recorded}}, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 1 if args.strict and not passed else 0


if __name__ == "__main__":
    sys.exit(main())
