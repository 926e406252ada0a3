"""Put the C guard (container_guard.c) in front of the container's binary in HeartLanderClosedLoop.fmu.

`guard_header(description, step_size)` writes guard_model.h from the container's model
description: its guid and identifier, every declared value reference of each type (sorted, with
whether it may be set and whether it is fixed), and the bounds of a step and of the start time.
`compile_guard` compiles the guard with it, the kit's life-cycle header
(fmu_common.life_cycle.c_header), its model-free logging (fmu_common/shim/fmi2_log.h) and
checks (fmu_common/shim/call_checks.h), in the way fmu_common.shim compiles the FMUs' shim. In the FMU:

    binaries/linux64/<id>.so             the guard
    binaries/linux64/<id>.container.so   fmu-manipulation-toolbox's container binary, loaded by it
"""
from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from xml.etree import ElementTree

from fmu_common.life_cycle import MAX_START_TIME, c_header
from fmu_common.shim import HEADERS, ShimError

from ..limits import MAX_POINTS

SOURCE = Path(__file__).resolve().with_name("container_guard.c")
SHIM_FOLDER = HEADERS.parent  # fmu_common/shim: fmi2_log.h, call_checks.h
TABLES = {"Real": "GUARD_REALS", "Integer": "GUARD_INTEGERS", "Enumeration": "GUARD_INTEGERS",
          "Boolean": "GUARD_BOOLEANS", "String": "GUARD_STRINGS"}


def inner_library(identifier: str) -> str:
    """The name the container's own binary takes beside the guard."""
    return f"{identifier}.container.so"


def max_step(step_size: float) -> float:
    """The longest communication step taken: MAX_POINTS internal steps of the container."""
    return MAX_POINTS * step_size


def _flags(variable: ElementTree.Element) -> str:
    settable = variable.get("causality") in ("parameter", "input")
    fixed = variable.get("variability") in ("fixed", "constant")
    return " | ".join([*(["SETTABLE"] if settable else []), *(["FIXED"] if fixed else [])]) or "0u"


def guard_header(description: bytes, step_size: float) -> tuple[str, str]:
    """(model identifier, guard_model.h) from the container's model description."""
    root = ElementTree.fromstring(description)
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise ShimError("the container's model description has no CoSimulation element")
    identifier = cosim.get("modelIdentifier")
    rows: dict[str, list[tuple[int, str, str]]] = {table: [] for table in dict.fromkeys(TABLES.values())}
    for variable in root.iterfind("ModelVariables/ScalarVariable"):
        table = TABLES[next(iter(variable)).tag]
        rows[table].append((int(variable.get("valueReference")), _flags(variable), variable.get("name")))
    longest = max_step(step_size)
    lines = ["/* Written by orchestration/cosim/container_guard.py from the container's model description. */",
             f"#define GUARD_MODEL_IDENTIFIER {json.dumps(identifier)}",
             f"#define GUARD_GUID {json.dumps(root.get('guid'))}",
             f"#define GUARD_INNER_LIBRARY {json.dumps(inner_library(identifier))}",
             f"#define GUARD_MAX_STEP {longest!r}", f'#define GUARD_MAX_STEP_TEXT "{longest:g}"',
             f"#define GUARD_MAX_START_TIME {MAX_START_TIME!r}",
             f'#define GUARD_MAX_START_TIME_TEXT "{MAX_START_TIME:g}"']
    for table, variables in rows.items():
        entries = [f"    {{{vr}u, {flags}, {json.dumps(name)}}}," for vr, flags, name in sorted(variables)]
        lines += [f"#define {table}_COUNT ((size_t){len(variables)})",
                  f"static const guard_variable {table}[] = {{", *(entries or ['    {0u, 0u, ""},']), "};"]
    return identifier, "\n".join(lines) + "\n"


def compile_guard(header: str, out: Path, cc: str) -> None:
    with tempfile.TemporaryDirectory(prefix="heartlander-guard-") as folder:
        (Path(folder) / "guard_model.h").write_text(header)
        (Path(folder) / "shim_life_cycle.h").write_text(c_header())
        command = [cc, "-std=gnu11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall",
                   "-Wl,-Bsymbolic", f"-I{folder}", f"-I{HEADERS}", f"-I{SHIM_FOLDER}", str(SOURCE),
                   "-o", str(out), "-ldl", "-lpthread", "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
            raise ShimError(f"compiling the container's guard failed: {lines[0]}")


__all__ = ["compile_guard", "guard_header", "inner_library", "max_step"]
