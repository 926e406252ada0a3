"""One case of calls on an unzipped HeartLanderClosedLoop.fmu, through ctypes, as a child process:

    python container_calls.py UNZIPPED_FOLDER GUID CASE

It prints one JSON object: every call's status (`calls`, in order, [label, status]) and every
logged message (`log`, [status, message]); `done` is true when the case ran to its end. A crash or
a hang of the FMU shows as the child's exit code or timeout (tests/test_container_guard.py).
"""
from __future__ import annotations

import ctypes
import json
import math
import sys
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

folder, guid, case = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
identifier = read_model_description(str(folder)).coSimulation.modelIdentifier
library = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{identifier}.so"))
log: list[tuple[int, str]] = []
calls: list[tuple[str, int]] = []


@fmi2CallbackLoggerTYPE
def logger(environment, name, status, category, message):
    log.append((status, message.decode().replace("%%", "%")))


callbacks = fmi2CallbackFunctions(logger=logger)  # no allocateMemory/freeMemory: the FMU declares it needs none
HOST_CALLBACKS = byref(callbacks)
library.fmi2Instantiate.restype = c_void_p
library.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(fmi2CallbackFunctions), c_int, c_int]
library.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
library.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
library.fmi2FreeInstance.restype = None
library.fmi2FreeInstance.argtypes = [c_void_p]
for name in ("fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger", "fmi2GetBoolean", "fmi2SetBoolean"):
    getattr(library, name).argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
for name in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset"):
    getattr(library, name).argtypes = [c_void_p]
library.fmi2SetDebugLogging.argtypes = [c_void_p, c_int, c_size_t, c_void_p]
library.fmi2GetFMUstate.argtypes = [c_void_p, c_void_p]


def call(label: str, function: str, *args) -> int:
    status = getattr(library, function)(*args)
    calls.append((label, status))
    return status


def instantiate(name=b"closed_loop", guid_=None, resources=None, functions=HOST_CALLBACKS, kind=1):
    resources = resources if resources is not None else (folder / "resources").as_uri().encode()
    return library.fmi2Instantiate(name, kind, guid_ if guid_ is not None else guid.encode(), resources,
                                   functions, 0, 0)


def started(start: float = 0.0):
    c = instantiate()
    call("setup", "fmi2SetupExperiment", c, 0, 0.0, start, 0, 0.0)
    call("enter", "fmi2EnterInitializationMode", c)
    call("exit", "fmi2ExitInitializationMode", c)
    return c


def reals(*values):
    return (c_double * len(values))(*values)


def refs(*vrs):
    return (c_uint * len(vrs))(*vrs)


def step(c, t: float, h: float, label: str = "step") -> int:
    return call(label, "fmi2DoStep", c, t, h, 1)


def run_good(c, steps: int = 3, start: float = 0.0) -> None:
    for k in range(steps):
        step(c, start + k * 0.01, 0.01, "good_step")


def case_good():
    c = started()
    run_good(c, 5)
    value = reals(0.0)
    call("get", "fmi2GetReal", c, refs(int(sys.argv[4])), 1, value)
    print_extra["value"] = value[0]
    call("terminate", "fmi2Terminate", c)
    library.fmi2FreeInstance(c)


def case_value_references():
    c = started()
    last_real, last_integer, last_boolean, undeclared_integer = (int(v) for v in sys.argv[4:8])
    buffer = reals(0.0)
    ints = (c_int * 1)(0)
    for label, function, vr, values in [
            ("get_real_past_last", "fmi2GetReal", last_real + 1, buffer),
            ("set_real_past_last", "fmi2SetReal", last_real + 1, buffer),
            ("get_real_huge", "fmi2GetReal", 2**32 - 1, buffer),
            ("get_integer_past_last", "fmi2GetInteger", last_integer + 1, ints),
            ("set_integer_undeclared", "fmi2SetInteger", undeclared_integer, ints),
            ("get_boolean_past_last", "fmi2GetBoolean", last_boolean + 1, ints),
            ("set_boolean_past_last", "fmi2SetBoolean", last_boolean + 1, ints),
            ("get_real_as_integer", "fmi2GetInteger", 1, ints)]:
        call(label, function, c, refs(vr), 1, values)
    call("get_last_real", "fmi2GetReal", c, refs(last_real), 1, buffer)
    run_good(c)
    library.fmi2FreeInstance(c)


def case_sets():
    c = instantiate()
    output, fixed = (int(v) for v in sys.argv[4:6])
    call("set_output", "fmi2SetReal", c, refs(output), 1, reals(1.0))
    call("set_fixed_before", "fmi2SetReal", c, refs(fixed), 1, reals(5.0))
    call("setup", "fmi2SetupExperiment", c, 0, 0.0, 0.0, 0, 0.0)
    call("enter", "fmi2EnterInitializationMode", c)
    call("exit", "fmi2ExitInitializationMode", c)
    call("set_fixed_after", "fmi2SetReal", c, refs(fixed), 1, reals(7.0))
    value = reals(0.0)
    call("get_fixed", "fmi2GetReal", c, refs(fixed), 1, value)
    print_extra["fixed"] = value[0]
    run_good(c)
    library.fmi2FreeInstance(c)


