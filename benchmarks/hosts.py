"""Host speed: the same scenario in our master and in every host of orchestration.hosts, side by side.

Each host runs HeartLander.ssp with a scenario's parameter set (default `stepping`, 30 s at
0.01 s) through its runner, which records every output of both FMUs at every step (so the
time includes each runner's way of reading them: one batched get per type in the master,
ctypes calls per variable or per type in the others, a CSV file for the Ecos command line).
A run's cost splits into setup (load, instantiate, initialize, free) and stepping: each round
runs every host for the full duration and for `--short` seconds, and the stepping cost per
step is the difference of the two over the difference of their steps. Rounds are
interleaved (every host once per round) so that machine noise hits all alike; the table
gives medians over rounds and each host's largest difference from the master on the
estimate E and the truth E, from the first step on. Prints a table and writes JSON (default
benchmarks/results/hosts.json).

    python benchmarks/hosts.py [--rounds 3] [--scenario stepping] [--duration 30] [--short 2] [--fmus DIR] [--json PATH]

Without --fmus the FMUs are built from the current sources into a temporary folder. A host
that cannot load is listed with its reason.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from orchestration.build import build_all
from orchestration.hosts import HOSTS, HostError
from orchestration.master import simulate
from orchestration.scenarios import load
from orchestration.ssp import write_ssp

COMPARED = ("E.x", "E.y", "E.z", "truth.E.x", "truth.E.y", "truth.E.z")


def master_runner(fmu_dir: Path):
    """Our fmpy master as a runner with the hosts' signature (the set is the scenario of that name)."""
    def run(ssp: Path, stop: float, step: float, parameter_set: str) -> dict[str, np.ndarray]:
        scenario = load(parameter_set)
        result = simulate(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu", stop, step,
                          scenario.start_values("plant"), scenario.start_values("estimator"))
        if result.error:
            raise HostError(result.error)
        return {name: result[name] for name in result.columns}
    return run


def timed(run, ssp: Path, stop: float, step: float, parameter_set: str) -> tuple[float, dict]:
    started = time.perf_counter()
    record = run(ssp, stop, step, parameter_set)
    return time.perf_counter() - started, record


def largest_difference(reference: dict, record: dict, step: float) -> float:
    k_ref, k = (np.round(r["time"] / step).astype(int) for r in (reference, record))
    common = np.intersect1d(k_ref[k_ref >= 1], k)
    i, j = np.searchsorted(k_ref, common), np.searchsorted(k, common)
    return max(float(np.max(np.abs(reference[n][i] - record[n][j]))) for n in COMPARED)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--scenario", default="stepping")
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--short", type=float, default=2.0, help="duration of the run that measures setup [s]")
    parser.add_argument("--step", type=float, default=0.01)
    parser.add_argument("--fmus", type=Path)
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "hosts.json")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="heartlander-bench-") as scratch:
        fmu_dir = args.fmus or Path(scratch)
        if args.fmus is None:
            build_all(fmu_dir)
        ssp = write_ssp(fmu_dir, Path(scratch) / "HeartLander.ssp")
        runners = {"master": master_runner(fmu_dir), **HOSTS}
        n_long, n_short = round(args.duration / args.step), round(args.short / args.step)
        samples = {name: {"long": [], "short": []} for name in runners}
        failed, differences, reference = {}, {}, None
        for _ in range(args.rounds):
            for name, run in runners.items():
                if name in failed:
                    continue
                try:
                    long_time, record = timed(run, ssp, args.duration, args.step, args.scenario)
                    short_time, _ = timed(run, ssp, args.short, args.step, args.scenario)
                except HostError as error:
                    failed[name] = str(error)
                    continue
                samples[name]["long"].append(long_time)
                samples[name]["short"].append(short_time)
                if name == "master":
                    reference = reference or record
                elif reference is not None and name not in differences:
                    differences[name] = largest_difference(reference, record, args.step)

    rows = []
    for name in runners:
        if name in failed:
            rows.append({"host": name, "error": failed[name]})
            continue
        long_time = statistics.median(samples[name]["long"])
        per_step = statistics.median(
            (a - b) / (n_long - n_short) for a, b in zip(samples[name]["long"], samples[name]["short"]))
        rows.append({"host": name, "us_per_step": per_step * 1e6, "setup_ms": (long_time - per_step * n_long) * 1e3,
                     "run_s": long_time, "real_time_factor": args.duration / long_time,
                     "max_diff_from_master": differences.get(name, 0.0)})
    master_per_step = next((r["us_per_step"] for r in rows if r["host"] == "master" and "us_per_step" in r), None)
    print(f"{args.scenario}: {args.duration:g} s at {args.step:g} s, {args.rounds} rounds (medians)\n")
    print(f"{'host':10s} {'us per step':>11s} {'vs master':>9s} {'setup ms':>9s} {'x real time':>11s} {'max diff E':>10s}")
    for row in rows:
        if "error" in row:
            print(f"{row['host']:10s} cannot run: {row['error']}")
            continue
        ratio = row["us_per_step"] / master_per_step if master_per_step else float("nan")
        print(f"{row['host']:10s} {row['us_per_step']:11.1f} {ratio:9.2f} {row['setup_ms']:9.1f} "
              f"{row['real_time_factor']:11.1f} {row['max_diff_from_master']:10.1e}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({
        "scenario": args.scenario, "duration_s": args.duration, "step_s": args.step, "rounds": args.rounds,
        "short_s": args.short, "python": sys.version.split()[0], "machine": platform.machine(),
        "cpus": os.cpu_count(), "load_average": os.getloadavg()[0], "hosts": rows,  # the load, which the times include
        "samples": samples}, indent=2))
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
