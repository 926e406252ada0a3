"""The native hosts (no Python of their own): the Ecos command line on the SSP, and fmusim on the
closed-loop FMU. Each runs in a child process with `fmu_common.host_env.native_env`: prepared
(what `heartlander host-env` exports) or, unprepared, as a user starts it.
"""
from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from fmu_common.host_env import host_env, native_env

from .host_common import HostError, _steps, check_parameter_bounds, outputs
from .record import Record
from .ssp import read_parameter_set, variant_copy

# --- fmusim (the Reference FMUs' native simulator) on the closed-loop FMU ------------------------

FMUSIM_VARIABLE = "HEARTLANDER_FMUSIM"


def fmusim_executable() -> Path:
    """fmusim from HEARTLANDER_FMUSIM (it is not on PyPI: built from the Reference FMUs' sources)."""
    configured = os.environ.get(FMUSIM_VARIABLE)
    if not configured:
        raise HostError(f"fmusim is not installed here: set {FMUSIM_VARIABLE} to its path")
    if not (Path(configured).is_file() and os.access(configured, os.X_OK)):
        raise HostError(f"{FMUSIM_VARIABLE}={configured} is not an executable file")
    return Path(configured)


def run_fmusim(ssp: Path, stop: float, step: float, parameter_set: str, prepared: bool = True,
               timeout: float = 300.0) -> Record:
    """fmusim on HeartLanderClosedLoop.fmu built from the SSP (one FMU: fmusim hosts no system),
    the named set as `--start-value <component>.<name> <value>`; reads its CSV (rows 0, h, ..., stop).

    With `prepared` it runs with what `heartlander host-env` exports; without, as a user starts it.
    """
    n = _steps(stop, step)
    chosen = read_parameter_set(ssp, parameter_set)
    executable = fmusim_executable()
    from .container import ContainerError, build_container, exposed_outputs
    starts = []
    for component, values in chosen.items():
        for name, (kind, value) in values.items():
            text = repr(float(value)) if kind == "Real" else str(int(value)) if kind == "Integer" else \
                ("true" if value else "false")
            starts += ["--start-value", f"{component}.{name}", text]
    with tempfile.TemporaryDirectory(prefix="heartlander-fmusim-") as folder:
        try:
            path = build_container(ssp, Path(folder), step)
        except ContainerError as error:
            raise HostError(str(error)) from None
        csv = Path(folder) / "out.csv"
        command = [str(executable), "--interface-type", "cs", "--stop-time", repr(n * step),
                   "--output-interval", repr(float(step)), *starts, "--output-file", str(csv), str(path)]
        try:
            done = subprocess.run(command, cwd=folder, env=native_env(prepared, host_env() if prepared else {}), capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired:
            raise HostError(f"fmusim did not finish in {timeout:g} s") from None
        if done.returncode != 0 or not csv.exists():
            lines = [line for line in (done.stderr + done.stdout).splitlines() if line.strip()]
            raise HostError(f"fmusim exited {done.returncode}: {lines[-1] if lines else 'no output'}")
        with csv.open() as lines:
            header = [h.strip().strip('"') for h in lines.readline().split(",")]
        table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    record = {"time": table[:, header.index("time")]}
    for _, name, _ in exposed_outputs(ssp):
        record[name] = table[:, header.index(name)]
    if len(record["time"]) != n + 1:
        raise HostError(f"fmusim wrote {len(record['time'])} rows, expected {n + 1}")
    return Record.from_columns(record)


# --- Ecos: the native command line --------------------------------------------------------------

def ecos_executable() -> Path:
    """The `ecos` command line shipped in the ecospy wheel (pip leaves it without its execute bit)."""
    try:
        files = importlib.metadata.files("ecospy") or []
    except importlib.metadata.PackageNotFoundError:
        raise HostError("the ecos command line comes with ecospy: pip install ecospy") from None
    for file in files:
        if file.name == "ecos" and file.parent.name == "binaries":
            return Path(file.locate()).resolve()
    raise HostError("the ecospy package has no binaries/ecos")


def run_ecos_cli(ssp: Path, stop: float, step: float, parameter_set: str, timeout: float = 300.0,
                 prepared: bool = True) -> Record:
    """`ecos simulate --path SSP --parameterSet NAME` (the SSP's Ecos variant) in a child process with
    `host_env()`; reads its CSV.

    Ecos stops when the next step would pass the stop time in float arithmetic (30 s at
    0.01 s takes 2999 steps): it is asked for n steps and half a step more. Without
    `prepared`, it runs with nothing of host_env() for Python (only Ecos's own libtbb on the
    library path), as a user would start it.
    """
    n = _steps(stop, step)
    check_parameter_bounds(ssp, parameter_set)  # KeyError if there is no set of that name
    env = native_env(prepared, host_env())
    with tempfile.TemporaryDirectory(prefix="heartlander-ecos-") as folder:
        executable = Path(folder) / "ecos"
        shutil.copy(ecos_executable(), executable)
        executable.chmod(0o755)
        variant = variant_copy(ssp, parameter_set, "ecos", Path(folder))
        command = [str(executable), "simulate", "--path", str(variant), "--stopTime", repr(n * step + step / 2),
                   "--stepSize", repr(float(step)), "--parameterSet", parameter_set, "--logLevel", "err"]
        try:
            done = subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise HostError(f"ecos simulate did not finish in {timeout:g} s") from None
        csv = Path(folder) / f"{variant.stem}.csv"  # Ecos names it after the file
        if done.returncode != 0 or not csv.exists():
            lines = (done.stderr.strip() or done.stdout.strip()).splitlines()
            detail = lines[-1] if lines else ("killed by a signal (segfault?)" if done.returncode < 0 or
                                              done.returncode > 128 else "no output")
            raise HostError(f"ecos simulate exited {done.returncode}: {detail}")
        record = _read_ecos_csv(csv, ssp, step)
    if len(record["time"]) != n + 1:
        raise HostError(f"ecos simulate wrote {len(record['time'])} rows, expected {n + 1}")
    return Record.from_columns(record)


def _read_ecos_csv(csv: Path, ssp: Path, step: float) -> dict[str, np.ndarray]:
    with csv.open() as lines:
        header = [h.strip() for h in lines.readline().split(",")]
    table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    column = {h.rsplit("[", 1)[0]: i for i, h in enumerate(header)}  # "plant::truth.E.x[REAL]"
    record = {"time": table[:, column["iterations"]] * step}
    for component, name, _ in outputs(ssp, enumerations=False):
        record[name] = table[:, column[f"{component}::{name}"]]
    return record
