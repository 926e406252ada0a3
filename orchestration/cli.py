"""The `heartlander` command line: build the FMUs, run scenarios, write reports.

    heartlander build [--out fmus] [--fmi 3] [--standalone]
                                               (the FMUs, HeartLander.ssp, HeartLanderClosedLoop.fmu;
                                               --fmi 3: the FMI 3.0 twins in fmus/fmi3; --standalone:
                                               FMUs that carry their own Python and numpy)
    heartlander host-env                       (shell exports for a native host such as `ecos`)
    heartlander run SCENARIO [--out DIR] [--set plant.NAME=VALUE ...] [--fmus DIR]
    heartlander report DIR
    heartlander inputs RUN.csv [--fmu fmus/HeartLanderEstimator.fmu] [--out FILE]
                                               (the FMU's inputs alone, as fmusim's --input-file takes them)
    heartlander demo [--out DIR] [--fmus DIR]
    heartlander sweep SCENARIO --n N --vary plant.NAME=DIST ... [--out DIR] [--scheduler ADDRESS]
                      [--workers W] [--seed S] [--duration D] [--spec SPEC] [--fmus DIR]
    heartlander robustness [--n 1000] [--out DIR] [--spec SPEC ...] [--scheduler ADDRESS] [--workers W]
    heartlander --version

Errors are reported in one line on stderr, with exit status 1 (130 for an interrupted
sweep): a bad option as well as a bad value, a run beyond a bound of orchestration.limits
(docs/bad-input.md), a malformed file (named in the line) or a run an FMU stopped. What a
person needs goes to stdout ("wrote ..." once a file is written) and stderr (progress,
what failed); the library's own messages go through the `heartlander` logger, shown from
WARNING up (from INFO with --verbose).
"""
from __future__ import annotations

import argparse
import importlib.metadata
import logging
import os
import shlex
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .cosim.fmi import FmuError
from .cosim.record import MissingColumn, RecordError
from .limits import LimitError
from .runs.runner import fmu_paths, run_scenario
from .runs.scenarios import ScenarioError, apply_override, check_against, load, shipped
from .runs.simulation import RunError

DEMO_SCENARIOS = ("stationary", "stepping", "sync-trial", "unsync-trial",
                  "paper-stationary", "paper-stepping", "paper-sync-trial", "paper-unsync-trial")


def _build(args: argparse.Namespace) -> int:
    """FMI 2.0: both FMUs, HeartLander.ssp and HeartLanderClosedLoop.fmu; FMI 3.0: both twins in <out>/fmi3."""
    from fmu_common.build import build_all

    from .cosim.container import ContainerError, build_container
    from .cosim.ssp import write_ssp
    try:
        for path in build_all(Path(args.out), args.fmi, args.standalone):
            print(f"wrote {path}")
        if args.fmi == 2:
            ssp = write_ssp(Path(args.out))
            print(f"wrote {ssp}")
            print(f"wrote {build_container(ssp)}")
    except (RuntimeError, ContainerError) as error:
        print(f"heartlander build: {error}", file=sys.stderr)
        return 1
    return 0


def _host_env(args: argparse.Namespace) -> int:
    from fmu_common.host_env import host_env

    from .cosim.native_hosts import ecos_executable
    env = host_env()
    for name in ("LD_PRELOAD", "PYTHONHOME", "HEARTLANDER_PYTHON", "HEARTLANDER_SITE_PACKAGES"):
        print(f"export {name}={shlex.quote(env[name])}")
    for name in ("PYTHONPATH", "LD_LIBRARY_PATH"):
        if name in env:  # ahead of what the caller has
            print(f"export {name}={shlex.quote(env[name])}${{{name}:+:${name}}}")
    try:
        ecos = ecos_executable()
        note = "" if os.access(ecos, os.X_OK) else " (pip leaves it without its execute bit: chmod +x it)"
        print(f"# the Ecos command line: {shlex.quote(str(ecos))}{note}")
    except RuntimeError:
        pass
    return 0


def ensure_fmus(fmu_dir: Path) -> None:
    """Build the FMUs when one is missing or older than its sources.

    The builder imports the FMUs' source packages, so it is imported here and not at the
    top: a sweep's worker processes import this module again, and a source package
    imported there would run instead of the code inside the FMU.
    """
    from fmu_common.build import build_all, stale
    if stale(fmu_dir):
        print(f"building the FMUs into {fmu_dir} ...", file=sys.stderr)
        build_all(fmu_dir)


