"""Instructions per closed-loop step, counted by valgrind's callgrind: a machine-independent
cost that repeats to within a few instructions (OPENBLAS_NUM_THREADS=1, PYTHONHASHSEED=0).

Each loop of `closed_loop_speed` (the `stepping` scenario's settings) runs twice under
callgrind, for a short and a long duration; the difference of the two counts over the
difference of their steps is the cost of one step, without start-up and instantiation (each
loop collects its garbage before its first step, so that no collection of the start-up's
objects falls between the two runs' ends).

    python benchmarks/step_instructions.py [--short 4] [--long 12] [--fmus DIR] [--json PATH]

Prints a table and writes JSON (default benchmarks/results/step_instructions.json).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
STEP = 0.01
LOOPS = ("fmi", "cores")
_CHILD = """
import sys
from pathlib import Path
sys.path.insert(0, {here!r})
import closed_loop_speed as c
loop, duration, fmus = sys.argv[1], float(sys.argv[2]), Path(sys.argv[3])
c.run_fmi(fmus, duration, c.STEP) if loop == "fmi" else c.run_cores(duration, c.STEP)
"""


def count(loop: str, duration: float, fmu_dir: Path) -> int:
    """The instructions callgrind counts over one run of `loop` for `duration` seconds."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONHASHSEED="0")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "callgrind.out"
        done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c",
                               _CHILD.format(here=str(HERE)), loop, str(duration), str(fmu_dir)],
                              env=env, capture_output=True, text=True)
        if done.returncode != 0:
            lines = [line for line in done.stderr.splitlines() if line.strip() and not line.startswith("==")]
            raise RuntimeError(f"the {loop} loop under callgrind exited {done.returncode}: "
                               f"{lines[-1] if lines else 'no output'}")
        found = re.search(r"^summary:\s+(\d+)", out.read_text(), re.MULTILINE)
    if not found:
        raise RuntimeError(f"no summary line in callgrind's output for the {loop} loop")
    return int(found.group(1))


def per_step(loop: str, short: float, long: float, fmu_dir: Path) -> float:
    steps = round((long - short) / STEP)
    return (count(loop, long, fmu_dir) - count(loop, short, fmu_dir)) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=float, default=4.0)
    parser.add_argument("--long", type=float, default=12.0)
    parser.add_argument("--fmus", type=Path, help="built FMUs (default: built from the sources into a temporary folder)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "step_instructions.json")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("step_instructions: valgrind is not installed (apt-get install valgrind)")
    with tempfile.TemporaryDirectory() as folder:
        fmu_dir = args.fmus
        if fmu_dir is None:
            from fmu_common.build import build_all
            fmu_dir = Path(folder)
            build_all(fmu_dir)
        result = {loop: per_step(loop, args.short, args.long, fmu_dir) for loop in LOOPS}
    print(f"{'loop':<8} {'instructions a step':>20}")
    for loop, value in result.items():
        print(f"{loop:<8} {value / 1e3:>18.1f} k")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"instructions_per_step": result, "short_s": args.short,
                                     "long_s": args.long, "step_s": STEP}, indent=2) + "\n")


if __name__ == "__main__":
    main()
