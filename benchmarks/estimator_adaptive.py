"""The adaptive estimator's numbers: learned tracker noise, rates timed by the motion, and
phases tied to the ECG and the ventilator (docs/estimator-adaptive.md).

Runs the plant and estimator cores in one closed loop (tests/closed_loop.py, stepped as the
master steps the FMUs), estimator at defaults unless a case says otherwise:

* noise: tracker noise from a stereo endoscope's 0.2 mm to a magnetic tracker's 2.5 mm;
* phases and rates against the plant's physiological truth (end-diastole = R wave +
  electromechanical delay, end-expiration = inspiration start), with heart-rate readouts of
  every kind and with or without the ECG's and the ventilator's events, beside the
  readout-only filter (rate_from_motion off);
* the shipped porcine scenario (tracker noise, synchronized steps; the porcine goals) with
  the beat clock and with the Fourier phase less its offset at the R waves (`ecg.beat_clock` off).

    python benchmarks/estimator_adaptive.py [--seeds 4] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from closed_loop import closed_loop, fields, shipped_scenario

from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.presets import PORCINE as ESTIMATOR_PORCINE
from orchestration.analysis import metrics as m
from plant_fmu.parameters import PlantParameters
from plant_fmu.presets import PORCINE as PLANT_PORCINE

NOISE = (0.2, 0.3, 0.5, 1.4, 1.8, 2.0, 2.5)
NO_EVENTS = dict(ecg_r_wave_stop_time=0.0, ventilator_inspiration_stop_time=0.0)
STOPPED = dict(ecg_stop_time=0.0, ventilator_stop_time=0.0, **NO_EVENTS)
CASES = {  # name: (plant, estimator, readouts at the estimator's start values when stopped)
    "phantom (monitor R-R readout, events)": ({}, {}, False),
    "phantom, R-R readout, no events": (NO_EVENTS, {}, False),
    "phantom, oracle readout, no events": (dict(ecg_oracle=True, **NO_EVENTS), dict(ecg_rr_interval=False), False),
    "no readouts or events, heart at 1.49 Hz": (dict(cardiac_frequency=1.49, **STOPPED), {}, True),
    "7 % variability, R-R readout, events": (dict(cardiac_variability=0.07), {}, False),
    "7 % variability, R-R readout, no events": (dict(cardiac_variability=0.07, **NO_EVENTS), {}, False),
    "porcine (R-R readout, events)": ("porcine", {}, False),
    "porcine, R-R readout, no events": ("porcine-no-events", {}, False),
}


def plant_case(plant) -> dict:
    if isinstance(plant, dict):
        return plant
    porcine = fields(PlantParameters, PLANT_PORCINE)
    extra = {"porcine": {}, "porcine-no-events": NO_EVENTS}[plant]
    return {**porcine, **extra}


def phase_errors(r: dict) -> tuple[float, float]:
    """Mean absolute (respiration, cardiac) phase errors [% cycle] after 10 s."""
    late = r["time"] > 10.0
    return (100 * float(np.mean(np.abs(m.respiration_phase_error(r["resp_phase"], r["truth.resp_phase"])[late]))),
            100 * float(np.mean(np.abs(m.cardiac_phase_error(r["cardiac_phase"], r["truth.cardiac_phase"])[late]))))


def noise_table(seeds: int) -> dict:
    table = {}
    for noise in NOISE:
        rows = []
        for seed in range(1, seeds + 1):
            r = closed_loop(30.0, dict(seed=seed, tracker_position_noise_x=noise, tracker_position_noise_y=noise,
                                       tracker_position_noise_z=noise))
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


PORCINE_METRICS = {  # name: (metric, scale, pooled as)
    "cardiac phase error [% cycle]": ("cardiac_phase_error", 100.0, "mean"),
    "cardiac phase error, worst [% cycle]": ("cardiac_phase_error", 100.0, "max"),
    "respiration phase error [% cycle]": ("resp_phase_error", 100.0, "mean"),
    "onsets in the cardiac window, worst [%]": ("cardiac_window_share", 100.0, "min"),
    "onsets in the respiration window, worst [%]": ("resp_window_share", 100.0, "min"),
    "E within 1 mm after, worst [s]": ("E_settling_1mm_s", 1.0, "max"),
    "E RMS after 10 s [mm]": ("E_rms_mm", 1.0, "mean"),
}


def porcine_table(seeds: int, seconds: float = 60.0) -> dict:
    """The shipped porcine scenario in the core loop, with and without the beat clock."""
    table = {}
    for name, settings in (("beat clock", {}), ("Fourier phase less offset", {"beat_clock": False})):
        runs = [shipped_scenario("porcine", seconds, seed, settings) for seed in range(1, seeds + 1)]
        pool = {"mean": np.mean, "max": np.max, "min": np.min}
        table[name] = {label: float(pool[how]([scale * (r[key] if r[key] is not None else np.inf) for r in runs]))
                       for label, (key, scale, how) in PORCINE_METRICS.items()}
        table[name]["E within 1 mm after, per seed [s]"] = [r["E_settling_1mm_s"] for r in runs]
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
    print(f"\n{'phases and rates (mean of ' + str(args.seeds) + ' seeds)':<42}{'cardiac %':>10}{'resp %':>8}{'rate %':>8}"
          f"{'| readout-only: cardiac %':>26}{'resp %':>8}{'rate %':>8}")
    for name, row in rates.items():
        cells = [v for f in ("adaptive", "readout-only") for v in row[f].values()]
        print(f"{name:<42}" + "".join(f"{c:>10.2f}" if i % 3 == 0 else f"{c:>8.2f}" for i, c in enumerate(cells)))
    porcine = porcine_table(args.seeds)
    print(f"\n{'porcine scenario, core loop, 60 s, ' + str(args.seeds) + ' seeds':<48}" + "".join(f"{n:>28}" for n in porcine))
    for metric in PORCINE_METRICS:
        print(f"{metric:<48}" + "".join(f"{porcine[n][metric]:>28.3g}" for n in porcine))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "estimator_adaptive", "seeds": args.seeds,
                                     "noise": {str(k): v for k, v in noise.items()}, "rates": rates,
                                     "porcine_scenario": porcine},
                                    indent=2, default=float))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
