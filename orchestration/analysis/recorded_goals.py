"""Issue 22's scores of a replayed record and its goals as PASS/FAIL rows.

A track is scored by lead L, the frame predicted L frames past the last frame seen, on its last
fifth (predictors.split_index): F at L = 1, F_ahead at the horizons of L = 3 and 5 (0.12 and
0.2 s at 25 fps: the replay's row k has seen frames up to k - 1, so a horizon of L - 1 frames),
beside holding the last frame L frames and AR(12) fitted directly for the lead on the first
four fifths. heart_rate_est after RATE_AFTER: its mean relative error to the truth (per frame,
or the distance to an interval), and whether it was an octave off (`octave_frames`). The share
of frames REJECTED, and E's wander about its mean. `goals` reads these scores of the three
records (phantom, in vivo, porcine) as the rows that benchmarks/recorded_motion.py prints and
tests/test_recorded_goals.py runs.
"""
from __future__ import annotations

import math

import numpy as np

from . import predictors as p

LEADS = {1: "one frame", 3: "0.12 s", 5: "0.2 s"}  # frames past the last frame seen
HORIZON_OF_LEAD = {3: 0.08, 5: 0.16}  # s: prediction.horizon; the replay's F is lead 1
RATE_AFTER = 10.0  # s
OCTAVE = math.sqrt(2.0)  # a rate beyond this ratio to the truth is nearer its double (or half)
OCTAVE_TIME = 1.0        # s: longer than a beat
# the goals: F one frame below hold (in vivo) and within 1.1 x AR(12), F_ahead within 1.0 x AR(12)
# direct, the rate within 3 %, at most 1 % REJECTED, a still robot's E within 0.10 mm RMS in vivo;
# on the phantom F within 0.9 x hold and 1.1 x AR(12)
LIMITS = {"to_hold": 1.0, "to_ar_one": 1.1, "to_ar_ahead": 1.0, "rate": 0.03, "rejected": 0.01, "E_rms": 0.10,
          "phantom_to_hold": 0.9, "phantom_to_ar": 1.1}


def rate_scores(rate: np.ndarray, truth: tuple[float, float] | np.ndarray, dt: float = 0.04) -> dict:
    """heart_rate_est after RATE_AFTER against the truth: the mean relative error (to an interval:
    the distance to it), and whether it was ever an octave off (`octave_frames`)."""
    late = slice(int(round(RATE_AFTER / dt)), None)
    est = rate[late]
    if isinstance(truth, tuple):
        low, high = truth
        error = np.where(est < low, (low - est) / low, np.where(est > high, (est - high) / high, 0.0))
        reference = np.full_like(est, 0.5 * (low + high))
    else:
        reference = np.asarray(truth)[late]
        error = np.abs(est / reference - 1.0)
    # the truth's own mean distance from its median: what a constant rate, however well chosen, misses by
    spread = float(np.mean(np.abs(reference / np.median(reference) - 1.0)))
    return {"error": float(np.mean(error)), "min_hz": float(est.min()), "max_hz": float(est.max()),
            "octave": octave_frames(est / reference, dt) > 0, "truth_spread": spread}


def wander(E: np.ndarray, dt: float = 0.04) -> float:
    """3-D RMS [mm] of a still robot's E about its mean after RATE_AFTER: how far it follows the heart."""
    late = np.asarray(E)[int(round(RATE_AFTER / dt)):]
    return p.rms3(late - late.mean(axis=0))


def octave_frames(ratio: np.ndarray, dt: float = 0.04) -> int:
    """Frames in runs longer than OCTAVE_TIME whose rate is nearer a half or a double of the truth
    than the truth itself (ratio beyond sqrt(2)): a lock on the wrong octave, where a rate one
    beat late at an ectopic beat lasts a beat."""
    off = (ratio < 1.0 / OCTAVE) | (ratio > OCTAVE)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(int), [0]])))
    lengths = edges[1::2] - edges[::2]
    return int(np.sum(lengths[lengths * dt > OCTAVE_TIME]))


def score_track(record: str, track: str, z: np.ndarray, rate_truth: tuple[float, float] | np.ndarray,
                runs: dict[bool, dict[int, dict[str, np.ndarray]]]) -> dict:
    """A track's scores without and with readouts, lead by lead, and the baselines'.
    `runs[readouts][L]` is the replay at the horizon of lead L (HORIZON_OF_LEAD; lead 1: the
    estimator's default horizon): its F, F_ahead, E, heart_rate_est and REJECTED per frame. F,
    the rate, REJECTED and E are scored at the defaults (lead 1's run): the direct predictor fits
    F's and F_ahead's leads together (estimator_fmu.direct), so F moves a little with the
    horizon (`F_spread`, the largest difference of F between the runs [mm])."""
    split = p.split_index(len(z))
    hold = {L: p.lead_rms(z, p.hold_lead(z, L), split) for L in LEADS}
    ar = {L: p.lead_rms(z, p.ar_direct(z, L, split), split) for L in LEADS}
    scores = {"record": record, "track": track, "frames": len(z), "scored_from": split,
              "hold": hold, "AR(12)": ar}
    for with_readouts, by_lead in runs.items():
        first = by_lead[1] if 1 in by_lead else next(iter(by_lead.values()))
        spread = max(float(np.max(np.abs(first["F"] - run["F"]))) for run in by_lead.values())
        F = {1: p.lead_rms(z, p.from_replay(first["F"], 1), split)}
        F |= {L: p.lead_rms(z, p.from_replay(run["F_ahead"], L), split) for L, run in by_lead.items() if L != 1}
        scores["readouts" if with_readouts else "no readouts"] = {
            "F": F, "to_hold": {L: F[L] / hold[L] for L in LEADS}, "to_ar": {L: F[L] / ar[L] for L in LEADS},
            "rate": rate_scores(first["heart_rate_est"], rate_truth),
            "rejected": float(np.mean(first["rejected"])), "E_rms": wander(first["E"]), "F_spread": spread}
    return scores


