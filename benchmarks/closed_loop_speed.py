"""Closed-loop speed: the FMUs through fmpy and pythonfmu against the model cores in one Python loop.

Both loops run the `stepping` scenario's settings with the same data flow (Jacobi, as the
master: the outputs at t feed the inputs at t, then both step; the estimator starts from
the plant's outputs at t0; the estimator drives the plant's step_command, and
`operator.direct` is off, its default) and record every output of both components at every step:

  fmi    orchestration.cosim.master.CoSimulation over the built FMUs
  cores  plant_fmu.plant.Plant and estimator_fmu.estimator.Estimator in one Python loop

Before timing, the two are checked to record the same values (to 1e-9). Rounds are
interleaved (fmi, cores, fmi, cores, ...) so that machine noise hits both alike; the
table gives the fastest round and the median of each loop, their real-time factors and
ratios, and how many fmi rounds reached 100x. The requirements are judged on the fastest
rounds: on a shared machine whose speed swings by half from one round to the next, the
fastest round is the code's own cost, and slower ones add what other load took (the
reasoning of Python's timeit, which reports the minimum); the medians are printed beside. Building the FMUs, instantiating them (and constructing the cores)
and freeing them are timed apart from the stepping. Prints a table and writes JSON
(default benchmarks/results/closed_loop_speed.json).

    python benchmarks/closed_loop_speed.py [--rounds 15] [--duration 30] [--fmus DIR] [--json PATH]

Without --fmus the FMUs are built from the current sources into a temporary folder.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from operator import itemgetter
from pathlib import Path

import numpy as np

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUT_NAMES, INPUT_STARTS
from estimator_fmu.interface import OUTPUT_NAMES as ESTIMATOR_OUTPUTS
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.build import build_all
from fmu_common.parameters import declared
from orchestration.cosim.master import CoSimulation
from plant_fmu.interface import OUTPUT_NAMES as PLANT_OUTPUTS
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

# The `stepping` scenario (orchestration/runs/scenarios/stepping.toml) as start values by FMU name.
PLANT_START = {"operator.start_time": 10.0, "operator.step_interval": 7.9, "operator.steps": 2,
               "slip.time": 15.0, "seed": 1}
ESTIMATOR_START = {"synchronize": False}
STEP = 0.01
TOLERANCE = 1e-9
# The requirements, judged on the fastest rounds.
MIN_REAL_TIME_FACTOR = 100.0
MAX_RATIO = 1.7


def parameters(cls, start: dict[str, object]):
    """A parameter dataclass with FMU start values applied by dotted name, cast as the FMU does."""
    params = cls()
    fields = {meta["name"]: f for f, meta in declared(params)}
    for name, value in start.items():
        f = fields[name]
        cast = bool if f.type in ("bool", bool) else int if f.type in ("int", int) else float
        setattr(params, f.name, cast(value))
    return params


def _collected() -> float:
    """perf_counter after a full collection: the objects made before the loop (instantiation, the
    cores' construction) are collected here, not by the loop's first collections, so that the
    stepping is timed and counted (step_instructions) without them."""
    gc.collect()
    return time.perf_counter()


# --- (a) through the FMUs --------------------------------------------------------------------
def run_fmi(fmu_dir: Path, duration: float, step: float) -> dict:
    gc.collect()
    started = time.perf_counter()
    cosim = CoSimulation(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu",
                         PLANT_START, ESTIMATOR_START, step)
    setup = time.perf_counter() - started
    ready = _collected()
    try:
        result = cosim.run(duration)
        done = time.perf_counter()
    finally:
        cosim.close()
    closed = time.perf_counter()
    if result.error:
        raise SystemExit(f"the FMI loop failed: {result.error}")
    return dict(columns=result.columns, data=result.data, setup=setup, run=done - ready,
                teardown=closed - done)


# --- (b) the cores in one Python loop --------------------------------------------------------
def run_cores(duration: float, step: float) -> dict:
    gc.collect()
    started = time.perf_counter()
    plant_params = parameters(PlantParameters, PLANT_START)
    plant = Plant(plant_params)
    plant_out = plant.outputs
    estimator = Estimator(parameters(EstimatorParameters, ESTIMATOR_START),
                          {name: plant_out.get(name, INPUT_STARTS[name]) for name in INPUT_NAMES})
    estimator_out = estimator.outputs
    setup = time.perf_counter() - started
    ready = _collected()

    steps = int(round(duration / step))
    n_plant = len(PLANT_OUTPUTS)
    columns = ["time", *PLANT_OUTPUTS, *ESTIMATOR_OUTPUTS]
    data = np.empty((steps + 1, len(columns)))
    plant_values, estimator_values = itemgetter(*PLANT_OUTPUTS), itemgetter(*ESTIMATOR_OUTPUTS)
    connected = [name for name in INPUT_NAMES if name in plant_out]  # the others keep their starts
    input_values = itemgetter(*connected)
    for k in range(steps + 1):
        row = data[k]
        row[0] = k * step
        row[1:1 + n_plant] = plant_values(plant_out)
        row[1 + n_plant:] = estimator_values(estimator_out)
        if k == steps:
            break
        inputs = dict(INPUT_STARTS)
        inputs.update(zip(connected, input_values(plant_out)))  # plant outputs at t
        command = estimator_out["step_command"]                   # estimator output at t
        estimator.step(inputs, step)
        plant.step(step, command)
    done = time.perf_counter()
    return dict(columns=columns, data=data, setup=setup, run=done - ready, teardown=0.0)


def compare(fmi: dict, cores: dict) -> dict:
    """Largest differences between the two records, over the whole run and at the end."""
    if sorted(fmi["columns"]) != sorted(cores["columns"]):
        raise SystemExit(f"the loops record different columns: {sorted(set(fmi['columns']) ^ set(cores['columns']))}")
    if fmi["data"].shape != cores["data"].shape:
        raise SystemExit(f"the loops record different shapes: {fmi['data'].shape} vs {cores['data'].shape}")
    order = [fmi["columns"].index(name) for name in cores["columns"]]
    difference = np.abs(fmi["data"][:, order] - cores["data"])
    worst = int(np.argmax(difference[-1]))
    return dict(max_difference=float(difference.max()), final_max_difference=float(difference[-1].max()),
                final_worst_column=cores["columns"][worst],
                final_values={name: float(v) for name, v in zip(cores["columns"], cores["data"][-1])})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds of each loop (default 15)")
    parser.add_argument("--duration", type=float, default=30.0, help="simulated time per round [s] (default 30)")
    parser.add_argument("--fmus", type=Path, default=None,
                        help="folder with prebuilt FMUs (default: build from the sources into a temporary folder)")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "closed_loop_speed.json",
                        help="where to write the results (default benchmarks/results/closed_loop_speed.json)")
    args = parser.parse_args()
    steps = int(round(args.duration / STEP))

    with tempfile.TemporaryDirectory(prefix="closed_loop_speed_") as scratch:
        build_s = None
        fmu_dir = args.fmus
        if fmu_dir is None:
            fmu_dir = Path(scratch)
            started = time.perf_counter()
            build_all(fmu_dir)
            build_s = time.perf_counter() - started

        # Check (and warm up): same model, same data flow, same values.
        check = compare(run_fmi(fmu_dir, args.duration, STEP), run_cores(args.duration, STEP))
        if check["max_difference"] > TOLERANCE:
            raise SystemExit(f"the loops disagree: max |fmi - cores| = {check['max_difference']:.3e} "
                             f"(final worst: {check['final_worst_column']})")

        loops = {"fmi": lambda: run_fmi(fmu_dir, args.duration, STEP), "cores": lambda: run_cores(args.duration, STEP)}
        samples = {name: dict(us_per_step=[], setup_ms=[], teardown_ms=[]) for name in loops}
        for _ in range(args.rounds):
            for name, run in loops.items():
                timing = run()
                samples[name]["us_per_step"].append(timing["run"] / steps * 1e6)
                samples[name]["setup_ms"].append(timing["setup"] * 1e3)
                samples[name]["teardown_ms"].append(timing["teardown"] * 1e3)

    median = {name: {key: statistics.median(values) for key, values in s.items()} for name, s in samples.items()}
    us = {name: m["us_per_step"] for name, m in median.items()}
    real_time = {name: STEP * 1e6 / value for name, value in us.items()}
    ratio = us["fmi"] / us["cores"]
    fastest = {name: min(s["us_per_step"]) for name, s in samples.items()}
    # each round's fmi against the cores round right after it: less sensitive to slow spells
    paired = statistics.median(f / c for f, c in zip(samples["fmi"]["us_per_step"], samples["cores"]["us_per_step"]))

    fastest_real_time = {name: STEP * 1e6 / value for name, value in fastest.items()}
    fastest_ratio = fastest["fmi"] / fastest["cores"]
    reaching = sum(STEP * 1e6 / v >= MIN_REAL_TIME_FACTOR for v in samples["fmi"]["us_per_step"])

    print(f"closed loop, stepping scenario, {args.duration:g} s at {STEP:g} s ({steps} steps), "
          f"{args.rounds} interleaved rounds")
    print(f"{'loop':<8}{'fastest us/step':>17}{'x real time':>13}{'median us/step':>16}{'x real time':>13}"
          f"{'setup ms':>11}{'free ms':>9}")
    for name in loops:
        print(f"{name:<8}{fastest[name]:>17.1f}{fastest_real_time[name]:>13.1f}{us[name]:>16.1f}{real_time[name]:>13.1f}"
              f"{median[name]['setup_ms']:>11.1f}{median[name]['teardown_ms']:>9.1f}")
    if build_s is not None:
        print(f"build of both FMUs: {build_s:.1f} s (not timed above)")
    print(f"fmi/cores: {fastest_ratio:.2f} (fastest rounds), {ratio:.2f} (medians), {paired:.2f} (median of the paired rounds)")
    print(f"fmi rounds at {MIN_REAL_TIME_FACTOR:g}x real time or faster: {reaching} of {args.rounds}")
    print(f"max |fmi - cores| over the run: {check['max_difference']:.1e}")
    meets = dict(real_time_factor=fastest_real_time["fmi"] >= MIN_REAL_TIME_FACTOR, ratio=fastest_ratio <= MAX_RATIO)
    print(f"requirement (fastest rounds): fmi >= {MIN_REAL_TIME_FACTOR:g}x real time: "
          f"{'yes' if meets['real_time_factor'] else 'NO'}; fmi/cores <= {MAX_RATIO:g}: {'yes' if meets['ratio'] else 'NO'}")

    result = dict(benchmark="closed_loop_speed", scenario="stepping", plant_start=PLANT_START,
                  estimator_start=ESTIMATOR_START, duration_s=args.duration, step_size_s=STEP, steps=steps,
                  rounds=args.rounds, us_per_step=us, fastest_us_per_step=fastest, real_time_factor=real_time,
                  fastest_real_time_factor=fastest_real_time, fmi_rounds_at_min_real_time=reaching,
                  ratio_fmi_to_cores=ratio, ratio_fmi_to_cores_fastest=fastest_ratio, ratio_fmi_to_cores_paired=paired,
                  setup_ms={n: m["setup_ms"] for n, m in median.items()},
                  teardown_ms={n: m["teardown_ms"] for n, m in median.items()},
                  build_s=build_s, samples=samples, max_difference=check["max_difference"],
                  final_max_difference=check["final_max_difference"], final_values=check["final_values"],
                  requirement=dict(min_real_time_factor=MIN_REAL_TIME_FACTOR, max_ratio=MAX_RATIO, met=meets),
                  python=platform.python_version(), machine=platform.machine(), platform=sys.platform,
                  cpus=os.cpu_count(), load_average=os.getloadavg()[0])  # the machine's load, which the times include
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