def _run(args: argparse.Namespace) -> int:
    fmu_dir = Path(args.fmus)
    ensure_fmus(fmu_dir)
    scenario = load(args.scenario)
    for assignment in args.set or []:
        apply_override(scenario, assignment)
    scenario = _checked(scenario, fmu_dir)
    out = Path(args.out)
    try:
        summary = run_scenario(scenario, fmu_dir, out)
    except RunError as failure:
        first = str(failure).strip().splitlines()[0] if str(failure).strip() else "the run failed"
        raise RunError(f"{first} (the run up to there: {out / scenario.name}.csv and .json)", failure.record) from None
    print(f"wrote {out / (scenario.name + '.csv')} and {scenario.name}.json "
          f"({summary['real_time_factor']:.0f}x real time)")
    for name, value in summary["metrics"].items():
        if not isinstance(value, list):
            print(f"  {name:34s} {_format(value)}")
    return 0


def _checked(scenario, fmu_dir: Path):
    check_against(scenario.name, scenario, fmu_paths(fmu_dir))
    return scenario


def _report(args: argparse.Namespace) -> int:
    from .runs.run_files import RunFileError, check_run_dir
    run_dir = Path(args.dir)
    check_run_dir(run_dir)  # every summary and CSV, before the report reads them
    from .analysis.metric_table import UndeclaredMetric
    from .analysis.report import write_report  # matplotlib is loaded only when a report is made
    try:
        report = write_report(run_dir)
    except MissingColumn as missing:  # a column a figure needs, named with its file
        raise RecordError(str(missing)) from None
    except (RecordError, LimitError, OSError, UndeclaredMetric):  # their message names the file
        raise
    except (KeyError, TypeError, AttributeError, IndexError, ValueError) as error:  # what no check foresaw
        raise RunFileError(f"{run_dir}: the run files lack what the report needs: {type(error).__name__}: "
                           f"{error}") from None
    print(f"wrote {report}")
    return 0


def _inputs(args: argparse.Namespace) -> int:
    """Write `time` and the FMU's input columns of a run's CSV: fmusim refuses a column that
    names no input (fmpy ignores it, so it takes the run's CSV as it is)."""
    from .cosim.record import Record
    from .runs.scenarios import model_description
    fmu, run = Path(args.fmu), Path(args.csv)
    names = [v.name for v in model_description(fmu).modelVariables if v.causality == "input"]
    record = Record.read_csv(run)
    missing = [n for n in names if n not in record]
    if len(missing) == len(names):
        raise RecordError(f"{run}: no column names an input of {fmu.name}")
    out = Path(args.out) if args.out else run.with_name(f"{run.stem}-inputs.csv")
    record.select(names).write_csv(out, sidecar=False)
    print(f"wrote {out} (time and {len(names) - len(missing)} inputs of {fmu.name}"
          + (f"; not in the run, left at their start values: {', '.join(missing)})" if missing else ")"))
    return 0


def _demo(args: argparse.Namespace) -> int:
    from .analysis.report import format_table, summary_rows, write_report
    fmu_dir, out = Path(args.fmus), Path(args.out)
    ensure_fmus(fmu_dir)
    failed = []
    for name in DEMO_SCENARIOS:
        summary = run_scenario(load(name, fmu_paths(fmu_dir)), fmu_dir, out, raise_on_error=False)
        print(f"ran {name}: {summary['duration_s']:.0f} s simulated, {summary['real_time_factor']:.0f}x real time",
              file=sys.stderr)
        if summary["error"]:
            failed.append(f"{name}: {summary['error']}")
    report = write_report(out)
    print(format_table(summary_rows(out)))
    print(f"\nreport: {report}")
    if failed:
        raise FmuError("; ".join(failed))
    return 0


def _sweep_of(fmu_dir: Path, spec_name: str | None, scenario: str | None = None, vary: list[str] | None = None,
              **options):
    """The checked sweep to run: a spec file's (or the scenario's alone) with the options over it."""
    from .sweeps.prepare import prepare
    from .sweeps.spec import SweepError, SweepSpec, load_spec, parse_vary
    variations = [parse_vary(text) for text in vary or []]  # syntax first: no build for a typo
    if spec_name is not None:
        spec = load_spec(spec_name)
        if scenario is not None:
            spec.scenario = scenario
    elif scenario is None:
        raise SweepError("name a scenario (heartlander sweep SCENARIO ...) or a sweep spec (--spec NAME)")
    else:
        spec = SweepSpec(Path(scenario).stem, scenario)
    spec.with_vary(variations)
    for option, value in options.items():  # n, seed, duration
        if value is not None:
            setattr(spec, option, value)
    ensure_fmus(fmu_dir)
    return prepare(spec, fmu_paths(fmu_dir))


