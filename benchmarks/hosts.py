"""The cross-host table: the same scenario in our master and in every other host, side by side.

Each host runs HeartLander.ssp (or the FMUs it is made of) with a scenario's parameter set
(default `stepping`, 30 s at 0.01 s) and records every output it has at every step. For each
host the table gives

* its version and the FMI version of what it runs;
* the preparation it needs: measured for the native hosts (a 0.2 s run started as a user
  would, without `heartlander host-env`; "none" if that runs, else what was needed and the
  failure seen without it); "none" for the Python hosts (the FMUs find Python in the process);
* its agreement with the master: the largest |difference| over every output both record,
  at the same communication points from t = h on (phases modulo their period);
* its time per step (the stepping cost: each round runs the full duration and `--short`
  seconds, and the cost per step is their difference over the difference of their steps)
  and its setup time (load, instantiate, initialize, free).

Rounds are interleaved (every host once per round) so that machine noise hits all alike; the
table gives medians over rounds. fmusim comes in with HEARTLANDER_FMUSIM=path. Prints the table
and writes JSON (default benchmarks/results/hosts.json).

    python benchmarks/hosts.py [--rounds 3] [--scenario stepping] [--duration 30] [--short 2] [--fmus DIR] [--json PATH]

Without --fmus the FMUs (FMI 2.0 and the FMI 3.0 twins) are built from the current sources
into a temporary folder. A host that cannot run is listed with its reason.
"""
from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from estimator_fmu import interface as estimator_interface
from fmu_common.arrays import group
from fmu_common.build import FMI3_DIR, build_all
from orchestration.cosim import master3, native_hosts
from orchestration.cosim.hosts import HOSTS, HostError
from orchestration.cosim.ssp import write_ssp
from orchestration.runs.scenarios import load
from orchestration.runs.simulation import RunError, simulate
from plant_fmu import interface as plant_interface

PERIODS = {"truth.resp_phase": 2.0, "resp_phase": 2.0, "truth.cardiac_phase": 1.0, "cardiac_phase": 1.0}
NATIVE = {"ecos_cli": native_hosts.run_ecos_cli, "fmusim": native_hosts.run_fmusim}
PREPARATION = {"ecos_cli": "host-env (LD_PRELOAD=libpython, PYTHONPATH=site-packages)",
               "fmusim": "host-env (LD_PRELOAD=libpython, PYTHONPATH=site-packages), and PYTHONHOME where "
                         "another python3 comes first on PATH"}


def _version(package: str) -> str:
    try:
        return f"{package} {importlib.metadata.version(package)}"
    except importlib.metadata.PackageNotFoundError:
        return f"{package} (not installed)"


def _fmusim_version() -> str:
    try:
        done = subprocess.run([str(native_hosts.fmusim_executable()), "--version"], capture_output=True, text=True, timeout=30)
        return (done.stdout.strip() or done.stderr.strip()).splitlines()[0]
    except (HostError, OSError, subprocess.TimeoutExpired):
        return "fmusim"


def describe() -> dict[str, tuple[str, str, str]]:
    """{runner: (host, version, FMI version)}."""
    toolbox = _version("fmu-manipulation-toolbox")
    return {
        "master": ("our master (orchestration.cosim.master)", _version("fmpy"), "2.0"),
        "master_fmi3": ("our master on the FMI 3.0 twins (orchestration.cosim.master3)", _version("fmpy"), "3.0"),
        "fmpy_ssp": ("fmpy simulate_ssp", _version("fmpy"), "2.0"),
        "libcosim": ("libcosim", _version("libcosimpy"), "2.0"),
        "ecospy": ("Ecos, Python API", _version("ecospy"), "2.0"),
        "ecos_cli": ("Ecos, command line (native)", _version("ecospy"), "2.0"),
        "container": ("HeartLanderClosedLoop.fmu in fmpy", f"{toolbox}, {_version('fmpy')}", "2.0 (container of 2.0)"),
        "fmusim": ("HeartLanderClosedLoop.fmu in fmusim (native)", f"{_fmusim_version()}, {toolbox}",
                   "2.0 (container of 2.0)"),
    }


def master_runner(fmu_dir: Path):
    """Our fmpy master as a runner with the hosts' signature (the set is the scenario of that name)."""
    def run(ssp: Path, stop: float, step: float, parameter_set: str) -> dict[str, np.ndarray]:
        scenario = load(parameter_set)
        try:
            result = simulate(fmu_dir / "HeartLanderPlant.fmu", fmu_dir / "HeartLanderEstimator.fmu", stop, step,
                              scenario.start_values("plant"), scenario.start_values("estimator"))
        except RunError as failure:
            raise HostError(str(failure)) from None
        return {name: result[name] for name in result.columns}
    return run


