"""What every host runner shares: its error, the SSP's outputs it records, the step count."""
from __future__ import annotations

import io
import math
import zipfile
from pathlib import Path

from lxml import etree

from fmu_common.parameters import range_text, value_text

from .ssp import FMU_FILES, NS, read_parameter_set, read_ssd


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


def check_parameter_bounds(ssp: Path, parameter_set: str) -> None:
    """HostError naming the first value of the parameter set outside its variable's declared
    min and max. The FMUs refuse one with fmi2Error at the set call, but libcosim 0.0.6 aborts
    the process on an fmi2Error during initialization (its exception escapes a worker thread)
    and Ecos 0.7.2 runs on with the default value: their runners refuse the set first."""
    values = read_parameter_set(ssp, parameter_set)
    with zipfile.ZipFile(ssp) as archive:
        for component, file in FMU_FILES.items():
            if f"resources/{file}" not in archive.namelist():
                continue  # the host's own loading says what is missing
            with zipfile.ZipFile(io.BytesIO(archive.read(f"resources/{file}"))) as fmu:
                root = etree.fromstring(fmu.read("modelDescription.xml"))
            typed = {v.get("name"): v[0] for v in root.iterfind("ModelVariables/ScalarVariable")}
            for name, (_, value) in values.get(component, {}).items():
                low, high = (float(typed[name].get(a, d)) for a, d in (("min", "-inf"), ("max", "inf")))
                problem = bound_problem(f"{component}.{name}", value, low, high)
                if problem:
                    raise HostError(f"parameter set '{parameter_set}': {problem}")


def bound_problem(name: str, value: object, low: float, high: float) -> str | None:
    """Why a number set to the variable `name` lies outside its declared [low, high], in the
    shim's words ("x = -1 is outside its range (0, 5]"), or None (a value that is no number is
    the host's to refuse)."""
    if not isinstance(value, float | int) or isinstance(value, bool) or low <= value <= high:
        return None
    return (f"{name} = {value_text(value)} is outside its range {range_text(low, high)}"
            + ("" if math.isfinite(value) else " (not finite)"))


def _steps(stop: float, step: float) -> int:
    if not (step > 0.0 and stop > 0.0):
        raise ValueError(f"stop time and step must be positive, got {stop} and {step}")
    return int(round(stop / step))


def _one_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