def _run_sweep(sweep, out: Path, args: argparse.Namespace):
    from .sweeps.report import write_sweep_report
    from .sweeps.runner import finished_runs, run_sweep
    try:
        table = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers)
        report = write_sweep_report(out, table, sweep.spec.name,
                                    sweep.spec.description or sweep.scenario.description,
                                    {v.key: v.distribution.text for v in sweep.variations})
    except KeyboardInterrupt:
        kept = len(finished_runs(out, sweep.spec.n))
        raise Interrupted(f"interrupted: {kept} of {sweep.spec.n} runs kept in {out / 'runs'}; "
                          "the same command resumes") from None
    return table, report


class Interrupted(RuntimeError):
    """Ctrl-C during a sweep: what was kept, reported in one line (exit status 130)."""


SWEEP_COMMANDS = ("sweep", "robustness")


@contextmanager
def _sigint_raises() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt inside, whatever disposition the process inherited.

    Python installs that handler at startup only if SIGINT is at its default: a process
    started with SIGINT ignored (as a shell without job control starts `cmd &`) keeps
    ignoring it, and a sweep sent SIGINT would run to its end and exit 0.
    """
    if threading.current_thread() is not threading.main_thread():  # signal.signal works there only
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if previous is not None:  # None: a handler set outside Python, which cannot be put back
            signal.signal(signal.SIGINT, previous)


def _interruptible(args: argparse.Namespace) -> int:
    """A sweep command: Ctrl-C ends it with one line and exit status 130 wherever it comes."""
    with _sigint_raises():
        try:
            return args.run(args)
        except KeyboardInterrupt:  # outside the runs and the report: before the first run or after
            raise Interrupted("interrupted") from None


def _sweep(args: argparse.Namespace) -> int:
    from .sweeps.report import failed, markdown_table
    sweep = _sweep_of(Path(args.fmus), args.spec, args.scenario, args.vary, n=args.n, seed=args.seed,
                      duration=args.duration)
    out = Path(args.out) if args.out else Path("out") / "sweeps" / sweep.spec.name
    table, report = _run_sweep(sweep, out, args)
    print(markdown_table({sweep.spec.name: table}))
    print(f"\nwrote {out / 'sweep.parquet'} ({table.num_rows} runs, {failed(table)} failed) and {report}")
    return 0


def _robustness(args: argparse.Namespace) -> int:
    from .sweeps.report import markdown_table
    from .sweeps.spec import shipped_specs
    tables = {}
    for name in args.spec or shipped_specs():
        sweep = _sweep_of(Path(args.fmus), name, n=args.n)
        out = Path(args.out) / sweep.spec.name
        tables[sweep.spec.name], report = _run_sweep(sweep, out, args)
        print(f"ran {sweep.spec.name}: {out / 'sweep.parquet'}, {report}", file=sys.stderr)
    print(markdown_table(tables))
    return 0


def _format(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 1, as every other error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(1)


def _folder(text: str) -> str:
    """A folder to write into or read from: a non-empty path that is not an existing file."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    if any(ord(c) < 32 for c in text):
        raise argparse.ArgumentTypeError(f"must name a folder, got a path with a control character: {text!r}")
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    return text


def _assignment(text: str) -> str:
    """One `--set` value: a single NAME=VALUE (checked in full by scenarios.apply_override)."""
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise argparse.ArgumentTypeError(f"takes one NAME=VALUE and nothing else, got {text!r}")
    return text