def case_step_sizes():
    c = started()
    for h in (math.nan, math.inf, -math.inf, 0.0, -0.01, 1e300):
        step(c, 0.0, h, f"h={h!r}")
    for t in (math.nan, math.inf, 0.02):
        step(c, t, 0.01, f"t={t!r}")
    run_good(c)
    library.fmi2FreeInstance(c)


def case_start_times():
    c = instantiate()
    for label, start, stop_defined, stop in [("nan", math.nan, 0, 0.0), ("inf", math.inf, 0, 0.0),
                                             ("1e300", 1e300, 0, 0.0), ("stop_nan", 0.0, 1, math.nan),
                                             ("stop_before_start", 1.0, 1, 0.5)]:
        call(f"setup_{label}", "fmi2SetupExperiment", c, 0, 0.0, start, stop_defined, stop)
    call("setup", "fmi2SetupExperiment", c, 0, 0.0, 0.0, 1, 1.0)
    call("enter", "fmi2EnterInitializationMode", c)
    call("exit", "fmi2ExitInitializationMode", c)
    run_good(c)
    library.fmi2FreeInstance(c)


def case_free_twice():
    c = started()
    run_good(c, 1)
    library.fmi2FreeInstance(c)
    step(c, 0.01, 0.01, "step_after_free")
    call("get_after_free", "fmi2GetReal", c, refs(0), 1, reals(0.0))
    library.fmi2FreeInstance(c)
    # as fmpy does: the library unloaded after the first free, then freed again
    handle = library._handle
    ctypes.CDLL(None).dlclose(ctypes.c_void_p(handle))
    library.fmi2FreeInstance(c)


def case_phases():
    c = instantiate()
    step(c, 0.0, 0.01, "step_before_initialization")
    call("exit_before_enter", "fmi2ExitInitializationMode", c)
    call("setup", "fmi2SetupExperiment", c, 0, 0.0, 0.0, 0, 0.0)
    call("enter", "fmi2EnterInitializationMode", c)
    call("setup_in_initialization", "fmi2SetupExperiment", c, 0, 0.0, 0.0, 0, 0.0)
    call("exit", "fmi2ExitInitializationMode", c)
    call("exit_again", "fmi2ExitInitializationMode", c)
    call("enter_after_exit", "fmi2EnterInitializationMode", c)
    run_good(c)
    call("terminate", "fmi2Terminate", c)
    step(c, 0.03, 0.01, "step_after_terminate")
    call("set_after_terminate", "fmi2SetReal", c, refs(int(sys.argv[4])), 1, reals(1.0))
    call("state_call", "fmi2GetFMUstate", c, byref(c_void_p()))
    library.fmi2FreeInstance(c)


def case_reset():
    c = started()
    run_good(c, 3)
    call("reset", "fmi2Reset", c)
    step(c, 0.03, 0.01, "step_after_reset")
    call("setup", "fmi2SetupExperiment", c, 0, 0.0, 0.0, 0, 0.0)
    call("enter", "fmi2EnterInitializationMode", c)
    call("exit", "fmi2ExitInitializationMode", c)
    run_good(c, 3)
    library.fmi2FreeInstance(c)


def case_nulls():
    resources = (folder / "resources").as_uri().encode()
    print_extra["instances"] = {
        "name_null": instantiate(name=None) is not None, "name_empty": instantiate(name=b"") is not None,
        "guid_null": library.fmi2Instantiate(b"c", 1, None, resources, byref(callbacks), 0, 0) is not None,
        "guid_wrong": instantiate(guid_=b"{00000000}") is not None,
        "resources_null": library.fmi2Instantiate(b"c", 1, guid.encode(), None, byref(callbacks), 0, 0) is not None,
        "callbacks_null": instantiate(functions=None) is not None,
        "model_exchange": instantiate(kind=0) is not None}
    c = started()
    call("get_null_refs", "fmi2GetReal", c, None, 1, reals(0.0))
    call("get_null_values", "fmi2GetReal", c, refs(0), 1, None)
    call("set_null_values", "fmi2SetReal", c, refs(0), 1, None)
    call("debug_null_categories", "fmi2SetDebugLogging", c, 1, 5, None)
    call("step_null_instance", "fmi2DoStep", None, 0.0, 0.01, 1)
    call("get_null_instance", "fmi2GetReal", None, refs(0), 1, reals(0.0))
    library.fmi2FreeInstance(None)
    run_good(c)
    library.fmi2FreeInstance(c)


print_extra: dict = {}
globals()[f"case_{case}"]()
print(json.dumps({"calls": calls, "log": log, "done": True, **print_extra}))
