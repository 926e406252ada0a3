"""What every host runner shares: its error, the SSP's outputs it records, the step count."""
from __future__ import annotations

from pathlib import Path

from lxml import etree

from .ssp import NS, read_ssd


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