def _version() -> str:
    try:
        return importlib.metadata.version("heartlander")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def _workers(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"must be 1 .. 1024, got {value}")
    return value


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="heartlander", description="HeartLander co-simulation: FMUs, runs, reports")
    parser.add_argument("--version", action="version", version=f"heartlander {_version()}")
    parser.add_argument("--verbose", "-v", action="store_true", help="also show the library's INFO messages")
    commands = parser.add_subparsers(dest="command", required=True)
    build = commands.add_parser("build", help="build the FMUs, HeartLander.ssp and HeartLanderClosedLoop.fmu")
    build.add_argument("--out", type=_folder, default="fmus", help="destination folder (default: fmus)")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                       help="FMI version: 2 (default) or 3 (the FMI 3.0 twins, into OUT/fmi3)")
    build.add_argument("--standalone", action="store_true",
                       help="FMUs carrying their own Python and numpy (about 20 MB each), for machines without Python")
    build.set_defaults(run=_build)
    host_env = commands.add_parser("host-env", help="print the environment a native host needs for our FMUs")
    host_env.set_defaults(run=_host_env)
    run = commands.add_parser("run", help="run one scenario through the FMUs")
    run.add_argument("scenario", help=f"a shipped scenario ({', '.join(shipped())}) or a TOML file")
    run.add_argument("--out", type=_folder, default="out", help="folder for <scenario>.csv and .json (default: out)")
    run.add_argument("--set", action="append", type=_assignment, metavar="FMU.NAME=VALUE",
                     help="override a start value, e.g. plant.seed=3 or estimator.synchronize=false")
    run.add_argument("--fmus", type=_folder, default="fmus", help="folder of the FMUs (default: fmus)")
    run.set_defaults(run=_run)
    report = commands.add_parser("report", help="write report.html for a folder of runs")
    report.add_argument("dir", type=_folder, help="the folder of the runs")
    report.set_defaults(run=_report)
    inputs = commands.add_parser("inputs", help="write a run's CSV as an FMU's input file (for fmusim)")
    inputs.add_argument("csv", help="a run's CSV, e.g. out/stepping.csv")
    inputs.add_argument("--fmu", default="fmus/HeartLanderEstimator.fmu",
                        help="the FMU whose inputs to keep (default: fmus/HeartLanderEstimator.fmu)")
    inputs.add_argument("--out", help="the input file to write (default: RUN-inputs.csv beside the run)")
    inputs.set_defaults(run=_inputs)
    demo = commands.add_parser("demo", help="build, run the paper's scenarios, write the report")
    demo.add_argument("--out", type=_folder, default="out/demo", help="folder for the runs and the report (default: out/demo)")
    demo.add_argument("--fmus", type=_folder, default="fmus", help="folder of the FMUs (default: fmus)")
    demo.set_defaults(run=_demo)
    sweep = commands.add_parser("sweep", help="run a scenario N times with varied start values, on Dask")
    sweep.add_argument("scenario", nargs="?", help="a shipped scenario or a TOML file (default: the --spec's)")
    sweep.add_argument("--spec", help="a sweep spec: shipped (orchestration/sweeps/) or a TOML file")
    sweep.add_argument("--n", type=int, help="number of runs (default: the spec's, else 100)")
    sweep.add_argument("--vary", action="append", metavar="FMU.NAME=DIST",
                       help="e.g. plant.cardiac.frequency=uniform(1.0,1.4), plant.seed=randint(0,100000), "
                            "estimator.gate.position=choice(8,12,16), normal(m,s), loguniform(a,b) or a constant")
    sweep.add_argument("--seed", type=int, help="the sweep seed (default: the spec's, else 1)")
    sweep.add_argument("--duration", type=float, help="simulated seconds per run (default: the scenario's)")
    sweep.add_argument("--out", type=_folder, help="folder for runs/, sweep.parquet, report.html (default: out/sweeps/NAME)")
    _cluster_options(sweep)
    sweep.set_defaults(run=_sweep)
    robustness = commands.add_parser("robustness", help="run the shipped sweep specs, print the robustness table")
    robustness.add_argument("--n", type=int, default=1000, help="runs per spec (default: 1000)")
    robustness.add_argument("--out", type=_folder, default="out/robustness", help="folder of one folder per spec (default: out/robustness)")
    robustness.add_argument("--spec", action="append", help="only these specs (default: all shipped)")
    _cluster_options(robustness)
    robustness.set_defaults(run=_robustness)
    return parser


def _cluster_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scheduler", help="address (tcp://host:port) or scheduler file of a running Dask cluster "
                                            "(default: an embedded LocalCluster)")
    parser.add_argument("--workers", type=_workers, help="worker processes of the embedded cluster (default: CPU count)")
    parser.add_argument("--fmus", type=_folder, default="fmus", help="folder of the FMUs (default: fmus)")


def _show_library_messages(verbose: bool) -> None:
    """The `heartlander` logger's messages on stderr, one line each, as the CLI's own."""
    logger = logging.getLogger("heartlander")
    if not any(getattr(h, "heartlander_cli", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("heartlander: %(message)s"))
        handler.heartlander_cli = True
        logger.addHandler(handler)
    logger.setLevel(logging.INFO if verbose else logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    try:
        args = make_parser().parse_args(argv)
    except SystemExit as done:  # --help (0) or a usage error (1), already printed
        return done.code if isinstance(done.code, int) else 1
    _show_library_messages(args.verbose)
    try:
        return _interruptible(args) if args.command in SWEEP_COMMANDS else args.run(args)
    except (ScenarioError, FmuError, RuntimeError, ValueError, OSError, ArithmeticError, MemoryError,
            LimitError, MissingColumn) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        print(f"heartlander {args.command}: {message}", file=sys.stderr)
        return 130 if isinstance(error, Interrupted) else 1


if __name__ == "__main__":
    sys.exit(main())