def select(scores: list[dict], record: str) -> list[dict]:
    return [s for s in scores if s["record"] == record]


def span(values) -> str:
    values = list(values)
    return f"{min(values):.3f}-{max(values):.3f}"


def rate_span(runs: list[dict]) -> str:
    """The rate scores of runs as a goal row shows them: the errors' and the estimates' ranges."""
    errors = [r["rate"]["error"] for r in runs]
    return (f"{100 * min(errors):.1f}-{100 * max(errors):.1f} %, heart_rate_est "
            f"{min(r['rate']['min_hz'] for r in runs):.3f}-{max(r['rate']['max_hz'] for r in runs):.3f} Hz")


def goals(scores: list[dict]) -> list[dict]:
    """Each goal of issue 22 this benchmark shows: id, what, pass, measured."""
    rows = []

    def add(key, text, ok, measured):
        rows.append({"id": key, "goal": text, "pass": bool(ok), "measured": measured})

    invivo, porcine, phantom = (select(scores, r) for r in ("in vivo", "porcine", "phantom"))
    for case, tag in (("no readouts", ""), ("readouts", "_readouts")):
        runs = [s[case] for s in invivo]
        to_hold, to_ar = [r["to_hold"][1] for r in runs], [r["to_ar"][1] for r in runs]
        add(f"invivo{tag}_one_frame", f"in vivo, {case}, every point: F one frame < hold and <= 1.1 x AR(12)",
            all(h < LIMITS["to_hold"] for h in to_hold) and all(a <= LIMITS["to_ar_one"] for a in to_ar),
            f"x hold {span(to_hold)}, x AR(12) {span(to_ar)}")
        for L in (3, 5):
            to_ar = [r["to_ar"][L] for r in runs]
            add(f"invivo{tag}_ahead_{LEADS[L].split()[0]}",
                f"in vivo, {case}, every point: F_ahead {LEADS[L]} past the last frame <= 1.0 x AR(12) direct",
                all(a <= LIMITS["to_ar_ahead"] for a in to_ar), f"x AR(12) {span(to_ar)}")
    runs = [s["no readouts"] for s in porcine]
    errors = [r["rate"]["error"] for r in runs]
    add("porcine_rate", "porcine 25 fps, no readouts, every seed: heart_rate_est within 3 % of truth.heart_rate "
        "after 10 s (mean relative error)", all(e <= LIMITS["rate"] for e in errors),
        f"{rate_span(runs)} (truth.heart_rate's own mean distance from its median: "
        f"{100 * min(r['rate']['truth_spread'] for r in runs):.1f}-{100 * max(r['rate']['truth_spread'] for r in runs):.1f} %)")
    to_ar = [r["to_ar"][1] for r in runs]
    add("porcine_one_frame", "porcine 25 fps, no readouts, every seed: F one frame <= 1.1 x AR(12)",
        all(a <= LIMITS["to_ar_one"] for a in to_ar), f"x AR(12) {span(to_ar)}")
    runs = [s["no readouts"] for s in invivo]
    errors = [r["rate"]["error"] for r in runs]
    add("invivo_rate", "in vivo, no readouts, every point: heart_rate_est within 3 % of 1.66-1.73 Hz after 10 s "
        "(mean relative distance)", all(e <= LIMITS["rate"] for e in errors),
        rate_span(runs))
    octaves = {}
    for s in scores:
        for case in ("no readouts", "readouts"):
            if s[case]["rate"]["octave"]:
                octaves.setdefault(f"{s['record']} {case}", []).append(s["track"].split()[-1])
    count = sum(len(v) for v in octaves.values())
    add("no_octave", "every record, point and seed, with and without readouts: heart_rate_est never a half or "
        "a double of the truth after 10 s", not octaves, f"{count} of {2 * len(scores)} runs"
        + "".join(f"; {where}: {', '.join(which)}" for where, which in octaves.items()))
    for key, name, group in (("invivo_rejected", "in vivo", invivo), ("phantom_rejected", "phantom", phantom)):
        shares = [s[case]["rejected"] for s in group for case in ("no readouts", "readouts")]
        add(key, f"{name}, with and without readouts, every point: at most 1 % of frames REJECTED",
            all(x <= LIMITS["rejected"] for x in shares), f"{100 * min(shares):.2f}-{100 * max(shares):.2f} %")
    wanders = [s[case]["E_rms"] for s in invivo for case in ("no readouts", "readouts")]
    add("invivo_E", "in vivo, with and without readouts, every point: a still robot's E RMS about its mean after "
        "10 s at most 0.10 mm", all(x <= LIMITS["E_rms"] for x in wanders), f"{span(wanders)} mm")
    runs = [s["no readouts"] for s in phantom]
    to_hold, to_ar = [r["to_hold"][1] for r in runs], [r["to_ar"][1] for r in runs]
    add("phantom_one_frame", "phantom, no readouts, every point: F one frame <= 0.9 x hold and <= 1.1 x AR(12)",
        all(h <= LIMITS["phantom_to_hold"] for h in to_hold) and all(a <= LIMITS["phantom_to_ar"] for a in to_ar),
        f"x hold {span(to_hold)}, x AR(12) {span(to_ar)}")
    return rows
