"""Sweeps on Dask: each worker keeps its loaded FMUs and resets them between runs.

A run is a task that takes its start values and returns its row: the worker simulates,
computes the metrics and sends back a few hundred bytes, never the recorded outputs.
Loading the two FMUs (model descriptions, extraction, instantiation: ~0.1 s) happens
once per worker process and FMU pair; every later run on that worker resets the same
instances (`CoSimulation.reset`, ~5 ms), which gives the same results bit for bit.

The client writes each finished row to `DIR/runs/<index>.json` as it arrives, so an
interrupted sweep loses only the runs in flight: run it again with the same folder and
settings and it does only the missing runs, then writes `DIR/sweep.parquet`. A folder
holding a sweep with other settings (`DIR/spec.json`) is refused. Workers must see the
FMUs at the client's paths (a shared file system, or this machine).

pythonfmu FMUs run their Python code in the worker's own interpreter, through its one
sys.modules: a worker that has imported the FMUs' source packages (plant_fmu, ...) would
run those instead of the code built into the FMUs, and one that loaded an FMU keeps its
code after a rebuild. Both are refused as the runs' errors: start workers from a script
that does not import the sources (a LocalCluster's workers import the client's main
module again), and restart them after `heartlander build`.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from multiprocessing import resource_tracker
from pathlib import Path

from ..analysis.evaluate import evaluate
from ..cosim.master import CoSimulation
from ..extras import require
from ..progress import progress_bar
from .errors import SweepError
from .prepare import Sweep
from .table import RUNS_DIR, arrow_table, row_file, row_of

SPEC_FILE, TABLE_FILE = "spec.json", "sweep.parquet"


# --- the worker side ----------------------------------------------------------------------------
@dataclass(frozen=True)
class RunJob:
    """Everything one run needs, small enough to ship per task."""
    index: int
    values: dict
    plant_fmu: str
    estimator_fmu: str
    step_size: float
    duration: float
    plant_start: dict
    estimator_start: dict
    windows: dict


# (plant path, estimator path, step size) -> the loop this process reuses
_LOOPS: dict[tuple, CoSimulation] = {}
# every FMU this process loaded, with its modification time then; and the folders its code came
# from, each with the Python packages it held, listed at load: a closed instance's folder is
# removed (orchestration.cosim.extraction) while the modules imported from it stay loaded
_LOADED: dict[str, int] = {}
_RESOURCES: dict[Path, list[str]] = {}


def _check_unchanged(path: str) -> None:
    """A pythonfmu FMU's Python modules stay loaded in the process: a rebuilt FMU would run old code."""
    mtime = os.stat(path).st_mtime_ns
    if _LOADED.setdefault(path, mtime) != mtime:
        raise RuntimeError(f"{path} was rebuilt after this worker loaded it; restart the workers")


def foreign_modules() -> list[str]:
    """The FMUs' Python packages that this process imported from elsewhere than the FMUs.

    A pythonfmu FMU imports the packages in its resources/ through the process's one
    sys.modules: one already imported (from a source tree, say) runs instead of the code
    the FMU was built with, and its variables no longer match the model description.
    """
    foreign = set()
    for name in {name for names in _RESOURCES.values() for name in names}:
        origin = getattr(sys.modules.get(name), "__file__", None)
        if origin and not _in_an_fmu(Path(origin).resolve()):
            foreign.add(f"{name} ({origin})")
    return sorted(foreign)


def _in_an_fmu(origin: Path) -> bool:
    """Whether a module's file lies in an FMU's resources (one this process extracted, also of a
    run that failed before its folders were listed)."""
    return any(origin.is_relative_to(r) for r in _RESOURCES) or any(
        folder.name == "resources" and (folder.parent / "modelDescription.xml").is_file() for folder in origin.parents)


def _packages(folder: Path) -> list[str]:
    """The importable names in an FMU's resources folder: its modules and packages."""
    return [entry.stem if entry.suffix == ".py" else entry.name for entry in folder.iterdir()
            if entry.suffix == ".py" or (entry / "__init__.py").exists()]


