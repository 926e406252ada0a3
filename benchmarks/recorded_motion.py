"""Recorded heart motion: the estimator FMU against reference predictors on three records.

The estimator FMU runs only through FMI (fmpy), replayed as a still robot's tracker at its
defaults (orchestration/runs/replay.py: row k's outputs have seen frames up to k - 1), on

  phantom  the four points of orchestration/runs/data/heart-phantom-stereo.csv (750 frames);
  in vivo  the four points of heart-invivo-stereo-600.csv (600 frames, scored on 480-599);
  porcine  the plant FMU's truth.F under porcine.toml's plant settings with no steps, 30 s
           sampled at 25 fps, 0.1 mm of noise added, seeds 1-8 (orchestration/runs/plant_record.py);

each without readouts and with them: in vivo ecg.valid and ventilator.valid true, heart_rate
1.695 Hz (the middle of the batch fit's 1.66-1.73 Hz), resp_rate 0.167 Hz; phantom heart_rate
1.49 Hz (the data README's, the batch fit's 1.489 Hz) and resp_rate the median over the points
of the whole record's batch fit; porcine the plant's own readouts, frame by frame.

Scored on each record's last fifth, 3-D RMS against the recorded frame [mm], by lead L (the
frame predicted L frames past the last frame seen): F at L = 1 (one frame ahead), F_ahead at
prediction.horizon 0.08 and 0.16 s (L = 3 and 5: 0.12 and 0.2 s past the last frame seen),
beside holding the last frame L frames and AR(12) fitted directly for each lead on the first
four fifths (orchestration/analysis/predictors.py). heart_rate_est after 10 s: its mean
relative distance to the truth (in vivo: the interval 1.66-1.73 Hz; phantom 1.49 Hz; porcine:
truth.heart_rate frame by frame), and whether it was a half or a double: nearer a half or a
double of the truth (the interval's middle) than the truth itself, for longer than 1 s in a row
(longer than a beat: a rate that follows an ectopic beat one beat late is no octave error). The
share of frames with status REJECTED, and a still robot's E RMS about its mean after 10 s. Each goal of issue 22 becomes a PASS/FAIL row.

The phantom's own table: every point one frame ahead against hold, AR(12) and a batch Fourier
fit (extrapolated, and the whole record's residual), checked against the data README (hold
0.82-1.19 mm, AR(12) 0.35-0.57 mm, Fourier residual 0.36-0.80 mm); goal F <= 0.9 x hold and
<= 1.1 x AR(12). Prediction ahead on the phantom: F_ahead (prediction.horizon h = 0.04-0.16 s)
against the phantom plant's truth.F at t + h, closed loop (the `stationary` scenario, after
10 s), beside F held for h; and the record h later, beside holding the last frame (0.1 and
0.15 s fall between frames, where the record is interpolated linearly, which averages two
frames' noise: those rows read somewhat low).

    python benchmarks/recorded_motion.py [--fmus DIR] [--json PATH] [--jobs N] [--quick] [--strict]

--quick: porcine seeds 1-2 and no closed loops, written to recorded_motion-quick.json unless
--json says otherwise (the docs' tables read the full run's JSON). --jobs: the replays run in a
process pool of N workers (default 2). Exits 1 when a goal fails only with --strict. Without
--fmus the FMUs are built from the current sources into a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from fmu_common.build import build_all
from orchestration.analysis import predictors as p
from orchestration.analysis.metrics import vectors
from orchestration.analysis.recorded_goals import HORIZON_OF_LEAD, LEADS, LIMITS, goals, score_track
from orchestration.cosim.record import Record
from orchestration.runs import plant_record, replay
from orchestration.runs.recorded_motion import DATA, read
from orchestration.runs.scenarios import Scenario
from orchestration.runs.simulation import simulate

MAX_TO_HOLD, MAX_TO_AR = LIMITS["phantom_to_hold"], LIMITS["phantom_to_ar"]  # the phantom's goal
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
    fit = phantom_fit(point)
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


# --- the three records --------------------------------------------------------------------------

INVIVO_FILE = "heart-invivo-stereo-600.csv"
INVIVO_BAND = (1.66, 1.73)  # Hz: the batch fit's heart rate over the whole recording
INVIVO_READOUTS = {"heart_rate": 1.695, "resp_rate": 0.167}
PHANTOM_HEART_RATE = 1.49   # Hz
PORCINE_SEEDS = range(1, 9)


@dataclass
class Track:
    """One point or seed of a record: its frames, the estimator's inputs without and with
    readouts, and the heart rate's truth (an interval, or per frame)."""
    record: str
    name: str
    z: np.ndarray
    inputs: dict[bool, replay.ReplayInputs]
    rate_truth: tuple[float, float] | np.ndarray


@cache
def phantom_fit(point: int) -> p.FourierFit:
    record = read()
    return p.fit_fourier(record.time, record.point(point))