def master3_runner(fmu_dir: Path):
    """The FMI 3.0 twins' loop, its array elements named back as the FMI 2.0 scalars (`E[1]` -> `E.x`)."""
    scalar = {}
    for interface in (plant_interface, estimator_interface):
        for g in group(interface.OUTPUTS):
            scalar.update({(f"{g.name}[{i}]" if g.size else g.name): m for i, m in enumerate(g.members, 1)})

    def run(ssp: Path, stop: float, step: float, parameter_set: str) -> dict[str, np.ndarray]:
        scenario = load(parameter_set)
        try:
            record = master3.simulate(fmu_dir / FMI3_DIR / "HeartLanderPlant.fmu",
                                      fmu_dir / FMI3_DIR / "HeartLanderEstimator.fmu", stop, step,
                                      scenario.start_values("plant"), scenario.start_values("estimator"))
        except master3.FmuError as error:
            raise HostError(str(error)) from None
        return {scalar.get(name, name): values for name, values in record.items()}
    return run


def preparation(name: str, ssp: Path, scenario: str, step: float) -> tuple[str, str]:
    """(what a host needs before it runs our FMUs, what happened without it): measured for the native ones."""
    if name not in NATIVE:
        return "none", ""
    try:
        # 0.2 s: the Ecos command line itself dies of SIGFPE on runs under about ten steps
        NATIVE[name](ssp, 0.2, step, scenario, prepared=False)
        return "none", ""
    except HostError as error:
        return PREPARATION[name], str(error)


def largest_difference(reference: dict, record: dict, step: float) -> float:
    """Max |record - reference| over the outputs both have, at the common rows from t = h on."""
    k_ref, k = (np.round(r["time"] / step).astype(int) for r in (reference, record))
    common = np.intersect1d(k_ref[k_ref >= 1], k)
    i, j = np.searchsorted(k_ref, common), np.searchsorted(k, common)
    worst = 0.0
    for name in set(reference) & set(record) - {"time"}:
        difference = np.asarray(record[name][j], float) - np.asarray(reference[name][i], float)
        period = PERIODS.get(name)
        if period is not None:
            difference = (difference + period / 2) % period - period / 2
        worst = max(worst, float(np.max(np.abs(difference))))
    return worst


def timed(run, ssp: Path, stop: float, step: float, parameter_set: str) -> tuple[float, dict]:
    started = time.perf_counter()
    record = run(ssp, stop, step, parameter_set)
    return time.perf_counter() - started, record


def measure(runners: dict, ssp: Path, args: argparse.Namespace) -> tuple[dict, dict, dict]:
    """Interleaved rounds: ({host: {"long": [s], "short": [s]}}, {host: error}, {host: max difference})."""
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
    return samples, failed, differences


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
            build_all(fmu_dir, 3)
        ssp = write_ssp(fmu_dir, Path(scratch) / "HeartLander.ssp")
        runners = {"master": master_runner(fmu_dir), "master_fmi3": master3_runner(fmu_dir), **HOSTS}
        samples, failed, differences = measure(runners, ssp, args)
        prepared = {name: preparation(name, ssp, args.scenario, args.step) for name in runners if name not in failed}

    n_long, n_short = round(args.duration / args.step), round(args.short / args.step)
    about = describe()
    rows = []
    for name in runners:
        host, version, fmi = about[name]
        row = {"runner": name, "host": host, "version": version, "fmi": fmi}
        if name in failed:
            rows.append({**row, "error": failed[name]})
            continue
        long_time = statistics.median(samples[name]["long"])
        per_step = statistics.median(
            (a - b) / (n_long - n_short) for a, b in zip(samples[name]["long"], samples[name]["short"]))
        rows.append({**row, "preparation": prepared[name][0], "unprepared": prepared[name][1],
                     "max_diff_from_master": differences.get(name, 0.0),
                     "us_per_step": per_step * 1e6, "setup_ms": (long_time - per_step * n_long) * 1e3,
                     "run_s": long_time, "real_time_factor": args.duration / long_time})
    print(f"{args.scenario}: {args.duration:g} s at {args.step:g} s, {args.rounds} rounds (medians)\n")
    print(f"{'runner':12s} {'FMI':>4s} {'us/step':>8s} {'setup ms':>8s} {'max diff':>8s}  {'preparation':9s} version")
    for row in rows:
        if "error" in row:
            print(f"{row['runner']:12s} {row['fmi'][:3]:>4s} cannot run: {row['error']}")
            continue
        print(f"{row['runner']:12s} {row['fmi'][:3]:>4s} {row['us_per_step']:8.1f} {row['setup_ms']:8.1f} "
              f"{row['max_diff_from_master']:8.1e}  {row['preparation'].split(' ')[0]:9s} {row['version']}")
    for row in rows:
        if row.get("unprepared"):
            print(f"{row['runner']} needs {row['preparation']}; without: {row['unprepared']}")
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
