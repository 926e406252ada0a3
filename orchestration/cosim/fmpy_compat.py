"""Every use of fmpy beyond its documented API, in one place, each saying why.

fmpy 0.3.32 is pinned (pyproject.toml); a new fmpy version is checked here first:
`tests/test_master.py` (the master's bit-identity and status handling) and
`tests/test_hosts.py` (`run_fmpy_ssp` against the master) exercise every function below.
"""
from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Callable, Iterator
from types import ModuleType

from fmpy.fmi2 import FMU2Slave


def status_functions(fmu: FMU2Slave) -> dict[str, Callable[..., int]]:
    """The FMU's FMI functions by name, each returning the FMI status as an int.

    fmpy's public methods (`FMU2Slave.doStep`, `getReal`, ...) raise a bare Exception on a
    status worse than fmi2Warning and keep neither the status nor the FMU's log with it; the
    master needs both (fmi2Discard is not fmi2Fatal, and the error names the FMU's messages).
    fmpy keeps the same ctypes functions, with their argtypes and before its status check, in
    the private `_functions` dict, filled at instantiation.
    """
    return fmu._functions


def raw_function(fmu: FMU2Slave, name: str, keep_gil: bool = False) -> ctypes._CFuncPtr:
    """A fresh ctypes pointer to the FMU's function `name`: no argtypes, an int status.

    fmpy's own pointers carry argtypes, whose conversions cost more than the call itself on
    the master's per-step path; `fmu.dll` is the CDLL fmpy loaded (`_name`, `_handle`). A CDLL
    function releases the GIL for the call. `keep_gil`: a PyDLL over the same handle keeps it,
    for a Python FMU (pythonfmu's binary), which takes it back at once in the same thread and
    holds it for the whole call anyway: both switches are spared. Not for other FMUs: one that
    calls back (the logger) from a thread of its own would wait for the GIL for ever, and a
    long native doStep would stall the process's other Python threads.
    """
    library = ctypes.PyDLL(fmu.dll._name, handle=fmu.dll._handle) if keep_gil else fmu.dll
    raw = library[name]
    raw.restype = ctypes.c_int
    return raw


@contextlib.contextmanager
def seeded_connectors(simulation: ModuleType) -> Iterator[None]:
    """Within: `simulation.simulate_ssp` passes each FMU's outputs at t0 to the inputs they
    connect to (hosts.run_fmpy_ssp says why).

    fmpy 0.3.32's simulate_ssp has no hook for this. It calls its module's own
    `instantiate_fmu` (instantiate and initialize one component) and `set_parameters`
    (before initialization), which are wrapped while it runs and put back whatever happens;
    `get_value` and `set_value` are the same module's undocumented accessors by connector
    name. `simulation` is the module `fmpy.ssp.simulation`, passed in so that a caller that
    cannot import it reports that first.
    """
    instantiate_fmu, set_parameters = simulation.instantiate_fmu, simulation.set_parameters
    seeded: set[int] = set()  # ids of input connectors holding a source's value at t0

    def set_parameters_and_inputs(component, parameter_set):  # runs before the FMU's initialization
        set_parameters(component, parameter_set)
        for connector in component.connectors:
            if connector.kind == "input" and id(connector) in seeded:
                simulation.set_value(component, connector.name, connector.value)

    def instantiate_and_publish(component, *args, **kwargs):
        instantiate_fmu(component, *args, **kwargs)
        system = component.parent
        values = {c.name: simulation.get_value(component, c.name) for c in component.connectors if c.kind == "output"}
        for connection in system.connections:
            if connection.startElement == component.name and connection.startConnector in values:
                target = next(e for e in system.elements if e.name == connection.endElement)
                connector = next(c for c in target.connectors if c.name == connection.endConnector)
                connector.value = values[connection.startConnector]
                seeded.add(id(connector))

    simulation.instantiate_fmu, simulation.set_parameters = instantiate_and_publish, set_parameters_and_inputs
    try:
        yield
    finally:
        simulation.instantiate_fmu, simulation.set_parameters = instantiate_fmu, set_parameters
