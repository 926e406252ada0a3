"""The digest of every shipped scenario's record, run through the FMUs: the check that a
refactoring leaves every result as it was.

    python benchmarks/record_digests.py                  # table, and benchmarks/results/record_digests.json
    python benchmarks/record_digests.py --check          # exit 1 when a digest differs from the JSON
    python benchmarks/record_digests.py --check --tolerance 1e-12   # or when a column moved by more than that

A digest is the SHA-256 of each column's float64 bytes (by column name, in sorted order),
so a change of the CSV's formatting does not change it and a change of one bit does. The
JSON keeps each column's values at every 500th row, to tell by how much a record moved.

The bits depend on the numerical environment as well as on the code: another numpy or BLAS
kernel moves the plant's tracker and truth columns by up to about 1e-13. Compare two trees
in one environment: write the JSON from the base tree, then `--check` the changed one.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from orchestration.cli import ensure_fmus
from orchestration.cosim.record import Record
from orchestration.runs import replay, runner, scenarios
from orchestration.runs.simulation import RunError, simulate

RESULTS = Path(__file__).parent / "results" / "record_digests.json"
SAMPLE_EVERY = 500


def _bytes(values: np.ndarray) -> bytes:
    return np.ascontiguousarray(values, dtype=np.float64).tobytes()


def digest(record: Record) -> str:
    h = hashlib.sha256()
    for name in sorted(record.columns):
        h.update(name.encode())
        h.update(_bytes(record[name]))
    return h.hexdigest()


def run_all(fmu_dir: Path) -> dict[str, dict]:
    out = {}
    for name in scenarios.shipped():
        try:
            record = run(scenarios.load(name), fmu_dir)
        except RunError as failure:
            raise SystemExit(f"record_digests: scenario {name} failed: {failure}") from None
        out[name] = {"rows": int(record.data.shape[0]), "sha256": digest(record),
                     "columns": {c: _column_digest(record[c]) for c in record.columns},
                     "sample": {c: record[c][::SAMPLE_EVERY].tolist() for c in record.columns}}
    return out


def _column_digest(values: np.ndarray) -> str:
    return hashlib.sha256(_bytes(values)).hexdigest()[:16]


def run(scenario: scenarios.Scenario, fmu_dir: Path) -> Record:
    """The run's record as the library's simulate gives it (RunError if an FMU stopped it)."""
    fmus = runner.fmu_paths(fmu_dir)
    if scenario.kind == "replay":
        names = [v.name for v in read_model_description(str(fmus["estimator"])).modelVariables
                 if v.causality == "input"]
        frames = replay.replay_inputs(scenario, names)
        return replay.simulate(fmus["estimator"], frames, scenario.step_size, scenario.start_values("estimator"))
    return simulate(fmus["plant"], fmus["estimator"], scenario.duration, scenario.step_size,
                    plant_start=scenario.start_values("plant"), estimator_start=scenario.start_values("estimator"))


def largest_change(old: dict, new: dict) -> float:
    """The largest absolute difference between two runs' sampled columns (inf if the shapes differ)."""
    worst = 0.0
    for column, values in old["sample"].items():
        other = new["sample"].get(column)
        if other is None or len(other) != len(values):
            return float("inf")
        a, b = np.asarray(values, dtype=float), np.asarray(other, dtype=float)
        same_nan = np.isnan(a) & np.isnan(b)
        diff = np.where(same_nan, 0.0, np.abs(a - b))
        worst = max(worst, float(np.nanmax(diff)) if diff.size else 0.0)
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed JSON instead of writing it")
    parser.add_argument("--tolerance", type=float, default=0.0, help="with --check: the largest change allowed")
    parser.add_argument("--fmu-dir", type=Path, default=Path("fmus"))
    args = parser.parse_args(argv)
    ensure_fmus(args.fmu_dir)
    runs = run_all(args.fmu_dir)
    if not args.check:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(runs) + "\n")
    committed = json.loads(RESULTS.read_text())
    failed = False
    print(f"{'scenario':<18} {'rows':>7}  {'sha256':<16}  {'same':<5} {'largest change':>14}  columns changed")
    for name, run in runs.items():
        old = committed.get(name)
        same = old is not None and old["sha256"] == run["sha256"]
        change = 0.0 if same else (largest_change(old, run) if old else float("inf"))
        ok = same or change <= args.tolerance
        failed |= not ok
        columns = [] if same or not old else [c for c, d in run["columns"].items()
                                              if old["columns"].get(c) != d]
        print(f"{name:<18} {run['rows']:>7}  {run['sha256'][:16]}  {'yes' if same else 'NO':<5} {change:>14.3g}  "
              f"{len(columns)}: {' '.join(columns[:6])}")
    if args.check and failed:
        print("record_digests: records changed beyond the tolerance", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
