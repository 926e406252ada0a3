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
the system). FMUs that carry the binary shim (fmu_common/shim) run in the native hosts as they are; with
pythonfmu's binary alone the native hosts (`orchestration.cosim.native_hosts`) need
`fmu_common.host_env.host_env()`: libpython preloaded, the interpreter's home (PYTHONHOME), this
environment's site-packages on PYTHONPATH, the wheel's libtbb on the library path (a need of
`ecos` itself). The container and fmusim record only the closed-loop FMU's outputs.
"""
from __future__ import annotations

import contextlib
import ctypes
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from fmu_common.host_env import libtbb_dir

from ..extras import install_command
from .fmpy_compat import seeded_connectors
from .host_common import HostError, _one_line, _steps, check_parameter_bounds, outputs
from .libcosim_compat import last_error_message
from .native_hosts import run_ecos_cli, run_fmusim
from .record import Record
from .ssp import SSD_NAME, host_variant, read_parameter_set, variant_copy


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


# --- libcosim -----------------------------------------------------------------------------------

def run_libcosim(ssp: Path, stop: float, step: float, parameter_set: str) -> Record:
    """libcosim through libcosimpy: `from_ssp_file` on the unpacked SSP, its SSD made into the
    variant libcosim reads (`ssp.host_variant`: no Enumeration connectors, the named set as
    inline bindings on the components)."""
    n = _steps(stop, step)
    check_parameter_bounds(ssp, parameter_set)  # KeyError if there is no set of that name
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
    check_parameter_bounds(ssp, parameter_set)  # KeyError if there is no set of that name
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


HOSTS = {"fmpy_ssp": run_fmpy_ssp, "libcosim": run_libcosim, "ecospy": run_ecospy, "ecos_cli": run_ecos_cli,
         "container": run_container, "fmusim": run_fmusim}
# Hosts that are not installed from PyPI: skipped with their reason even where every other host is required.
NOT_FROM_PYPI = {"fmusim"}

__all__ = ["HOSTS", "HostError", "NOT_FROM_PYPI", "outputs", "run_container",
           "run_ecos_cli", "run_ecospy", "run_fmpy_ssp", "run_fmusim", "run_libcosim"]
