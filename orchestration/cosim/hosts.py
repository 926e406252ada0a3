"""Run `HeartLander.ssp` in other co-simulation hosts and record the same variables.

Each runner takes the SSP, a stop time and step [s] and the name of one of its parameter
sets, and returns a Record (`orchestration.cosim.record`) of `time` and the outputs, as float
columns: every output of both FMUs, named as in the FMUs (`truth.E.x`, `E.x`, `step_command`, ...; no two outputs share
a name), one row per communication point the host reports, `time` being the point the
row's values belong to. A host that cannot load raises HostError with one line saying why.

| runner | host | rows | against the master (Jacobi too) |
| --- | --- | --- | --- |
| `run_fmpy_ssp` | fmpy `simulate_ssp` | h, 2h, ..., stop | the same doubles, with its connectors seeded at t0 (see there) |
| `run_libcosim` | libcosim (libcosimpy) | h, 2h, ..., stop | within ~1e-11: its times are integer nanoseconds |
| `run_ecospy` | Ecos, Python API | 0, h, ..., stop | the same doubles from t = h; at t = 0 the estimator's outputs come from its own input start values (Ecos passes no connection before initializing it) |
| `run_ecos_cli` | Ecos, command line `ecos` | 0, h, ..., stop | as ecospy, within its CSV's 6 decimals |
| `run_container` | HeartLanderClosedLoop.fmu (fmu-manipulation-toolbox) in fmpy | 0, h, ..., stop | the same doubles, on the outputs it exposes (the estimator's, the plant's truth.*) |
| `run_fmusim` | HeartLanderClosedLoop.fmu in fmusim (HEARTLANDER_FMUSIM) | 0, h, ..., stop | as the container, within its CSV's 16 digits |

The SSP hosts record the system's output connectors: fmpy every output, libcosim and Ecos
every output but the two Enumerations (`status`, `truth.gait_phase`), since libcosim 0.0.6 and
Ecos 0.7.2 ignore FMI 2.0 Enumeration variables ("FMI 2.0 Enumeration variable type not
supported", "No int property ... found!"). libcosim and Ecos run the SSP's variant for them
(`ssp.variant_copy`: the named parameter set bound on each component, and for libcosim no
Enumeration connector); fmpy and the container take the named set's values from its .ssv.

Our FMUs run Python inside the host process. In the Python hosts they find it there;
ecospy's library also needs libtbb.so.12, which `run_ecospy` loads from the `tbb` wheel (or
the system). FMUs that carry the binary shim (orchestration/cosim/shim) run in the native hosts as
they are; with pythonfmu's binary alone the command line needs `host_env()`: libpython
preloaded, the interpreter's home (PYTHONHOME), this environment's site-packages on PYTHONPATH,
the wheel's libtbb on the library path (a need of `ecos` itself); fmusim the same
(`native_env`). The container and fmusim record only the closed-loop FMU's outputs.
"""
from __future__ import annotations

import contextlib
import ctypes
import importlib.metadata
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from lxml import etree

from ..extras import install_command
from .fmpy_compat import seeded_connectors
from .libcosim_compat import last_error_message
from .record import Record
from .ssp import NS, SSD_NAME, host_variant, read_parameter_set, read_ssd, variant_copy


class HostError(RuntimeError):
    """A host that cannot load or run the SSP; the message says which and why, in one line."""


# --- what the SSP declares -------------------------------------------------------------------

def outputs(ssp: Path, enumerations: bool = True) -> list[tuple[str, str, str]]:
    """(component, connector, type) of every output connector in the SSD, in document order
    (without the Enumerations, which libcosim and Ecos do not read, unless `enumerations`)."""
    found = []
    for component in read_ssd(ssp).iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
            kind = etree.QName(connector[0]).localname
            if connector.get("kind") == "output" and (enumerations or kind != "Enumeration"):
                found.append((component.get("name"), connector.get("name"), kind))
    return found


def _steps(stop: float, step: float) -> int:
    if not (step > 0.0 and stop > 0.0):
        raise ValueError(f"stop time and step must be positive, got {stop} and {step}")
    return int(round(stop / step))


def _one_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


