"""What the FMI 3.0 shim (fmi3_shim.c) is compiled with, from an FMU's model description and the
FMI 3.0 headers in fmi3/.

The shim writes by hand the calls it checks more closely (instantiation, the life cycle, the FMU
state, doStep); every other FMI 3.0 call is a forwarder written here from its typedef in
fmi3FunctionTypes.h: a getter or setter checks the phase, its value arguments and (a setter,
after initialization) the fixed parameters; the others check the phase.
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from xml.etree import ElementTree

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fmi3_shim.c"
HEADERS = HERE / "fmi3"
BINARIES = "binaries/x86_64-linux"
WRITTEN_BY_HAND = {"GetVersion", "SetDebugLogging", "InstantiateModelExchange", "InstantiateCoSimulation",
                   "InstantiateScheduledExecution", "FreeInstance", "EnterInitializationMode",
                   "ExitInitializationMode", "Terminate", "Reset", "GetFMUState", "SetFMUState", "FreeFMUState",
                   "SerializedFMUStateSize", "SerializeFMUState", "DeserializeFMUState", "DoStep"}
NOT_TAKEN = {"GetVersion", "InstantiateModelExchange", "InstantiateScheduledExecution"}  # the shim's own
VALUE_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
               "Boolean", "String", "Binary")
_TYPEDEF = re.compile(r"typedef\s+([\w\s*]+?)\s*fmi3(\w+)TYPE\s*\(([^)]*)\)\s*;")


def functions() -> list[tuple[str, str, list[str]]]:
    """(return type, name without fmi3, parameter declarations) of every FMI 3.0 call."""
    text = re.sub(r"/\*.*?\*/", "", (HEADERS / "fmi3FunctionTypes.h").read_text(), flags=re.S)
    return [(ret.strip(), name, [" ".join(p.split()) for p in params.split(",")])
            for ret, name, params in _TYPEDEF.findall(text)]


def _parameter_name(declaration: str) -> str:
    return re.findall(r"(\w+)\s*(?:\[\s*\])?$", declaration)[0]


def _check(name: str) -> str:
    kind, value_type = name[:3], name[3:]
    if kind in ("Get", "Set") and value_type in VALUE_TYPES:
        arguments = 'valueReferences, nValueReferences, values, nValues, "fmi3' + name + '"'
        return f"check_get(s, {arguments})" if kind == "Get" else f'check_set(s, "{value_type}", {arguments})'
    return f'check_phase(s, ALLOWED_Other, "fmi3{name}")'


def forward_headers() -> tuple[str, str]:
    """(shim_forward3.h: INNER_FUNCTIONS, shim_forward3_calls.h: the forwarders)."""
    every = functions()
    taken = " ".join(f"X({name})" for _, name, _ in every if name not in NOT_TAKEN)
    calls = ["/* Written by fmu_common/shim/fmi3.py from fmi3FunctionTypes.h. */"]
    for ret, name, params in every:
        if name in WRITTEN_BY_HAND:
            continue
        if ret != "fmi3Status" or not params[0].endswith("instance"):
            raise ValueError(f"fmi3{name}: not a call on an instance returning fmi3Status")
        arguments = ", ".join(["s->inner", *map(_parameter_name, params[1:])])
        calls.append(f"fmi3Status fmi3{name}({', '.join(params)}) {{\n"
                     f"    FORWARD_BODY({name}, {_check(name)}, ({arguments}))\n}}\n")
    inner = ("/* Written by fmu_common/shim/fmi3.py from fmi3FunctionTypes.h. */\n"
             f"#define INNER_FUNCTIONS(X) {taken}\n")
    return inner, "\n".join(calls)


def model_header(description: bytes, life_cycle: str = "fmu_common.life_cycle") -> tuple[str, str]:
    """(model identifier, C header) for the FMI 3.0 shim from a model description; `life_cycle`
    is the module the FMU's slave has fmu_common.life_cycle as."""
    root = ElementTree.fromstring(description)
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise ValueError("the model description has no CoSimulation element")
    identifier = cosim.get("modelIdentifier")
    fixed = [("Int64" if v.tag == "Enumeration" else v.tag, int(v.get("valueReference")), v.get("name"))
             for v in root.find("ModelVariables") if v.get("variability") in ("fixed", "constant")]
    rows = [f"    {{{json.dumps(t)}, {vr}u, {json.dumps(name)}}}," for t, vr, name in fixed] or ['    {"", 0u, ""},']
    header = "\n".join([
        "/* Written by fmu_common/shim from the FMU's model description. */",
        f"#define SHIM_MODEL_IDENTIFIER {json.dumps(identifier)}",
        f"#define SHIM_GUID {json.dumps(root.get('instantiationToken'))}",
        f"#define SHIM_INNER_LIBRARY {json.dumps(identifier + '.pythonfmu.so')}",
        f"#define SHIM_LIFE_CYCLE_MODULE {json.dumps(life_cycle)}",
        f"#define SHIM_FIXED_COUNT ((size_t){len(fixed)})",
        "static const shim_variable SHIM_FIXED[] = {", *rows, "};", ""])
    return identifier, header