def _forget(key: tuple) -> None:
    cosim = _LOOPS.pop(key, None)
    if cosim is not None:
        cosim.close()


def run_job(job: RunJob) -> dict:
    """Simulate one run on this process's cached instances and return its row; any
    failure becomes the row's error (a failed run's instances are not reused)."""
    started = time.perf_counter()
    metrics, error = None, None
    key = (job.plant_fmu, job.estimator_fmu, job.step_size)
    try:
        _check_unchanged(job.plant_fmu)
        _check_unchanged(job.estimator_fmu)
        cosim = _LOOPS.get(key)
        if cosim is None:
            cosim = CoSimulation(Path(job.plant_fmu), Path(job.estimator_fmu), job.plant_start,
                                 job.estimator_start, job.step_size)
            _LOOPS[key] = cosim
            for folder in ((Path(c.unzipped) / "resources").resolve() for c in cosim.components.values()):
                _RESOURCES[folder] = _packages(folder)
            foreign = foreign_modules()
            if foreign:
                raise RuntimeError("this worker imported the FMUs' packages from outside the FMUs, whose code would "
                                   f"run instead of the FMUs' own: {', '.join(foreign)}; start workers from a "
                                   "script that does not import them")
        else:
            cosim.reset(job.plant_start, job.estimator_start)
        result = cosim.run(job.duration)
        error = result.error
        if error is None:
            metrics = evaluate(result, job.windows)
    except Exception as failure:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
        error = f"{type(failure).__name__}: {failure}"
    if error is not None:
        _forget(key)
    return row_of(job.index, job.values, metrics, time.perf_counter() - started, error)


# --- the client side ----------------------------------------------------------------------------
def jobs(sweep: Sweep, indices: list[int]) -> list[RunJob]:
    scenario = sweep.scenario
    made = []
    for index in indices:
        values = sweep.values(index)
        starts = sweep.start_values(values)
        made.append(RunJob(index, values, str(sweep.fmus["plant"]), str(sweep.fmus["estimator"]),
                           scenario.step_size, scenario.duration, starts["plant"], starts["estimator"],
                           sweep.windows(starts["estimator"])))
    return made


