"""The adaptive estimator's numbers: learned tracker noise, rates timed by the motion, and
phases tied to the ECG and the ventilator (docs/estimator-adaptive.md).

Runs the plant and estimator cores in one closed loop (tests/core_loop.py, stepped as the
master steps the FMUs), estimator at defaults unless a case says otherwise:

* noise: tracker noise from a stereo endoscope's 0.2 mm to a magnetic tracker's 2.5 mm;
* rates: heart-rate readouts of every kind, beside the readout-only filter (rate_from_motion
  off, the filter before this change);
* physiology: a heart whose end-diastole and end-expiration lie off the fundamentals' peaks,
  with and without R-wave and inspiration events (made from the plant's truth).

    python benchmarks/estimator_adaptive.py [--seeds 4] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from core_loop import closed_loop

from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.phase import inspiration_fraction, respiration_unwrapped
from estimator_fmu.presets import PORCINE as ESTIMATOR_PORCINE
from fmu_common.parameters import declared
from orchestration import metrics as m
from plant_fmu.parameters import PlantParameters
from plant_fmu.presets import PORCINE as PLANT_PORCINE

NOISE = (0.2, 0.3, 0.5, 1.4, 1.8, 2.0, 2.5)
STOPPED = dict(ecg_stop_time=0.0, ventilator_stop_time=0.0)
CASES = {  # name: (plant, estimator, readouts at the estimator's start values when stopped)
    "phantom": ({}, {}, False),
    "no readouts, heart at 1.49 Hz": (dict(cardiac_frequency=1.49, **STOPPED), {}, True),
    "7 % variability, current-beat readout": (dict(cardiac_variability=0.07), {}, False),
    "7 % variability, R-R readout": (dict(cardiac_variability=0.07, ecg_rr_interval=True), dict(ecg_rr_interval=True), False),
    "7 % variability, no readouts": (dict(cardiac_variability=0.07, **STOPPED), {}, True),
    "porcine, current-beat readout": ("porcine", {}, False),
    "porcine, R-R readout": ("porcine-rr", dict(ecg_rr_interval=True), False),
    "porcine, R-R readout, no ectopic beats": ("porcine-rr-regular", dict(ecg_rr_interval=True), False),
}
OFFSETS = (0.12, 0.07)  # cardiac, respiration: end-diastole / end-expiration after the fundamentals' peaks
DELAY = 0.05


def fields(cls, by_name: dict) -> dict:
    """Dataclass keyword arguments from FMU parameter names."""
    names = {meta["name"]: f.name for f, meta in declared(cls())}
    return {names[k]: v for k, v in by_name.items()}


def plant_case(plant) -> dict:
    if isinstance(plant, dict):
        return plant
    porcine = fields(PlantParameters, PLANT_PORCINE)
    extra = {"porcine": {}, "porcine-rr": dict(ecg_rr_interval=True),
             "porcine-rr-regular": dict(ecg_rr_interval=True, cardiac_ectopic_probability=0.0)}[plant]
    return {**porcine, **extra}


def phase_errors(r: dict, cardiac_offset: float = 0.0, resp_offset: float = 0.0) -> tuple[float, float]:
    """Mean absolute (respiration, cardiac) phase errors [% cycle] after 10 s against the truth
    shifted by the offsets."""
    late = r["time"] > 10.0
    def error(estimate, truth):
        return 100.0 * float(np.mean(np.abs((estimate - truth + 0.5) % 1.0 - 0.5)[late]))
    resp_truth = np.array([(respiration_unwrapped(x, 1.0) - resp_offset) % 1.0 for x in r["truth.resp_phase"]])
    resp_estimate = np.array([respiration_unwrapped(x, 1.0) % 1.0 for x in r["resp_phase"]])
    if cardiac_offset or resp_offset:
        return error(resp_estimate, resp_truth), error(r["cardiac_phase"], (r["truth.cardiac_phase"] - cardiac_offset) % 1.0)
    return (100 * float(np.mean(np.abs(m.respiration_phase_error(r["resp_phase"], r["truth.resp_phase"])[late]))),
            100 * float(np.mean(np.abs(m.cardiac_phase_error(r["cardiac_phase"], r["truth.cardiac_phase"])[late]))))


def noise_table(seeds: int) -> dict:
    table = {}
    for noise in NOISE:
        rows = []
        for seed in range(1, seeds + 1):
            r = closed_loop(30.0, dict(seed=seed, tracker_position_noise=noise))
            error = m.distance(m.vectors(r, "E."), m.vectors(r, "truth.E."))
            rows.append([m.settling_time(r["time"], error, 1.0), float(error[r["time"] > 2.5].max()),
                         int(np.sum(np.diff((r["status"] == 3).astype(int)) == 1)),
                         m.rms((m.vectors(r, "E.") - m.vectors(r, "truth.E."))[r["time"] > 10.0]),
                         float(np.sqrt(r["estimator"].ekf.position_variance).mean())])
        a = np.array(rows)
        table[noise] = {"E to 1 mm, worst [s]": a[:, 0].max(), "E error after 2.5 s, worst [mm]": a[:, 1].max(),
                        "slips detected": int(a[:, 2].sum()), "E RMS after 10 s, mean [mm]": a[:, 3].mean(),
                        "E RMS after 10 s, worst [mm]": a[:, 3].max(), "learned noise, mean [mm]": a[:, 4].mean()}
    return table


def rate_table(seeds: int) -> dict:
    table = {}
    for name, (plant, estimator, blind) in CASES.items():
        porcine = isinstance(plant, str)
        base = fields(EstimatorParameters, ESTIMATOR_PORCINE) if porcine else {}
        plant = plant_case(plant)
        row = {}
        for filter_name, settings in (("adaptive", {**base, **estimator}), ("readout-only", {**base, "rate_from_motion": False})):
            resp, cardiac, rate = [], [], []
            for seed in range(1, seeds + 1):
                r = closed_loop(30.0, dict(plant, seed=seed), settings, blind=blind)
                errors = phase_errors(r)
                resp.append(errors[0])
                cardiac.append(errors[1])
                late = r["time"] > 10.0
                rate.append(100 * float(np.mean(np.abs(r["heart_rate_est"][late] / r["truth.heart_rate"][late] - 1.0))))
            row[filter_name] = {"cardiac phase error [% cycle]": float(np.mean(cardiac)),
                                "respiration phase error [% cycle]": float(np.mean(resp)),
                                "heart-rate error [%]": float(np.mean(rate))}
        table[name] = row
    return table


def events(cardiac_offset: float, resp_offset: float):
    def add(inputs: dict, po: dict, t: float) -> None:
        cardiac = (po["truth.cardiac_phase"] - cardiac_offset) % 1.0
        resp = (respiration_unwrapped(po["truth.resp_phase"], 1.0) - resp_offset) % 1.0
        inputs["ecg.r_wave"] = (cardiac + DELAY * po["truth.heart_rate"]) % 1.0 < 0.1
        inputs["ventilator.inspiration"] = resp < inspiration_fraction(1.0)
    return add


def physiology_table(seeds: int) -> dict:
    table = {}
    for name, plant, settings in (("phantom", {}, {}),
                                  ("7 % variability, R-R readout", dict(cardiac_variability=0.07, ecg_rr_interval=True),
                                   dict(ecg_rr_interval=True))):
        for with_events in (True, False):
            resp, cardiac = [], []
            for seed in range(1, seeds + 1):
                r = closed_loop(30.0, dict(plant, seed=seed), dict(settings, electromechanical_delay=DELAY),
                                events(*OFFSETS) if with_events else None)
                errors = phase_errors(r, *OFFSETS)
                resp.append(errors[0])
                cardiac.append(errors[1])
            table[f"{name}, {'with events' if with_events else 'no events (Shechter)'}"] = {
                "cardiac phase error [% cycle]": float(np.mean(cardiac)),
                "respiration phase error [% cycle]": float(np.mean(resp))}
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "estimator_adaptive.json")
    args = parser.parse_args()

    noise = noise_table(args.seeds)
    print(f"tracker noise [mm] ({args.seeds} seeds, 30 s)" + "".join(f"{n:>8g}" for n in NOISE))
    for metric in next(iter(noise.values())):
        print(f"{metric:<40}" + "".join(f"{noise[n][metric]:>8.3g}" for n in NOISE))
    rates = rate_table(args.seeds)
    print(f"\n{'rates (mean of ' + str(args.seeds) + ' seeds)':<42}{'cardiac %':>10}{'resp %':>8}{'rate %':>8}"
          f"{'| readout-only: cardiac %':>26}{'resp %':>8}{'rate %':>8}")
    for name, row in rates.items():
        cells = [v for f in ("adaptive", "readout-only") for v in row[f].values()]
        print(f"{name:<42}" + "".join(f"{c:>10.2f}" if i % 3 == 0 else f"{c:>8.2f}" for i, c in enumerate(cells)))
    physiology = physiology_table(args.seeds)
    print(f"\n{'physiological phases (offsets 0.12 / 0.07)':<52}{'cardiac %':>10}{'resp %':>8}")
    for name, row in physiology.items():
        print(f"{name:<52}" + "".join(f"{v:>10.2f}" for v in row.values()))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "estimator_adaptive", "seeds": args.seeds,
                                     "noise": {str(k): v for k, v in noise.items()}, "rates": rates,
                                     "physiology": physiology}, indent=2, default=float))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
