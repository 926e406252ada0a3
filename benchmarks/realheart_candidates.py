"""Candidate motion models for a heart that is not periodic, against each other and the goals.

Every candidate (research/nonperiodic/candidates.py) and the shipped estimator core (`current`,
replayed in process as a still robot's tracker, as the replay scenario plays the FMU, with its
aperiodic component D off; and `current+aperiodic`, the same as shipped, D on) is run on

  in vivo   the four points of heart-invivo-stereo-600.mat, 25 fps, scored on frames 480-599
            (nothing was tuned on them), without readouts and with heart_rate 1.695 Hz and
            resp_rate 0.167 Hz as readouts;
  phantom   the four points of heart-phantom-stereo.csv, scored on its last fifth;
  porcine   the plant core's truth.F under porcine.toml's plant settings with no steps, 25 fps,
            0.1 mm of noise, seeds 1-8, 30 s, scored on its last fifth; the rates also at 100 Hz.

Scores (research/nonperiodic/scoring.py): the 3-D RMS of the prediction of frame k made from
frames up to k - L, L = 1 (one frame ahead), 3 (F_ahead 0.12 s past the last frame seen) and 5
(0.2 s), against holding the last frame and an AR(12) fitted directly for each lead on the
frames before the scored ones. heart_rate_est after 10 s: its mean relative distance to the
reference (in vivo: the interval 1.66-1.73 Hz; phantom 1.49 Hz; porcine: truth.heart_rate
sample by sample, and the error of its mean), and whether any sample after 10 s is an octave
error (below 0.75 or above 1.33 of the reference, the truth's median on the porcine heart). The share of frames rejected by the gate;
E's RMS about its mean after 10 s.

    python benchmarks/realheart_candidates.py [--json PATH] [--only NAME ...] [--quick]

Prints one table of the scores per candidate, then one row per goal of issue 22 with PASS/FAIL
per candidate, and writes JSON (default benchmarks/results/realheart_candidates.json).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from research.nonperiodic import current, records, scoring
from research.nonperiodic.candidates import CANDIDATES, CHOSEN
from research.nonperiodic.motion import MotionFilter
from research.nonperiodic.replay import replay

INVIVO_BAND = (1.66, 1.73)  # Hz: the issue's reference heart rate
PHANTOM_RATE = 1.49         # Hz: the phantom's batch-fit heart rate
READOUTS = {"heart_rate": 1.695, "resp_rate": 0.167}
OCTAVE = (0.75, 1.0 / 0.75)
LATE = 10.0                 # s: the rates are scored after this


def rate_errors(rate: np.ndarray, dt: float, reference) -> dict:
    late = rate[int(round(LATE / dt)):]
    if isinstance(reference, tuple):  # an interval: the distance to it
        low, high = reference
        distance = np.where(late < low, (low - late) / low, np.where(late > high, (late - high) / high, 0.0))
        centre = 0.5 * (low + high)
        ratio = late / centre
        mean_error = float(abs(np.mean(late) / centre - 1.0)) if late.size else np.nan
    else:
        truth = np.broadcast_to(reference, rate.shape)[int(round(LATE / dt)):]
        distance = np.abs(late / truth - 1.0)
        ratio = late / np.median(truth)  # an ectopic beat is no octave of the heart's rate
        mean_error = float(abs(np.mean(late) / np.mean(truth) - 1.0))
        spread = float(np.mean(np.abs(truth / np.median(truth) - 1.0)))
    return {"truth_spread": spread if not isinstance(reference, tuple) else 0.0,"mae": float(np.mean(distance)), "mean_error": mean_error,
            "octave_error": bool(np.any((ratio < OCTAVE[0]) | (ratio > OCTAVE[1]))),
            "min_hz": float(late.min()), "max_hz": float(late.max())}


def evaluate(track: records.Track, run: dict, reference) -> dict:
    z, split = track.z, track.split
    scores = scoring.score(z, run["predictions"], split)
    base = scoring.baselines(z, split)
    E = run["E"][int(round(LATE / track.dt)):]
    return {"F": scores, "hold": base["hold"], "AR(12)": base["AR(12)"],
            "rate": rate_errors(run["heart_rate"], track.dt, reference),
            "rejected": float(run["rejected"]) / len(z),
            "E_rms_mm": float(np.sqrt(np.mean(np.sum((E - E.mean(axis=0)) ** 2, axis=1))))}


def run_current(track: records.Track, readouts: bool, estimator: dict | None = None) -> dict:
    given = {"ecg.valid": True, "ventilator.valid": True, **READOUTS} if readouts else None
    out = current.replay(track.z, track.dt, given, estimator)
    out["rejected"] = int(np.sum(out["status"] == current.REJECTED))
    return out


SHIPPED = {"current": {"aperiodic": False}, "current+aperiodic": None}  # the shipped core with its D off, and as shipped


def run_candidate(candidate, track: records.Track, readouts: bool) -> dict:
    kw = dict(READOUTS) if readouts else {}
    return replay(track.z, track.dt, candidate.settings, direct=candidate.direct, **kw)


def cases(quick: bool) -> list[tuple[str, records.Track, bool, object]]:
    seeds = range(1, 3) if quick else range(1, 9)
    out = [("invivo", t, False, INVIVO_BAND) for t in records.invivo()]
    out += [("invivo+readouts", t, True, INVIVO_BAND) for t in records.invivo()]
    out += [("phantom", t, False, PHANTOM_RATE) for t in records.phantom()]
    out += [("porcine", t, False, t.heart_rate) for t in records.porcine(seeds)]
    return out


def rates_at_100hz(candidate, quick: bool) -> list[dict]:
    seeds = range(1, 3) if quick else range(1, 9)
    out = []
    for track in records.porcine(seeds, frame_step=0.01):
        f = MotionFilter(candidate.settings, track.z[0], track.dt)
        rate = np.zeros(len(track.z))
        for k, z in enumerate(track.z):
            f.step(z, track.dt)
            rate[k] = f.heart_rate
        out.append(rate_errors(rate, track.dt, track.heart_rate))
    return out


def outliers_at_100hz(candidate, quick: bool) -> list[dict]:
    """The outlier fault on a magnetic tracker: the porcine truth at 100 Hz with 1.4 mm of Gaussian
    noise and, in 5 % of the samples, a 10 mm jump in a random direction (plant_fmu.faults' outlier
    burst at the faults table's setting); the share of outliers and of clean samples rejected after 2 s."""
    seeds = range(1, 3) if quick else range(1, 5)
    out = []
    for track in records.porcine(seeds, frame_step=0.01):
        rng = np.random.default_rng(track.info.get("seed", 7))
        F = track.info["truth_F"]
        z = F + rng.normal(0.0, 1.4, F.shape)
        jumps = rng.random(len(z)) < 0.05
        direction = rng.normal(size=F.shape)
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        z = z + np.where(jumps[:, None], 10.0 * direction, 0.0)
        f = MotionFilter(candidate.settings, z[0], track.dt)
        used = np.array([f.step(sample, track.dt) for sample in z])
        late = np.arange(len(z)) >= int(round(2.0 / track.dt))
        out.append({"outliers_rejected": float(1.0 - used[jumps & late].mean()),
                    "clean_rejected": float(1.0 - used[~jumps & late].mean())})
    return out


def goals(results: dict, name: str) -> list[tuple[str, bool, str]]:
    r = results[name]
    rows = []

    def group(case):
        return [v for v in r["cases"] if v["case"] == case]

    for case in ("invivo", "invivo+readouts"):
        g = group(case)
        to_hold = [v["F"][1] / v["hold"][1] for v in g]
        to_ar = [v["F"][1] / v["AR(12)"][1] for v in g]
        rows.append((f"{case}: F one frame < hold and <= 1.1 x AR(12), every point",
                     all(a < 1.0 for a in to_hold) and all(b <= 1.1 for b in to_ar),
                     f"x hold {min(to_hold):.3f}-{max(to_hold):.3f}, x AR {min(to_ar):.3f}-{max(to_ar):.3f}"))
        for lead, label in ((3, "0.12"), (5, "0.2")):
            ratio = [v["F"][lead] / v["AR(12)"][lead] for v in g]
            rows.append((f"{case}: F_ahead {label} s <= 1.0 x AR(12) direct, every point", all(x <= 1.0 for x in ratio),
                         f"x AR {min(ratio):.3f}-{max(ratio):.3f}"))
    g = group("porcine")
    to_ar = [v["F"][1] / v["AR(12)"][1] for v in g]
    rows.append(("porcine 25 fps, every seed: F one frame <= 1.1 x AR(12)", all(x <= 1.1 for x in to_ar),
                 f"x AR {min(to_ar):.3f}-{max(to_ar):.3f}"))
    mae = [v["rate"]["mae"] for v in g]
    floor = [v["rate"]["truth_spread"] for v in g]
    rows.append(("porcine 25 fps, every seed: heart_rate_est within 3 % of truth.heart_rate (mean per sample)",
                 all(m <= 0.03 for m in mae), f"{100 * min(mae):.2f}-{100 * max(mae):.2f} % (the truth's own mean "
                 f"distance from its median: {100 * min(floor):.2f}-{100 * max(floor):.2f} %)"))
    bias = [v["rate"]["mean_error"] for v in g]
    rows.append(("porcine 25 fps, every seed: mean heart_rate_est within 3 % of the mean truth", all(b <= 0.03 for b in bias),
                 f"{100 * min(bias):.2f}-{100 * max(bias):.2f} %"))
    if "rates_100hz" in r:
        h = r["rates_100hz"]
        rows.append(("porcine 100 Hz, same defaults: heart_rate_est within 3 % (mean per sample)",
                     all(v["mae"] <= 0.03 for v in h),
                     f"{100 * min(v['mae'] for v in h):.2f}-{100 * max(v['mae'] for v in h):.2f} %"))
        rows.append(("porcine 100 Hz, same defaults: mean heart_rate_est within 3 % of the mean truth; no octave error",
                     all(v["mean_error"] <= 0.03 and not v["octave_error"] for v in h),
                     f"{100 * min(v['mean_error'] for v in h):.2f}-{100 * max(v['mean_error'] for v in h):.2f} %, "
                     f"octave errors {sum(v['octave_error'] for v in h)}"))
    if "outliers_100hz" in r:
        o = r["outliers_100hz"]
        rows.append(("gate, outlier fault proxy (porcine 100 Hz, 1.4 mm noise, 10 mm jumps in 5 %): every outlier rejected",
                     all(v["outliers_rejected"] >= 1.0 for v in o),
                     f"{100 * min(v['outliers_rejected'] for v in o):.1f}-{100 * max(v['outliers_rejected'] for v in o):.1f} % "
                     f"rejected, clean samples {100 * max(v['clean_rejected'] for v in o):.2f} % at most"))
    g = group("invivo")
    mae = [v["rate"]["mae"] for v in g]
    rows.append(("in vivo, no readouts: heart_rate_est within 3 % of 1.66-1.73 Hz after 10 s (mean per sample)",
                 all(m <= 0.03 for m in mae),
                 f"{100 * min(mae):.2f}-{100 * max(mae):.2f} %, range {min(v['rate']['min_hz'] for v in g):.3f}-"
                 f"{max(v['rate']['max_hz'] for v in g):.3f} Hz"))
    octave = sum(v["rate"]["octave_error"] for v in r["cases"])
    rows.append(("never a half or a double after 10 s, any record or seed", octave == 0, f"{octave} tracks with one"))
    g = group("phantom")
    ok = all(v["F"][1] <= 0.9 * v["hold"][1] and v["F"][1] <= 1.1 * v["AR(12)"][1] for v in g)
    rows.append(("phantom: F one frame <= 0.9 x hold and <= 1.1 x AR(12), every point", ok,
                 "x AR " + ", ".join(f"{v['F'][1] / v['AR(12)'][1]:.3f}" for v in g)))
    rejected = [v["rejected"] for v in r["cases"] if v["case"] in ("invivo", "invivo+readouts", "phantom")]
    rows.append(("gate: at most 1 % of frames rejected, in vivo (with and without readouts) and phantom",
                 all(x <= 0.01 for x in rejected),
                 f"{100 * max(rejected):.2f} % at most"))
    e = [v["E_rms_mm"] for v in group("invivo")]
    rows.append(("in vivo: a still robot's E RMS about its mean after 10 s <= 0.10 mm (today's)", all(x <= 0.10 for x in e),
                 f"{min(e):.3f}-{max(e):.3f} mm"))
    return rows


def table(results: dict) -> None:
    print("3-D RMS [mm] by lead (1: one frame, 3: 0.12 s, 5: 0.2 s past the last frame seen), mean over the "
          "tracks of each case; x AR: the worst track's ratio to AR(12) direct")
    head = f"{'candidate':<16}{'case':<17}" + "".join(f"{f'L{L}':>8}{f'xAR{L}':>8}" for L in scoring.LEADS) \
        + f"{'xhold1':>8}{'rate %':>8}{'rej %':>7}{'E mm':>7}{'us/step':>9}"
    print(head)
    for name, r in results.items():
        for case in dict.fromkeys(v["case"] for v in r["cases"]):
            g = [v for v in r["cases"] if v["case"] == case]
            cells = "".join(f"{np.mean([v['F'][L] for v in g]):>8.3f}{max(v['F'][L] / v['AR(12)'][L] for v in g):>8.3f}"
                            for L in scoring.LEADS)
            print(f"{name:<16}{case:<17}{cells}{max(v['F'][1] / v['hold'][1] for v in g):>8.3f}"
                  f"{100 * max(v['rate']['mae'] for v in g):>8.2f}{100 * max(v['rejected'] for v in g):>7.2f}"
                  f"{max(v['E_rms_mm'] for v in g):>7.3f}{r['us_per_step']:>9.0f}")
    base = next(iter(results.values()))
    for case in dict.fromkeys(v["case"] for v in base["cases"]):
        g = [v for v in base["cases"] if v["case"] == case]
        cells = "".join(f"{np.mean([v['hold'][L] for v in g]):>8.3f}{'':>8}" for L in scoring.LEADS)
        print(f"{'hold':<16}{case:<17}{cells}")
        cells = "".join(f"{np.mean([v['AR(12)'][L] for v in g]):>8.3f}{'':>8}" for L in scoring.LEADS)
        print(f"{'AR(12) direct':<16}{case:<17}{cells}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "realheart_candidates.json")
    parser.add_argument("--only", nargs="*", help="candidate names (and/or 'current') to run")
    parser.add_argument("--quick", action="store_true", help="porcine seeds 1-2 only")
    args = parser.parse_args()
    names = list(SHIPPED) + [c.name for c in CANDIDATES]
    names = [n for n in names if not args.only or n in args.only]
    results = {}
    for name in names:
        candidate = next((c for c in CANDIDATES if c.name == name), None)
        rows, steps, started = [], 0, time.perf_counter()
        for case, track, readouts, reference in cases(args.quick):
            run = run_current(track, readouts, SHIPPED[name]) if candidate is None else \
                run_candidate(candidate, track, readouts)
            rows.append({"case": case, "track": track.name, **evaluate(track, run, reference)})
            steps += len(track.z) * (len(scoring.LEADS) if candidate is None else 1)
        results[name] = {"cases": rows, "us_per_step": 1e6 * (time.perf_counter() - started) / steps}
        if candidate is not None and name == CHOSEN:
            results[name]["rates_100hz"] = rates_at_100hz(candidate, args.quick)
            results[name]["outliers_100hz"] = outliers_at_100hz(candidate, args.quick)
        print(f"ran {name} ({time.perf_counter() - started:.0f} s)", file=sys.stderr, flush=True)
    table(results)
    verdicts = {}
    print("\ngoals of issue 22 (PASS/FAIL per candidate)")
    for name in results:
        print(f"\n[{name}]")
        verdicts[name] = []
        for label, ok, detail in goals(results, name):
            print(f"  {'PASS' if ok else 'FAIL'}  {label}: {detail}")
            verdicts[name].append({"goal": label, "pass": ok, "measured": detail})
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "realheart_candidates", "chosen": CHOSEN, "results": results,
                                     "goals": verdicts}, indent=1, default=float) + "\n")
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
