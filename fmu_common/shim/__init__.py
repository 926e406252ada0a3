"""Put the C shim (fmi2_shim.c, or fmi3_shim.c for FMI 3.0; each with python_loader.c,
resource_uri.c and slave_state.c) in front of pythonfmu's (or pythonfmu3's) binary in a built FMU.

`install_shim(fmu)` compiles the shim with the FMU's guid, model identifier and fixed
variables (from its model description), and rewrites the zip:

    binaries/linux64/<id>.so             the shim (FMI 3.0: binaries/x86_64-linux/)
    binaries/linux64/<id>.pythonfmu.so   pythonfmu's (pythonfmu3's) binary, loaded by the shim
    resources/python-env.txt             the interpreter and packages this FMU was built with

Everything else, the model description and its guid included, is copied unchanged. Without a
C compiler (or with HEARTLANDER_NO_SHIM=1) the FMU keeps pythonfmu's binary alone, and a
native host needs `heartlander host-env`.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import struct
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from ..host_env import python_env
from ..life_cycle import c_header
from ..namespace import carried_module
from ..parameters import range_text
from . import fmi3

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fmi2_shim.c"
LOADER = HERE / "python_loader.c"
COMMON = (LOADER, HERE / "resource_uri.c", HERE / "slave_state.c")  # compiled into every shim
HEADERS = HERE / "fmi2"
ENV_FILE = "resources/python-env.txt"
_TYPE_LETTERS = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S"}  # an Enumeration is an Integer


class ShimError(RuntimeError):
    """The shim could not be compiled or installed; the message says why, in one line."""


def compiler() -> str | None:
    """The C compiler to use: $CC, else cc, else gcc; None when there is none (or HEARTLANDER_NO_SHIM=1)."""
    if os.environ.get("HEARTLANDER_NO_SHIM") == "1":
        return None
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc"]
    for name in candidates:
        found = shutil.which(name)
        if found:
            return found
    return None


def env_file_text(env: dict[str, str]) -> str:
    lines = ["# The Python this FMU was built with, for the binary shim in a host without Python",
             "# (docs/fmu-binary-shim.md). One key=value a line; path is ':'-separated."]
    return "\n".join(lines + [f"{key}={value}" for key, value in env.items()]) + "\n"


def local_function(elf: bytes, name: bytes) -> int:
    """The address (offset from the load base) of a function in an ELF64 file's .symtab, 0 if absent.

    pythonfmu's binary keeps `finalizePythonInterpreter` out of its dynamic symbols; the shim
    calls it at exit (see fmi2_shim.c), so its offset in that very file is compiled in.
    """
    if elf[:4] != b"\x7fELF" or elf[4] != 2 or elf[5] != 1:
        return 0
    shoff, = struct.unpack_from("<Q", elf, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", elf, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", elf, shoff + i * shentsize) for i in range(shnum)]
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != 2 or not entsize:  # SHT_SYMTAB
            continue
        strings = sections[link][4]
        for at in range(offset, offset + size, entsize):
            st_name, st_info, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", elf, at)
            end = elf.index(b"\0", strings + st_name)
            if st_info & 0xF == 2 and elf[strings + st_name:end] == name:  # STT_FUNC
                return st_value
    return 0


def model_header(description: bytes, inner: bytes = b"",
                 life_cycle: str = "fmu_common.life_cycle") -> tuple[str, str]:
    """(model identifier, C header) for the shim from a model description; `life_cycle` is the
    name the FMU's slave imports fmu_common.life_cycle by (under its namespace)."""
    root = ElementTree.fromstring(description)
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise ShimError("the model description has no CoSimulation element")
    identifier = cosim.get("modelIdentifier")
    fixed = []
    for variable in root.iterfind("ModelVariables/ScalarVariable"):
        if variable.get("variability") in ("fixed", "constant"):
            kind = next(iter(variable)).tag
            fixed.append((_TYPE_LETTERS[kind], int(variable.get("valueReference")), variable.get("name")))
    rows = [f"    {{'{t}', {vr}u, {json.dumps(name)}}}," for t, vr, name in fixed] or ["    {'R', 0u, \"\"},"]
    bounds = bounds_rows(root)
    header = "\n".join([
        "/* Written by fmu_common/shim from the FMU's model description. */",
        f"#define SHIM_MODEL_IDENTIFIER {json.dumps(identifier)}",
        f"#define SHIM_GUID {json.dumps(root.get('guid'))}",
        f"#define SHIM_INNER_LIBRARY {json.dumps(identifier + '.pythonfmu.so')}",
        f"#define SHIM_LIFE_CYCLE_MODULE {json.dumps(life_cycle)}",
        f"#define SHIM_FIXED_COUNT ((size_t){len(fixed)})",
        f"#define SHIM_FIXED_MAX_VR {max((vr for _, vr, _ in fixed), default=0)}u",
        f"#define SHIM_INNER_FINALIZER ((size_t){local_function(inner, b'finalizePythonInterpreter')}u)",
        "static const shim_variable SHIM_FIXED[] = {", *rows, "};",
        "/* The declared min and max of each bounded Real and Integer, indexed by value reference. */",
        f"#define SHIM_BOUNDED_COUNT ((size_t){len(bounds)})",
        "static const shim_bound SHIM_BOUNDS[] = {", *(bounds or ["    {0, 0.0, 0.0, \"\", \"\"},"]), "};", ""])
    return identifier, header


