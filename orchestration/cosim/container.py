"""The closed loop as one FMU: `fmus/HeartLanderClosedLoop.fmu`, built by fmu-manipulation-toolbox.

fmu-manipulation-toolbox's `fmucontainer` wraps both FMUs of HeartLander.ssp in one FMI 2.0
co-simulation FMU whose native `container.so` instantiates, connects and steps them (fixed
step, both FMUs from the outputs at t: Jacobi, as our master). Built from its SSP reader alone,
the container exposes only some unconnected outputs; so the container is described in its
JSON form, made from the SSP:

* the FMUs, plant first, and every connection of the SSD as a link;
* outputs: every estimator output and every plant `truth.*` output (the ground truth a user
  compares the estimates with), under their own names (`E.x`, `truth.E.x`, `status`, ...);
* parameters: every parameter that a parameter set of the SSP (a shipped scenario) sets, as
  `plant.<name>` and `estimator.<name>` (the SSP's component names, as fmpy's `simulate_ssp`
  names them: `plant.seed`, `estimator.synchronize`). A run of a scenario sets those.

Its step size is fixed at build time (the SSP's default step, 0.01 s). `finish` completes what
the toolbox writes: the model description gets the FMUs' units, types and dependencies and the
project's metadata (container_description.py), and a C guard goes in front of the toolbox's
container.so, which trusts its caller (container_guard.py, container_guard.c).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from fmu_common.shim import ShimError, compiler

from ..extras import install_command
from .container_description import complete
from .container_guard import compile_guard, guard_header, inner_library
from .ssp import FMU_FILES, NS, parameter_set_names, read_parameter_set, read_ssd

CONTAINER_NAME = "HeartLanderClosedLoop.fmu"


class ContainerError(RuntimeError):
    """fmucontainer is missing or failed; the message says why in one line."""


def _components(ssp: Path) -> dict[str, dict[str, list[tuple[str, str]]]]:
    """{component: {"output"/"input": [(connector, type)], "parameters": [(name, type)]}} from the SSD."""
    found: dict[str, dict[str, list[tuple[str, str]]]] = {}
    for component in read_ssd(ssp).iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        entry = found.setdefault(component.get("name"), {"output": [], "input": [], "parameters": []})
        for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
            entry.setdefault(connector.get("kind"), []).append(
                (connector.get("name"), etree.QName(connector[0]).localname))
    for set_name in parameter_set_names(ssp):  # resources/<scenario>.ssv
        for component, values in read_parameter_set(ssp, set_name).items():
            entry = found[component]
            seen = {name for name, _ in entry["parameters"]}
            entry["parameters"] += [(name, kind) for name, (kind, _) in values.items() if name not in seen]
    return found


def exposed_outputs(ssp: Path) -> list[tuple[str, str, str]]:
    """(component, output, type) of every output the container exposes, in its order."""
    components = _components(ssp)
    outputs = {c: components[c]["output"] for c in ("estimator", "plant")}
    chosen = [("estimator", name, kind) for name, kind in outputs["estimator"]]
    chosen += [("plant", name, kind) for name, kind in outputs["plant"] if name.startswith("truth.")]
    return chosen


def exposed_parameters(ssp: Path) -> list[tuple[str, str, str]]:
    """(component, parameter, type) of every parameter the container exposes as `<component>.<parameter>`."""
    return [(component, name, kind) for component, entry in _components(ssp).items()
            for name, kind in entry["parameters"]]


def description(ssp: Path, step_size: float) -> dict:
    """The container's JSON description (fmu-manipulation-toolbox's format) for the SSP's FMUs."""
    fmu = {component: FMU_FILES[component] for component in ("plant", "estimator")}
    links = [[fmu[c.get("startElement")], c.get("startConnector"), fmu[c.get("endElement")], c.get("endConnector")]
             for c in read_ssd(ssp).iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
    return {
        "name": CONTAINER_NAME, "step_size": step_size, "mt": False, "sequential": False,
        "auto_link": False, "auto_input": False, "auto_output": False, "auto_parameter": False,
        "fmu": [fmu["plant"], fmu["estimator"]],
        "link": links,
        "output": [[fmu[component], name, name] for component, name, _ in exposed_outputs(ssp)],
        "input": [[f"{component}.{name}", fmu[component], name] for component, name, _ in exposed_parameters(ssp)],
    }


def fmucontainer() -> list[str]:
    """The command that runs fmu-manipulation-toolbox's fmucontainer in this environment."""
    executable = shutil.which("fmucontainer", path=str(Path(sys.executable).parent))
    if executable is None:
        raise ContainerError(f"fmucontainer not found: {install_command('container')}")
    return [executable]


def build_container(ssp: Path, out_dir: Path | None = None, step_size: float = 0.01) -> Path:
    """Write HeartLanderClosedLoop.fmu (default: beside the SSP) from the SSP's FMUs; returns its path."""
    ssp = Path(ssp)
    out_dir = Path(out_dir) if out_dir is not None else ssp.parent
    with tempfile.TemporaryDirectory(prefix="heartlander-container-") as folder:
        work = Path(folder)
        with zipfile.ZipFile(ssp) as archive:
            for file in FMU_FILES.values():
                (work / file).write_bytes(archive.read(f"resources/{file}"))
        spec = work / "HeartLanderClosedLoop.json"
        spec.write_text(json.dumps(description(ssp, step_size), indent=1))
        done = subprocess.run([*fmucontainer(), "-container", spec.name, "-fmu-directory", str(work)],
                              cwd=work, capture_output=True, text=True)
        built = work / CONTAINER_NAME
        if done.returncode != 0 or not built.exists():
            lines = [line for line in (done.stdout + done.stderr).splitlines() if "ERROR" in line or "CRITICAL" in line]
            raise ContainerError(f"fmucontainer failed: {(lines or ['no output'])[-1].strip()}")
        inner = {file: _model_description(work / file) for file in FMU_FILES.values()}
        out_dir.mkdir(parents=True, exist_ok=True)
        target = out_dir / CONTAINER_NAME
        finish(built, target, inner, json.loads(spec.read_text()), step_size)
    return target


def _model_description(fmu: Path) -> bytes:
    with zipfile.ZipFile(fmu) as archive:
        return archive.read("modelDescription.xml")


def finish(built: Path, target: Path, inner: dict[str, bytes], spec: dict, step_size: float) -> None:
    """Write `built` to `target` with its model description completed and, where a C compiler is,
    the guard in front of its binary (container_guard.py)."""
    with zipfile.ZipFile(built) as archive:
        description = complete(archive.read("modelDescription.xml"), inner, spec)
        identifier, header = guard_header(description, step_size)
        binary = f"binaries/linux64/{identifier}.so"
        cc = compiler()
        with tempfile.TemporaryDirectory(prefix="heartlander-guard-") as folder:
            guard = Path(folder) / f"{identifier}.so"
            if cc is not None:
                try:
                    compile_guard(header, guard, cc)
                except ShimError as error:
                    raise ContainerError(str(error)) from None
            with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
                for info in archive.infolist():
                    if info.filename == "modelDescription.xml":
                        out.writestr(info, description)
                    elif info.filename == binary and cc is not None:
                        out.writestr(f"binaries/linux64/{inner_library(identifier)}", archive.read(info))
                        out.write(guard, binary)
                    else:
                        out.writestr(info, archive.read(info))


__all__ = ["CONTAINER_NAME", "ContainerError", "build_container", "description", "exposed_outputs",
           "exposed_parameters"]