# --- the environment a native host needs ------------------------------------------------------

def libpython() -> Path:
    """This interpreter's shared libpython; HostError if it was built without one."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise HostError(f"{sys.executable} was built without a shared libpython (Py_ENABLE_SHARED=0): "
                        "a native host cannot run our FMUs with it")
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    for folder in (sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LIBPL")):
        if folder and name and (Path(folder) / name).exists():
            return Path(folder) / name
    raise HostError(f"the shared libpython {name} of {sys.executable} is not in {sysconfig.get_config_var('LIBDIR')}")


def site_packages() -> list[Path]:
    """This environment's site-packages folders (where numpy and the hosts' packages are)."""
    paths = {sysconfig.get_paths()[key] for key in ("purelib", "platlib")}
    return sorted(Path(p) for p in paths if Path(p).is_dir())


def libtbb_dir() -> Path | None:
    """The folder of libtbb.so.12 from the PyPI `tbb` wheel, if installed (None: rely on the system's)."""
    try:
        files = importlib.metadata.files("tbb") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in files:
        if file.name == "libtbb.so.12":
            return Path(file.locate()).resolve().parent
    return None


def host_env() -> dict[str, str]:
    """LD_PRELOAD, PYTHONHOME, PYTHONPATH and (with the tbb wheel) LD_LIBRARY_PATH for a native host.

    PYTHONHOME is the interpreter's base prefix, never a venv (there the embedded interpreter
    would not find its standard library), so that another python3 first on PATH is not taken.
    """
    env = {"LD_PRELOAD": str(libpython()), "PYTHONHOME": sys.base_prefix,
           "PYTHONPATH": os.pathsep.join(map(str, site_packages()))}
    tbb = libtbb_dir()
    if tbb is not None:
        env["LD_LIBRARY_PATH"] = str(tbb)
    return env


def _load_libtbb() -> None:
    """Make libtbb.so.12 loadable for ecospy's library (the tbb wheel's, else the system's)."""
    tbb = libtbb_dir()
    try:
        ctypes.CDLL(str(tbb / "libtbb.so.12") if tbb else "libtbb.so.12", mode=ctypes.RTLD_GLOBAL)
    except OSError as error:
        raise HostError(f"libtbb.so.12 not found (pip install tbb, or apt-get install libtbb12): {error}") from None


# --- fmpy simulate_ssp --------------------------------------------------------------------------

def run_fmpy_ssp(ssp: Path, stop: float, step: float, parameter_set: str, seed_connectors: bool = True) -> Record:
    """fmpy's simulate_ssp with the named parameter set (it applies none by itself).

    simulate_ssp starts every connector at 0.0, so the estimator's first step would get a zero
    quaternion, which it refuses (fmi2Discard, as for any bad input). With seed_connectors,
    each FMU's outputs at t0 are read right after its initialization and passed along the
    connections, and an FMU initialized later gets those inputs before its initialization:
    the master's start (plant first, the estimator from the plant's outputs at t0).
    """
    _steps(stop, step)
    try:
        from fmpy.ssp import simulation
        from fmpy.ssp.ssd import Parameter, ParameterSet
    except ImportError as error:
        raise HostError(f"fmpy simulate_ssp cannot load: {_one_line(error)}") from None
    chosen = read_parameter_set(ssp, parameter_set)
    # Values typed already: simulate_ssp sets a Boolean as `value != 0.0`, which "false" would pass.
    parameters = ParameterSet(name=parameter_set, parameters=[
        Parameter(name=f"{component}.{name}", type=kind, value=value)
        for component, values in chosen.items() for name, (kind, value) in values.items()])
    try:
        with seeded_connectors(simulation) if seed_connectors else contextlib.nullcontext():
            rows = simulation.simulate_ssp(str(ssp), stop_time=stop, step_size=step, parameter_set=parameters)
    except Exception as error:  # noqa: BLE001 - a host's failure of any kind becomes one line
        raise HostError(f"fmpy simulate_ssp failed: {_one_line(error)}") from None
    record = {"time": rows["time"] + step}  # a row holds the outputs after the step from its time
    for component, name, _ in outputs(ssp):
        record[name] = rows[f"{component}.{name}"].astype(float)
    return Record.from_columns(record)


# --- the closed loop as one FMU (fmu-manipulation-toolbox) ------------------------------------

def run_container(ssp: Path, stop: float, step: float, parameter_set: str) -> Record:
    """HeartLanderClosedLoop.fmu built from the SSP (orchestration.cosim.container), run through fmpy's
    FMI 2.0 API with the named set's values on its `<component>.<name>` parameters.

    It records the container's outputs (the estimator's and the plant's truth.*) at
    0, h, ..., stop, where the master records every output.
    """
    n = _steps(stop, step)
    chosen = read_parameter_set(ssp, parameter_set)
    from .container import ContainerError, build_container, exposed_outputs
    from .fmi import Component, FmuError
    with tempfile.TemporaryDirectory(prefix="heartlander-container-") as folder:
        try:
            path = build_container(ssp, Path(folder), step)
        except ContainerError as error:
            raise HostError(str(error)) from None
        start = {f"{component}.{name}": value for component, values in chosen.items()
                 for name, (_, value) in values.items()}
        names = [name for _, name, _ in exposed_outputs(ssp)]
        data = {name: np.empty(n + 1) for name in names}
        try:
            component = Component(path, "closed_loop", start)
            try:
                component.exit_initialization()
                groups = component.signals(names)
                for k in range(n + 1):
                    if k:
                        component.do_step((k - 1) * step, step)
                    for group in groups:
                        for name, value in zip(group.names, component.get(group)):
                            data[name][k] = value
            finally:
                component.close()
        except FmuError as error:
            raise HostError(f"the container failed: {_one_line(error)}") from None
    return Record.from_columns({"time": np.arange(n + 1) * step, **data})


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


def native_env(prepared: bool = True) -> dict[str, str]:
    """The environment of a native host: this one plus host_env() and PYTHONHOME (the base
    interpreter's prefix: a venv's would hide the standard library), or, unprepared, this one
    without any of them."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME")}
    if prepared:
        needed = host_env()
        env.update(needed, PYTHONHOME=sys.base_prefix)
        for name in ("PYTHONPATH", "LD_LIBRARY_PATH"):
            if name in needed and os.environ.get(name):
                env[name] = needed[name] + os.pathsep + os.environ[name]
    return env


def run_fmusim(ssp: Path, stop: float, step: float, parameter_set: str, prepared: bool = True,
               timeout: float = 300.0) -> Record:
    """fmusim on HeartLanderClosedLoop.fmu built from the SSP (one FMU: fmusim hosts no system),
    the named set as `--start-value <component>.<name> <value>`; reads its CSV (rows 0, h, ..., stop).

    With `prepared` it runs with native_env() (what `heartlander host-env` exports and
    PYTHONHOME); without, as a user starts it.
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
            done = subprocess.run(command, cwd=folder, env=native_env(prepared), capture_output=True, text=True,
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


# --- libcosim -----------------------------------------------------------------------------------

def run_libcosim(ssp: Path, stop: float, step: float, parameter_set: str) -> Record:
    """libcosim through libcosimpy: `from_ssp_file` on the unpacked SSP, its SSD made into the
    variant libcosim reads (`ssp.host_variant`: no Enumeration connectors, the named set as
    inline bindings on the components)."""
    n = _steps(stop, step)
    read_parameter_set(ssp, parameter_set)  # KeyError if there is none of that name
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except (ImportError, OSError) as error:
        raise HostError(f"libcosim cannot load ({install_command('hosts')}): {_one_line(error)}") from None
    log_output_level(CosimLogLevel.ERROR)
    declared = outputs(ssp, enumerations=False)
    with tempfile.TemporaryDirectory(prefix="heartlander-libcosim-") as folder:
        with zipfile.ZipFile(ssp) as archive:
            archive.extractall(folder)
        host_variant(Path(folder) / SSD_NAME, parameter_set, "libcosim")
        try:
            execution = CosimExecution.from_ssp_file(folder, step_size=int(round(step * 1e9)))
        except AssertionError:
            raise HostError(f"libcosim cannot load {ssp}: {last_error_message()}") from None
        try:
            observer = CosimObserver.create_last_value()
            execution.add_observer(observer)
            reads = []  # (slave index, getter, references, names)
            for component in dict.fromkeys(c for c, _, _ in declared):
                index = execution.slave_index_from_instance_name(component)
                references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
                for kind, getter in (("Real", observer.last_real_values), ("Integer", observer.last_integer_values),
                                     ("Boolean", observer.last_boolean_values)):
                    names = [name for c, name, k in declared if c == component and k == kind]
                    if names:
                        reads.append((index, getter, [references[name] for name in names], names))
            data = {name: np.empty(n) for _, name, _ in declared}
            for k in range(n):
                if not execution.step(1):
                    raise HostError(f"libcosim step {k + 1} failed: {last_error_message()}")
                for index, getter, references, names in reads:
                    for name, value in zip(names, getter(index, references)):
                        data[name][k] = value
        finally:
            del execution
    return Record.from_columns({"time": np.arange(1, n + 1) * step, **data})


# --- Ecos: Python API ---------------------------------------------------------------------------

def run_ecospy(ssp: Path, stop: float, step: float, parameter_set: str) -> Record:
    """Ecos through ecospy's EcosSimulation on the SSP's Ecos variant, initialized with the named set."""
    n = _steps(stop, step)
    read_parameter_set(ssp, parameter_set)  # KeyError if there is none of that name
    _load_libtbb()
    try:
        from ecospy import EcosLib, EcosSimulation
    except (ImportError, OSError) as error:
        raise HostError(f"ecospy cannot load ({install_command('hosts')}): {_one_line(error)}") from None
    EcosLib.set_log_level("err")
    declared = outputs(ssp, enumerations=False)
    folder = tempfile.TemporaryDirectory(prefix="heartlander-ecospy-")
    try:
        sim = EcosSimulation(step_size=step, ssp_path=str(variant_copy(ssp, parameter_set, "ecos", Path(folder.name))))
    except Exception as error:  # noqa: BLE001 - as above
        folder.cleanup()
        raise HostError(f"Ecos cannot load {ssp}: {_one_line(error)}") from None
    try:
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
        reads = [(name, getters[kind], f"{component}::{name}") for component, name, kind in declared]
        data = {name: np.empty(n + 1) for _, name, _ in declared}
        if not sim.init(0, parameter_set):
            raise HostError(f"Ecos could not initialize with parameter set '{parameter_set}': {EcosLib.get_last_error()}")
        for k in range(n + 1):
            if k:
                sim.step(1)
            for name, get, identifier in reads:
                data[name][k] = get(identifier)
        sim.terminate()
    except HostError:
        raise
    except Exception as error:  # noqa: BLE001 - as above
        raise HostError(f"Ecos failed: {_one_line(error)}") from None
    finally:
        sim.free()
        folder.cleanup()
    return Record.from_columns({"time": np.arange(n + 1) * step, **data})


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
    read_parameter_set(ssp, parameter_set)  # KeyError if there is none of that name
    needed = host_env()
    if not prepared:
        needed = {k: v for k, v in needed.items() if k == "LD_LIBRARY_PATH"}
    env = {**os.environ, **needed}
    if not prepared:
        env.pop("LD_PRELOAD", None)
        env.pop("PYTHONHOME", None)
    for name in ("PYTHONPATH", "LD_LIBRARY_PATH"):
        if name in needed and os.environ.get(name):
            env[name] = needed[name] + os.pathsep + os.environ[name]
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


HOSTS = {"fmpy_ssp": run_fmpy_ssp, "libcosim": run_libcosim, "ecospy": run_ecospy, "ecos_cli": run_ecos_cli,
         "container": run_container, "fmusim": run_fmusim}
# Hosts that are not installed from PyPI: skipped with their reason even where every other host is required.
NOT_FROM_PYPI = {"fmusim"}

__all__ = ["HOSTS", "HostError", "NOT_FROM_PYPI", "host_env", "libpython", "native_env", "outputs", "run_container",
           "run_ecos_cli", "run_ecospy", "run_fmpy_ssp", "run_fmusim", "run_libcosim", "site_packages"]