@contextmanager
def client_for(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A dask Client: on the cluster at `scheduler` (an address or a scheduler file), or on
    an embedded LocalCluster of `workers` processes (default: the CPU count), 1 thread each."""
    require("distributed", "sweep")
    from distributed import Client, LocalCluster
    if scheduler is not None:
        if workers is not None:
            raise SweepError("--workers applies to the embedded cluster only, not with --scheduler")
        try:
            client = (Client(scheduler_file=scheduler, timeout="20s") if Path(scheduler).is_file()
                      else Client(scheduler, timeout="20s"))
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(f"cannot connect to the scheduler at {scheduler}: {error}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if n_workers < 1:
        raise SweepError(f"--workers must be at least 1, got {n_workers}")
    with ExitStack() as stack:
        with _sigint_held_back():  # from the cluster's threads and worker processes, made meanwhile
            # dashboard_address ":0": the scheduler serves HTTP anyway; a free port, never a clash on 8787.
            # silence_logs CRITICAL: a run's failure reaches the client through its future, and what the
            # workers log as errors is the cluster's own teardown (a heartbeat to a scheduler that is
            # closing, after an interrupt), a traceback on the terminal where one line should stand
            cluster = stack.enter_context(LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                                       dashboard_address=":0", silence_logs=logging.CRITICAL))
        yield stack.enter_context(Client(cluster))


@contextmanager
def _sigint_held_back() -> Iterator[None]:
    """SIGINT blocked in this thread meanwhile, and so in the threads it starts and the worker
    processes they spawn: a terminal's Ctrl-C, sent to the whole process group, reaches the
    client alone, which closes the cluster (each worker would print a traceback). One sent
    meanwhile is delivered when unblocked, inside the caller's ExitStack."""
    resource_tracker.ensure_running()  # started later, it would unblock SIGINT in the thread starting it
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def finished_runs(out_dir: Path, n: int) -> dict[int, dict]:
    """The rows already written to `out_dir/runs/`, by index, for indices below n."""
    rows = {}
    for path in (Path(out_dir) / RUNS_DIR).glob("*.json"):
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # unreadable: the run is done again
        if isinstance(row, dict) and isinstance(row.get("run"), int) and 0 <= row["run"] < n:
            rows[row["run"]] = row
    return rows


def claim(out_dir: Path, sweep: Sweep) -> None:
    """Make `out_dir` this sweep's folder, or check that it already is."""
    out_dir = Path(out_dir)
    fingerprint = json.loads(json.dumps(sweep.fingerprint()))
    path = out_dir / SPEC_FILE
    if path.exists():
        try:
            held = json.loads(path.read_text())
        except ValueError:
            raise SweepError(f"{path} is not a sweep spec; use another --out") from None
        if held != fingerprint:
            differs = sorted(k for k in set(held) | set(fingerprint) if held.get(k) != fingerprint.get(k))
            raise SweepError(f"{out_dir} holds a sweep with other settings (differing: {', '.join(differs)}); "
                             "use another --out or remove it")
        return
    if (out_dir / RUNS_DIR).exists() and any((out_dir / RUNS_DIR).iterdir()):
        raise SweepError(f"{out_dir / RUNS_DIR} holds runs of an unknown sweep; use another --out or remove it")
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_atomically(path, json.dumps(fingerprint, indent=2, sort_keys=True) + "\n")


def _write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    partial.write_text(text)
    os.replace(partial, path)


def run_sweep(sweep: Sweep, out_dir: Path, scheduler: str | None = None, workers: int | None = None,
              show_progress: bool = True, client=None):
    """Run the sweep's missing runs on Dask, writing each row as it arrives; then write
    and return the run table (`out_dir/sweep.parquet`). With `client`, use that one."""
    out_dir = Path(out_dir)
    claim(out_dir, sweep)
    n = sweep.spec.n
    done = finished_runs(out_dir, n)
    pending = [i for i in range(n) if i not in done]
    if pending:
        with progress_bar(f"sweep {sweep.spec.name}", n, "run", show_progress, initial=len(done)) as bar:
            if client is not None:
                _submit_all(client, sweep, pending, out_dir, done, bar)
            else:
                with client_for(scheduler, workers) as made:
                    _submit_all(made, sweep, pending, out_dir, done, bar)
    return consolidate(sweep, out_dir)


def _submit_all(client, sweep: Sweep, pending: list[int], out_dir: Path, done: dict, bar) -> None:
    from distributed import as_completed
    tag = uuid.uuid4().hex[:8]
    todo = jobs(sweep, pending)
    futures = {client.submit(run_job, job, key=f"heartlander-run-{tag}-{job.index}", pure=False): job
               for job in todo}
    for future in as_completed(futures):
        job = futures[future]
        try:
            row = future.result()
        except Exception as failure:  # noqa: BLE001 - e.g. the worker died (KilledWorker): recorded
            row = row_of(job.index, job.values, None, float("nan"), f"{type(failure).__name__}: {failure}")
        future.release()
        _write_atomically(Path(out_dir) / row_file(job.index), json.dumps(row) + "\n")
        done[job.index] = row
        bar.update(1)


def consolidate(sweep: Sweep, out_dir: Path):
    """Write `out_dir/sweep.parquet` from the rows in `out_dir/runs/` and return the table."""
    require("pyarrow", "sweep")
    import pyarrow.parquet as pq
    rows = finished_runs(out_dir, sweep.spec.n)
    missing = [i for i in range(sweep.spec.n) if i not in rows]
    if missing:
        raise SweepError(f"{len(missing)} runs have no row in {Path(out_dir) / RUNS_DIR} (first: {missing[0]})")
    table = arrow_table(sweep, list(rows.values()))
    pq.write_table(table, Path(out_dir) / TABLE_FILE)
    return table