def _c_double(text: str | None, missing: str) -> str:
    return missing if text is None else float(text).hex()


_BOUNDED = {"Real": "R", "Integer": "I", "Float64": "R", "Int32": "I"}  # FMI 2.0's types, FMI 3.0's


def bounds_rows(root: ElementTree.Element) -> list[str]:
    """The C rows of SHIM_BOUNDS: {type, min, max, range shown, name} per value reference up to
    the largest bounded one; {0, ...} for a value reference without bounds. From an FMI 2.0
    model description (ScalarVariable/Real) or an FMI 3.0 one (Float64 itself)."""
    found = {}
    for variable in root.find("ModelVariables"):
        typed = next(iter(variable)) if variable.tag == "ScalarVariable" else variable
        if typed.tag in _BOUNDED and (typed.get("min") or typed.get("max")):
            low, high = typed.get("min"), typed.get("max")
            shown = range_text(-math.inf if low is None else float(low), math.inf if high is None else float(high))
            found[int(variable.get("valueReference"))] = (
                f"    {{'{_BOUNDED[typed.tag]}', {_c_double(low, '-INFINITY')}, {_c_double(high, 'INFINITY')}, "
                f"{json.dumps(shown)}, {json.dumps(variable.get('name'))}}},")
    return [found.get(vr, '    {0, 0.0, 0.0, "", ""},') for vr in range(max(found, default=-1) + 1)]


def compile_shim(header: str, out: Path, cc: str, fmi: int = 2) -> None:
    """Compile the FMI 2.0 (fmi2_shim.c) or FMI 3.0 (fmi3_shim.c) shim with the model's header."""
    with tempfile.TemporaryDirectory(prefix="heartlander-shim-") as folder:
        (Path(folder) / "shim_model.h").write_text(header)
        (Path(folder) / "shim_life_cycle.h").write_text(c_header())
        sources, headers = [SOURCE, *COMMON], HEADERS
        if fmi == 3:
            inner, calls = fmi3.forward_headers()
            (Path(folder) / "shim_forward3.h").write_text(inner)
            (Path(folder) / "shim_forward3_calls.h").write_text(calls)
            sources, headers = [fmi3.SOURCE, *COMMON], fmi3.HEADERS
        command = [cc, "-std=gnu11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall",
                   "-Wl,-Bsymbolic", f"-I{folder}", f"-I{headers}", f"-I{HERE}", *map(str, sources),
                   "-o", str(out), "-ldl", "-lpthread", "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
            raise ShimError(f"compiling the FMU binary shim failed: {lines[0]}")


def fmi_version(description: bytes) -> int:
    """2 or 3, from a model description's fmiVersion."""
    return 3 if ElementTree.fromstring(description).get("fmiVersion", "").startswith("3") else 2


def _shim_header(description: bytes, archive: zipfile.ZipFile, original: str, fmi: int, life_cycle: str) -> str:
    if fmi == 2:
        return model_header(description, archive.read(original), life_cycle)[1]
    try:
        return fmi3.model_header(description, life_cycle)[1]
    except ValueError as error:
        raise ShimError(str(error)) from None


def install_shim(fmu: Path, cc: str | None = None) -> bool:
    """Put the shim into the FMU, FMI 2.0 or 3.0 (in place); False, leaving it unchanged, without a
    compiler."""
    cc = cc or compiler()
    if cc is None:
        return False
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as archive:
        description = archive.read("modelDescription.xml")
        fmi = fmi_version(description)
        identifier = (model_header if fmi == 2 else fmi3.model_header)(description)[0]
        binaries = "binaries/linux64" if fmi == 2 else fmi3.BINARIES
        original = f"{binaries}/{identifier}.so"
        if original not in archive.namelist():
            raise ShimError(f"{fmu.name} has no {original}")
        try:
            life_cycle = carried_module(archive.namelist(), "fmu_common.life_cycle")
        except LookupError as error:
            raise ShimError(f"{fmu.name}: {error}") from None
        header = _shim_header(description, archive, original, fmi, life_cycle)
        with tempfile.TemporaryDirectory(prefix="heartlander-shim-") as folder:
            shim = Path(folder) / f"{identifier}.so"
            compile_shim(header, shim, cc, fmi)
            rewritten = Path(folder) / fmu.name
            with zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as out:
                for info in archive.infolist():
                    if info.filename == original:
                        out.writestr(f"{binaries}/{identifier}.pythonfmu.so", archive.read(info))
                        out.write(shim, original)
                    elif info.filename != ENV_FILE:
                        out.writestr(info, archive.read(info))
                out.writestr(ENV_FILE, env_file_text(python_env()))
            shutil.move(str(rewritten), fmu)
    return True


def has_shim(fmu: Path) -> bool:
    """Whether the FMU carries the shim (pythonfmu's binary kept beside it)."""
    with zipfile.ZipFile(fmu) as archive:
        return any(name.endswith(".pythonfmu.so") for name in archive.namelist())
