"""Sweep throughput on Dask: one worker against two on the same runs, then a full sweep.

  scaling  the same K runs of the phantom spec (30 s each) on an embedded LocalCluster of
           1 worker and on one of 2 workers, both started first (their start timed apart),
           in alternating rounds (1, 2, 1, 2, ...) so that machine noise hits both alike;
           each timing runs from submitting the first run to writing the table. The
           speedup is the median of the rounds' ratios. The tables are checked to be
           identical (wall times aside).
  full     `heartlander sweep --spec phantom` as a user runs it: N runs (default 1000) on
           the default embedded cluster (one worker per CPU), cluster start included.

Requirements: the full sweep of 1000 runs of 30 s within 10 minutes on
this 2-core machine; 2 workers at least 1.8 times faster than 1 (median of the rounds'
ratios). Prints a table, writes JSON (default benchmarks/results/sweep_scaling.json) and
exits 1, printing FAIL, when a requirement is missed.

    python benchmarks/sweep_scaling.py [--runs 1000] [--scaling-runs 20] [--rounds 5] [--fmus DIR] [--out DIR] [--json PATH]

With --out the full sweep's folder is kept (runs/, sweep.parquet): `heartlander robustness
--out X` with X/phantom as that folder then prints its table without running anything.

Without --fmus the FMUs are built from the current sources into a temporary folder.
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
from contextlib import ExitStack
from pathlib import Path

from orchestration.runs.runner import fmu_paths
from orchestration.sweeps.prepare import prepare
from orchestration.sweeps.runner import client_for, run_sweep
from orchestration.sweeps.spec import load_spec

MAX_FULL_S = 600.0   # 1000 runs of 30 s
FULL_RUNS = 1000
MIN_SPEEDUP = 1.8    # 2 workers against 1


def timed_sweep(sweep, out: Path, client) -> tuple[float, object]:
    started = time.perf_counter()
    table = run_sweep(sweep, out, client=client, show_progress=False)
    return time.perf_counter() - started, table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=FULL_RUNS, help="runs of the full sweep (default 1000)")
    parser.add_argument("--scaling-runs", type=int, default=20, help="runs of each scaling timing (default 20)")
    parser.add_argument("--rounds", type=int, default=5, help="scaling rounds (default 5)")
    parser.add_argument("--out", type=Path, help="keep the full sweep in this new folder (default: a temporary one)")
    parser.add_argument("--fmus", type=Path, help="folder of built FMUs (default: build into a temporary folder)")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "sweep_scaling.json")
    args = parser.parse_args()

    if args.out is not None and args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"--out {args.out} is not empty: a resumed sweep would not be timed")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        fmu_dir = args.fmus
        if fmu_dir is None:
            # imported here: the workers import this script again, and the builder imports the
            # FMUs' source packages, which would then run instead of the code inside the FMUs
            from fmu_common.build import build_all
            fmu_dir = scratch / "fmus"
            build_all(fmu_dir)
        fmus = fmu_paths(fmu_dir)
        spec = load_spec("phantom")
        duration = prepare(spec, fmus).scenario.duration

        # --- scaling: the same runs on 1 and on 2 workers ------------------------------------
        spec.n = args.scaling_runs
        sweep = prepare(spec, fmus)
        samples = {1: [], 2: []}
        startup = {}
        tables = {}
        with ExitStack() as stack:
            clients = {}
            for workers in (1, 2):
                started = time.perf_counter()
                clients[workers] = stack.enter_context(client_for(workers=workers))
                clients[workers].wait_for_workers(workers)
                startup[workers] = time.perf_counter() - started
            for round_ in range(args.rounds):
                for workers in (1, 2):
                    seconds, tables[workers] = timed_sweep(sweep, scratch / f"scaling-{round_}-{workers}", clients[workers])
                    samples[workers].append(seconds)
                    print(f"  round {round_ + 1}: {workers} worker(s), {args.scaling_runs} runs: {seconds:.1f} s",
                          file=sys.stderr)
        same = tables[1].drop_columns(["wall_time_s"]).equals(tables[2].drop_columns(["wall_time_s"]))
        failed_scaling = sum(e is not None for e in tables[2].column("error").to_pylist())
        ratios = [one / two for one, two in zip(samples[1], samples[2])]
        speedup = statistics.median(ratios)

        # --- the full sweep, as `heartlander sweep --spec phantom` runs it ---------------------
        full_dir = args.out or scratch / "full"
        spec.n = args.runs
        sweep = prepare(spec, fmus)
        started = time.perf_counter()
        full = run_sweep(sweep, full_dir, show_progress=False)
        full_s = time.perf_counter() - started
        walls = full.column("wall_time_s").to_pylist()
        failed_full = sum(e is not None for e in full.column("error").to_pylist())

    cpus = os.cpu_count()
    per_run = {w: statistics.median(s) / args.scaling_runs for w, s in samples.items()}
    print(f"phantom spec, {duration:g} s per run at {sweep.scenario.step_size:g} s; {cpus} CPUs")
    print(f"{'cluster':<22}{'runs':>6}{'seconds':>10}{'s per run':>11}{'runs/min':>10}{'startup s':>11}")
    for workers in (1, 2):
        seconds = statistics.median(samples[workers])
        print(f"{f'{workers} worker(s)':<22}{args.scaling_runs:>6}{seconds:>10.1f}{per_run[workers]:>11.3f}"
              f"{60 * args.scaling_runs / seconds:>10.0f}{startup[workers]:>11.1f}")
    print(f"{f'full ({cpus} workers)':<22}{args.runs:>6}{full_s:>10.1f}{full_s / args.runs:>11.3f}"
          f"{60 * args.runs / full_s:>10.0f}{'incl.':>11}")
    print(f"speedup 2 vs 1 worker: {speedup:.2f} (rounds: {', '.join(f'{r:.2f}' for r in ratios)}); "
          f"tables identical: {'yes' if same else 'NO'}")
    print(f"full sweep: median wall time per run on a worker {statistics.median(walls):.3f} s, "
          f"{failed_full} failed; scaling runs failed: {failed_scaling}")
    full_limit = MAX_FULL_S * args.runs / FULL_RUNS
    meets = dict(full_sweep=full_s <= full_limit, speedup=speedup >= MIN_SPEEDUP, identical=same,
                 no_failures=failed_full == 0 and failed_scaling == 0)
    for name, ok in meets.items():
        print(f"{'ok  ' if ok else 'FAIL'} {name}" + {
            "full_sweep": f": {full_s:.0f} s <= {full_limit:.0f} s for {args.runs} runs",
            "speedup": f": {speedup:.2f} >= {MIN_SPEEDUP}", "identical": ": 1- and 2-worker tables",
            "no_failures": ": every run without error"}[name])

    result = dict(benchmark="sweep_scaling", spec="phantom", duration_s=duration, step_size_s=sweep.scenario.step_size,
                  cpus=cpus, scaling_runs=args.scaling_runs, rounds=args.rounds, scaling_seconds=samples,
                  startup_seconds=startup, speedup=speedup, speedup_rounds=ratios, tables_identical=same,
                  full_runs=args.runs, full_seconds=full_s, full_failed=failed_full,
                  median_run_wall_s=statistics.median(walls),
                  requirement=dict(max_full_seconds=full_limit, min_speedup=MIN_SPEEDUP, met=meets),
                  python=platform.python_version(), machine=platform.machine(), platform=sys.platform)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    if not all(meets.values()):
        sys.exit(1)


if __name__ == "__main__":
    main()
