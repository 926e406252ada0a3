"""F and F_ahead with and without the direct predictor (estimator_fmu.direct), on the records.

The estimator core at its defaults, replayed in process as a still robot's tracker exactly as the
replay scenario plays the FMU (research/nonperiodic/current.py), on each track of
  in vivo   the four points of orchestration/runs/data/heart-invivo-stereo-600.csv, without
            readouts and with the readouts heart_rate 1.695 Hz, resp_rate 0.167 Hz
  phantom   the four points of orchestration/runs/data/heart-phantom-stereo.csv
  porcine   the plant's truth.F (porcine.toml's plant, no steps, 0.1 mm noise) at 25 fps, seeds 1-8
scored as research/nonperiodic/scoring.py scores (3-D RMS, mm, on the last fifth: in vivo frames
480-599) at the leads L = 1, 3, 5 frames past the last frame seen (F; F_ahead with
prediction.horizon 0.08 and 0.16 s: 0.12 and 0.2 s), beside holding the last frame and AR(12)
fitted directly for each lead on the first four fifths.

The goals (issue 22): in vivo, every point, F below hold and at most 1.1 x AR(12), F_ahead 0.12
and 0.2 s at most 1.0 x AR(12); porcine, every seed, F at most 1.1 x AR(12); phantom, every
point, F at most 0.9 x hold and 1.1 x AR(12).

    python benchmarks/direct_prediction.py [--quick] [--json PATH] [--strict]

--quick: porcine seeds 1-2. Exits 1 when a goal fails only with --strict.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestration.runs.recorded_motion import DATA, read  # noqa: E402
from research.nonperiodic import current, records, scoring  # noqa: E402

INVIVO = DATA.parent / "heart-invivo-stereo-600.csv"
READOUTS = {"ecg.valid": True, "heart_rate": 1.695, "ventilator.valid": True, "resp_rate": 0.167}
FRAME = 0.04  # s
OFF = {"prediction.direct": False}


def tracks(case: str, quick: bool = False) -> list[tuple[str, np.ndarray]]:
    """(name, z (N, 3)) of each track of a case ("in vivo", "phantom", "porcine")."""
    if case == "porcine":
        return [(t.name, t.z) for t in records.porcine(range(1, 3) if quick else range(1, 9))]
    motion = read(INVIVO if case == "in vivo" else DATA)
    return [(f"point{k}", motion.point(k)) for k in range(len(motion.points))]


def score_track(z: np.ndarray, estimator: dict, readouts: dict | None) -> dict:
    """F / F_ahead's RMS by lead, and its ratios to hold and to AR(12) direct."""
    split = int(round(0.8 * len(z)))
    run = current.replay(z, FRAME, readouts, estimator)
    scores = scoring.score(z, run["predictions"], split)
    base = scoring.baselines(z, split)
    return {L: {"rms": scores[L], "x_hold": scores[L] / base["hold"][L], "x_ar": scores[L] / base["AR(12)"][L]}
            for L in scoring.LEADS}


def measure(quick: bool = False) -> dict:
    """Every case's tracks scored with the direct predictor on (the default) and off."""
    cases = {"in vivo": None, "in vivo + readouts": READOUTS, "phantom": None, "porcine": None}
    result = {}
    for case, readouts in cases.items():
        for name, z in tracks(case.split(" +")[0], quick):
            for setting, estimator in (("direct", {}), ("model", OFF)):
                result.setdefault(case, {}).setdefault(setting, {})[name] = score_track(z, estimator, readouts)
    return result


def goals(result: dict) -> list[tuple[str, bool, str]]:
    """(goal, passed, the worst ratios) of the direct predictor's scores."""
    def worst(case: str, lead: int, key: str) -> float:
        return max(s[lead][key] for s in result[case]["direct"].values())

    rows = []
    for case in ("in vivo", "in vivo + readouts"):
        hold1, ar1 = worst(case, 1, "x_hold"), worst(case, 1, "x_ar")
        rows.append((f"{case}: F one frame < hold and <= 1.1 x AR(12)", hold1 < 1.0 and ar1 <= 1.1,
                     f"{hold1:.3f} x hold, {ar1:.3f} x AR"))
        for lead, seconds in ((3, 0.12), (5, 0.2)):
            ratio = worst(case, lead, "x_ar")
            rows.append((f"{case}: F_ahead {seconds} s <= 1.0 x AR(12)", ratio <= 1.0, f"{ratio:.3f} x AR"))
    ratio = worst("porcine", 1, "x_ar")
    rows.append(("porcine 25 fps: F one frame <= 1.1 x AR(12)", ratio <= 1.1, f"{ratio:.3f} x AR"))
    hold1, ar1 = worst("phantom", 1, "x_hold"), worst("phantom", 1, "x_ar")
    rows.append(("phantom: F one frame <= 0.9 x hold and <= 1.1 x AR(12)", hold1 <= 0.9 and ar1 <= 1.1,
                 f"{hold1:.3f} x hold, {ar1:.3f} x AR"))
    return rows


def table(result: dict) -> str:
    lines = ["| case | F | L1 mm | x hold | x AR | L3 mm | x AR | L5 mm | x AR |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for case, settings in result.items():
        for setting, by_track in settings.items():
            for name, s in by_track.items():
                lines.append(f"| {case} {name} | {setting} | {s[1]['rms']:.3f} | {s[1]['x_hold']:.3f} | "
                             f"{s[1]['x_ar']:.3f} | {s[3]['rms']:.3f} | {s[3]['x_ar']:.3f} | {s[5]['rms']:.3f} | "
                             f"{s[5]['x_ar']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="porcine seeds 1-2")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "direct_prediction.json")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    args = parser.parse_args(argv)
    result = measure(args.quick)
    print(table(result))
    rows = goals(result)
    print("\n| goal | result | measured |\n| --- | --- | --- |")
    for goal, passed, measured in rows:
        print(f"| {goal} | {'PASS' if passed else 'FAIL'} | {measured} |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"scores": result, "goals": [dict(goal=g, passed=p, measured=m) for g, p, m in rows]},
                                    indent=1))
    return 1 if args.strict and not all(p for _, p, _ in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