def phantom_readouts() -> dict[str, float]:
    respiration = float(np.median([phantom_fit(k).respiration_hz for k in range(4)]))
    return {"heart_rate": PHANTOM_HEART_RATE, "resp_rate": respiration}


def input_names(estimator_fmu: Path) -> list[str]:
    return [v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"]


def csv_tracks(estimator_fmu: Path, record: str, file: str, readouts: dict[str, float],
               rate_truth: tuple[float, float]) -> list[Track]:
    names, points = input_names(estimator_fmu), read(replay.DATA_DIR / file)
    given = {"ecg.valid": True, "ventilator.valid": True, **readouts}
    tracks = []
    for k in range(len(points.points)):
        inputs = {}
        for with_readouts in (False, True):
            scenario = Scenario(name=f"{record} point {k}", kind="replay", duration=1e9, step_size=0.04,
                                replay={"file": file, "point": k}, inputs=given if with_readouts else {})
            inputs[with_readouts] = replay.replay_inputs(scenario, names)
        tracks.append(Track(record, f"point {k}", points.point(k), inputs, rate_truth))
    return tracks


def porcine_tracks(fmus: Path, seeds, pool: ProcessPoolExecutor) -> list[Track]:
    names = input_names(fmus / "HeartLanderEstimator.fmu")
    plant = fmus / "HeartLanderPlant.fmu"
    tracks = []
    for seed, sampled in zip(seeds, pool.map(plant_record.sample, [plant] * len(seeds), seeds)):
        inputs = {w: plant_record.replay_inputs(sampled, names, w) for w in (False, True)}
        tracks.append(Track("porcine", f"seed {seed}", sampled.z, inputs, sampled.heart_rate))
    return tracks


def run_replay(estimator_fmu: Path, inputs: replay.ReplayInputs, horizon: float) -> dict[str, np.ndarray]:
    """One replay through the FMU: F, F_ahead, heart_rate_est, whether status was REJECTED, and E."""
    table = replay.simulate(estimator_fmu, inputs, 0.04, {replay.HORIZON: horizon})
    rejected = table.enumerations["status"]["REJECTED"]
    return {"F": vectors(table, "F."), "F_ahead": vectors(table, "F_ahead."), "E": vectors(table, "E."),
            "heart_rate_est": np.array(table["heart_rate_est"]), "rejected": np.array(table["status"]) == rejected}


def replays(estimator_fmu: Path, tracks: list[Track], pool: ProcessPoolExecutor) -> list[dict]:
    """Per track, per readouts (False, True), per lead ahead: the replay's outputs."""
    jobs = [(t, w, lead) for t in tracks for w in (False, True) for lead in HORIZON_OF_LEAD]
    runs = pool.map(run_replay, [estimator_fmu] * len(jobs), [t.inputs[w] for t, w, _ in jobs],
                    [HORIZON_OF_LEAD[lead] for *_, lead in jobs])
    out = [{False: {}, True: {}} for _ in tracks]
    index = {id(t): i for i, t in enumerate(tracks)}
    for (track, with_readouts, lead), run in zip(jobs, runs):
        out[index[id(track)]][with_readouts][lead] = run
    return out


def records(fmus: Path, seeds, jobs: int) -> dict:
    """Every track of the three records scored, and the goals."""
    estimator_fmu = fmus / "HeartLanderEstimator.fmu"
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        phantom = phantom_readouts()
        tracks = (csv_tracks(estimator_fmu, "phantom", DATA.name, phantom, (PHANTOM_HEART_RATE,) * 2)
                  + csv_tracks(estimator_fmu, "in vivo", INVIVO_FILE, INVIVO_READOUTS, INVIVO_BAND)
                  + porcine_tracks(fmus, list(seeds), pool))
        outputs = replays(estimator_fmu, tracks, pool)
    scores = [score_track(t.record, t.name, t.z, t.rate_truth, o) for t, o in zip(tracks, outputs)]
    return {"tracks": scores, "goals": goals(scores), "readouts": {"phantom": phantom, "in vivo": INVIVO_READOUTS},
            "porcine_seeds": list(seeds), "limits": LIMITS, "leads": LEADS, "horizons_s": HORIZON_OF_LEAD}


def print_records(result: dict) -> None:
    print("three records, last fifth, 3-D RMS [mm] by lead past the last frame seen; x: ratio to AR(12) direct")
    head = f"{'record':<9}{'track':<9}{'readouts':<13}" + "".join(
        f"{'F ' + LEADS[L]:>14}{'hold':>7}{'AR12':>7}{'x AR':>6}" for L in LEADS) + f"{'rate %':>8}{'octave':>7}{'rej %':>7}{'E mm':>7}"
    print(head)
    for s in result["tracks"]:
        for case in ("no readouts", "readouts"):
            r = s[case]
            cells = "".join(f"{r['F'][L]:>14.3f}{s['hold'][L]:>7.3f}{s['AR(12)'][L]:>7.3f}{r['to_ar'][L]:>6.2f}"
                            for L in LEADS)
            print(f"{s['record']:<9}{s['track']:<9}{case:<13}{cells}{100 * r['rate']['error']:>8.1f}"
                  f"{'yes' if r['rate']['octave'] else 'no':>7}{100 * r['rejected']:>7.2f}{r['E_rms']:>7.3f}")
    print("\ngoals of issue 22")
    for g in result["goals"]:
        print(f"  {'PASS' if g['pass'] else 'FAIL'}  {g['goal']}: {g['measured']}")


def phantom_table(estimator_fmu: Path, fmus: Path, closed_loops: bool) -> dict:
    """The phantom's own table and prediction ahead (module docstring)."""
    scores = {point: score_point(estimator_fmu, point) for point in range(4)}
    verdicts = {}
    for point, s in scores.items():
        to_hold, to_ar = s["F"] / s["hold"], s["F"] / s["AR(12)"]
        verdicts[point] = {"F_to_hold": to_hold, "F_to_ar12": to_ar,
                           "pass": to_hold <= MAX_TO_HOLD and to_ar <= MAX_TO_AR}
    plant = {h: plant_ahead(fmus, h) for h in HORIZONS} if closed_loops else {}
    recorded = {h: {point: recorded_ahead(estimator_fmu, point, h) for point in range(4)} for h in HORIZONS}
    return {"scores_mm": scores, "goal": verdicts, "phantom_passed": all(v["pass"] for v in verdicts.values()),
            "readme_ranges_mm": README, "max_to_hold": MAX_TO_HOLD, "max_to_ar12": MAX_TO_AR,
            "frame_step_s": read().frame_step, "ahead_mm": {"plant": plant, "recorded": recorded}}


def print_phantom(r: dict) -> None:
    columns = ("F", "hold", "AR(12)", "Fourier", "Fourier residual")
    print("\nphantom, one frame ahead (0.04 s) on the last fifth, 3-D RMS [mm]; Fourier residual: whole record")
    print(f"{'point':<7}" + "".join(f"{c:>18}" for c in columns) + f"{'F / hold':>10}{'F / AR':>8}  goal")
    for point, s in r["scores_mm"].items():
        v = r["goal"][point]
        print(f"{point:<7}" + "".join(f"{s[c]:>18.3f}" for c in columns)
              + f"{v['F_to_hold']:>10.3f}{v['F_to_ar12']:>8.3f}  {'PASS' if v['pass'] else 'FAIL'}")
    for name, (low, high) in README.items():
        values = [s[name] for s in r["scores_mm"].values()]
        print(f"  {name:<18} measured {min(values):.3f}-{max(values):.3f}   README {low:.2f}-{high:.2f}")
    plant, recorded = r["ahead_mm"]["plant"], r["ahead_mm"]["recorded"]
    print("\nphantom, prediction ahead, 3-D RMS [mm]: plant closed loop against truth.F(t + h); points 0-3 against"
          " the frame at t + h")
    for h in HORIZONS:
        cells = "".join(f"{recorded[h][k]['F_ahead']:>12.3f}{recorded[h][k]['hold']:>10.3f}" for k in range(4))
        closed = f"{plant[h]['F_ahead']:>14.3f}{plant[h]['F held']:>14.3f}" if plant else f"{'-':>14}{'-':>14}"
        print(f"{h:<7.2f}{closed}{cells}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, help="folder of built FMUs (default: build into a temporary folder)")
    parser.add_argument("--json", type=Path, help="default benchmarks/results/recorded_motion[-quick].json")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes for the replays (default 2)")
    parser.add_argument("--quick", action="store_true", help="porcine seeds 1-2, no closed loops")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal fails")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    results = Path(__file__).parent / "results"
    path = args.json or results / ("recorded_motion-quick.json" if args.quick else "recorded_motion.json")
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        fmus = args.fmus or Path(scratch)
        if args.fmus is None:
            build_all(fmus)
        three = records(fmus, PORCINE_SEEDS[:2] if args.quick else PORCINE_SEEDS, args.jobs)
        phantom = phantom_table(fmus / "HeartLanderEstimator.fmu", fmus, not args.quick)
    print_records(three)
    print_phantom(phantom)
    passed = all(g["pass"] for g in three["goals"]) and phantom["phantom_passed"]
    seconds = time.perf_counter() - started
    print(f"\nall goals: {'PASS' if passed else 'FAIL'} ({seconds:.0f} s)")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "recorded_motion", "quick": args.quick, "passed": passed,
                                "seconds": seconds, "records": three, **phantom}, indent=1, default=_plain) + "\n")
    print(f"wrote {path}")
    return 1 if args.strict and not passed else 0


def _plain(value):
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, range):
        return list(value)
    raise TypeError(f"not JSON: {type(value).__name__}")


if __name__ == "__main__":
    sys.exit(main())
