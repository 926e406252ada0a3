"""The estimator's accuracy numbers through the FMUs, over several seeds, at 100 Hz and 68 Hz.

The same runs as tests/test_estimator_fmu.py, summarized as worst and mean over seeds:
convergence of E, steady-state RMS of E and F, phase errors (robot still and crawling),
lag at the steps (a failed step's lag is inf), the quaternion while stepping and in a slip,
and the recovery after a slip, on the plant's defaults (the R-R heart-rate readout; pass
`--oracle` for the heart-rate oracle the estimator was tuned with).

    python benchmarks/estimator_accuracy.py [--seeds 8] [--fmus fmus] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fmu_common.build import build_all, stale
from orchestration.analysis import metrics as m
from orchestration.runs.simulation import simulate

RATES = {"100 Hz": 0.01, "68 Hz": 1.0 / 68.0}


PLANT_DEFAULTS: dict = {}


def run(fmus: Path, stop: float, dt: float, plant: dict, estimator: dict | None = None):
    plant = {**PLANT_DEFAULTS, **plant}
    return simulate(fmus / "HeartLanderPlant.fmu", fmus / "HeartLanderEstimator.fmu", stop, dt, plant, estimator)


def stationary(fmus: Path, dt: float, seed: int) -> dict[str, float]:
    r = run(fmus, 60.0, dt, {"seed": seed, "respiration.start_phase": (0.29 * seed) % 1.0,
                             "cardiac.start_phase": (0.37 * seed) % 1.0})
    t, late = r.time, r.time > 10.0
    error = m.distance(m.vectors(r, "E."), m.vectors(r, "truth.E."))
    own = m.distance(m.vectors(r, "F.") - m.vectors(r, "R.") - m.vectors(r, "C."), m.vectors(r, "truth.E."))
    return {
        "E to 1 mm [s]": m.settling_time(t, error, 1.0),
        "E to 0.5 mm [s]": m.settling_time(t, error, 0.5),
        "E rise above initial [mm]": float(error.max() - error[0]),
        "E rise above initial, filter E = F - R - C [mm]": float(own.max() - own[0]),
        "E RMS after 10 s [mm]": m.rms((m.vectors(r, "E.") - m.vectors(r, "truth.E."))[late]),
        "F RMS after 10 s [mm]": m.rms((m.vectors(r, "F.") - m.vectors(r, "truth.F."))[late]),
        "respiration phase error, still [% cycle]": 100 * float(np.mean(np.abs(
            m.respiration_phase_error(r["resp_phase"], r["truth.resp_phase"])[late]))),
        "cardiac phase error, still [% cycle]": 100 * float(np.mean(np.abs(
            m.cardiac_phase_error(r["cardiac_phase"], r["truth.cardiac_phase"])[late]))),
    }


def stepping(fmus: Path, dt: float, seed: int) -> dict[str, float]:
    r = run(fmus, 40.0, dt, {"seed": seed, "operator.step_interval": 3.0, "operator.start_time": 5.0})
    late, moving = r.time > 10.0, r["truth.stepping"] > 0.5
    lags = m.step_lags(r.time, m.vectors(r, "E."), m.vectors(r, "truth.E."), m.extending(r))  # inf: failed
    angle = m.quaternion_angle(m.vectors(r, "q.", "wxyz"), m.vectors(r, "truth.q", "wxyz"))
    return {
        "max lag at a step [s]": max(abs(v) for v in lags),
        "max quaternion error stepping [deg]": float(angle[moving].max()),
        "respiration phase error, crawling [% cycle]": 100 * float(np.mean(np.abs(
            m.respiration_phase_error(r["resp_phase"], r["truth.resp_phase"])[late]))),
        "cardiac phase error, crawling [% cycle]": 100 * float(np.mean(np.abs(
            m.cardiac_phase_error(r["cardiac_phase"], r["truth.cardiac_phase"])[late]))),
    }


def slip(fmus: Path, dt: float, seed: int) -> dict[str, float]:
    r = run(fmus, 25.0, dt, {"seed": seed, "operator.start_time": 10.0, "operator.step_interval": 8.0,
                             "slip.time": 15.0, "slip.distance": 3.0})
    error = m.distance(m.vectors(r, "E."), m.vectors(r, "truth.E."))
    slipping = r["truth.slipping"] > 0.5
    angle = m.quaternion_angle(m.vectors(r, "q.", "wxyz"), m.vectors(r, "truth.q", "wxyz"))
    return {"recovery after a 3 mm slip [s]": m.recovery_time(r.time, error, slipping, 1.0),
            "max quaternion error in a slip and 1 s after [deg]": float(angle[m.widened(slipping, round(1.0 / dt))].max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--fmus", type=Path, default=Path("fmus"))
    parser.add_argument("--oracle", action="store_true", help="read the heart rate with ecg.oracle = true")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "estimator_accuracy.json")
    args = parser.parse_args()
    if args.oracle:
        PLANT_DEFAULTS["ecg.oracle"] = True
    if stale(args.fmus):
        build_all(args.fmus)
    table: dict[str, dict[str, list[float]]] = {}
    for rate, dt in RATES.items():
        for seed in range(1, args.seeds + 1):
            for case in (stationary, stepping, slip):
                for name, value in case(args.fmus, dt, seed).items():
                    table.setdefault(name, {}).setdefault(rate, []).append(value)
    print(f"{'metric (' + str(args.seeds) + ' seeds)':<46}" + "".join(f"{r + ' worst':>13}{r + ' mean':>13}" for r in RATES))
    for name, by_rate in table.items():
        cells = "".join(f"{max(v):>13.3g}{np.mean(v):>13.3g}" for v in by_rate.values())
        print(f"{name:<46}{cells}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "estimator_accuracy", "seeds": args.seeds, "values": table}, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
