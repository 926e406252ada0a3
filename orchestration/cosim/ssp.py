"""The closed loop as an SSP 1.0 package: `fmus/HeartLander.ssp`.

    HeartLander.ssp
        SystemStructure.ssd
        resources/HeartLanderPlant.fmu
        resources/HeartLanderEstimator.fmu

The SSD has one component per FMU, named as the master names its instances (`plant`,
`estimator`), each declaring every input and output of its FMU as a connector with its kind
and type. The connections are the master's own (`master.find_connections`): every
estimator input from the plant output of the same name and the estimator's step_command to
the plant's. Each shipped scenario becomes a parameter set named after it: one inline
`ssd:ParameterBinding` per scenario on each component, holding an `ssv:ParameterSet` of
that component's start values (the plant's with its seed), the bindings in the same order
(the scenarios' sorted names) on both components.

How the hosts read that:

* libcosim reads inline or `source=` bindings on components (not on the system) and, from
  its C API (`cosim_ssp_execution_create`, hence libcosimpy's `from_ssp_file`), applies each
  component's *first* set; to run another, `hosts.run_libcosim` moves that set's bindings
  first in a copy of the SSD. Its step size comes from the DefaultExperiment's
  `osp:FixedStepAlgorithm baseStepSize` annotation (or from the caller).
* Ecos reads the same component bindings, groups them across components by set name and
  applies one only when named (`ecos simulate --parameterSet stepping`,
  `EcosSimulation.init(parameter_set="stepping")`).
* fmpy's `simulate_ssp` parses the bindings but applies none: the caller passes the set,
  with names prefixed by the component (`plant.seed`); `hosts.run_fmpy_ssp` does that.

Both libcosim's and Ecos's readers match element names with their prefixes as written
(`ssd:`, `ssc:`, `ssv:`, `osp:`), so the file uses exactly those.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description
from lxml import etree

from ..runs.scenarios import check_start_values, load, shipped
from .master import ESTIMATOR, PLANT, find_connections

SSP_NAME = "HeartLander.ssp"
SSD_NAME = "SystemStructure.ssd"
FMU_FILES = {PLANT: "HeartLanderPlant.fmu", ESTIMATOR: "HeartLanderEstimator.fmu"}
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
STOP_TIME, STEP_SIZE = 30.0, 0.01


@dataclass
class Described:
    """An FMU's model description with the master's `names(causality)`."""
    path: Path

    def __post_init__(self) -> None:
        self.description = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.description.modelVariables}

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == causality]


def connections(components: dict[str, Described]) -> list[tuple[str, str, str, str]]:
    """(start element, start connector, end element, end connector) of every closed-loop signal,
    as the master connects them."""
    return [(c.source, name, c.target, name) for c in find_connections(components) for name in c.names]


def parameter_sets(components: dict[str, Described]) -> dict[str, dict[str, dict[str, object]]]:
    """{scenario: {component: start values}} for every shipped scenario, checked against the FMUs."""
    sets = {}
    for name in shipped("closed-loop"):  # a replay has no plant and no connections
        scenario = load(name)
        values = {component: scenario.start_values(component) for component in components}
        for component, described in components.items():
            check_start_values(f"{name}.toml", component, values[component], described.path)
        sets[name] = values
    return sets


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _value_text(kind: str, value: object) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    return "true" if value else "false"


def system_structure(components: dict[str, Described], stop_time: float = STOP_TIME,
                     step_size: float = STEP_SIZE) -> etree._Element:
    """The SystemStructureDescription element of the closed loop."""
    sets = parameter_sets(components)
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0", name="HeartLander",
                         generationTool="heartlander")
    system = etree.SubElement(root, _q("ssd", "System"), name="HeartLander",
                              description="HeartLander closed loop: plant and estimator")
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    for name, described in components.items():
        component = etree.SubElement(elements, _q("ssd", "Component"), name=name,
                                     type="application/x-fmu-sharedlibrary", source=f"resources/{FMU_FILES[name]}")
        connectors = etree.SubElement(component, _q("ssd", "Connectors"))
        for variable in described.description.modelVariables:
            # The Enumeration outputs (status, truth.gait_phase) connect to nothing, and libcosim
            # 0.0.6's SSP parser aborts the host process on an ssc:Enumeration connector
            # ("Don't know how to handle Enumeration type!"): they are no connectors of the
            # system; a host reads them from the FMU, with their items, where it supports them.
            if variable.causality in ("input", "output") and variable.type != "Enumeration":
                connector = etree.SubElement(connectors, _q("ssd", "Connector"), name=variable.name,
                                             kind=variable.causality)
                etree.SubElement(connector, _q("ssc", variable.type))
        bindings = etree.SubElement(component, _q("ssd", "ParameterBindings"))
        for set_name, values in sets.items():
            binding = etree.SubElement(bindings, _q("ssd", "ParameterBinding"))
            holder = etree.SubElement(binding, _q("ssd", "ParameterValues"))
            parameter_set = etree.SubElement(holder, _q("ssv", "ParameterSet"), version="1.0", name=set_name)
            parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
            for key, value in values[name].items():
                kind = described.variables[key].type
                parameter = etree.SubElement(parameters, _q("ssv", "Parameter"), name=key)
                etree.SubElement(parameter, _q("ssv", kind), value=_value_text(kind, value))
    wires = etree.SubElement(system, _q("ssd", "Connections"))
    for start, start_connector, end, end_connector in connections(components):
        etree.SubElement(wires, _q("ssd", "Connection"), startElement=start, startConnector=start_connector,
                         endElement=end, endConnector=end_connector)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(float(step_size)))
    return root


def write_ssp(fmu_dir: Path, out: Path | None = None, stop_time: float = STOP_TIME,
              step_size: float = STEP_SIZE) -> Path:
    """Write the SSP of the FMUs in fmu_dir (default: fmu_dir/HeartLander.ssp); returns its path."""
    fmu_dir = Path(fmu_dir)
    out = Path(out) if out is not None else fmu_dir / SSP_NAME
    components = {name: Described(fmu_dir / file) for name, file in FMU_FILES.items()}
    for described in components.values():
        if not described.path.exists():
            raise FileNotFoundError(f"FMU not found: {described.path} (run 'heartlander build')")
    ssd = etree.tostring(system_structure(components, stop_time, step_size), xml_declaration=True,
                         encoding="UTF-8", pretty_print=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".part")
    with zipfile.ZipFile(partial, "w") as archive:
        archive.writestr(SSD_NAME, ssd, compress_type=zipfile.ZIP_DEFLATED)
        for name, described in components.items():  # FMUs are zips already: stored as they are
            archive.write(described.path, f"resources/{FMU_FILES[name]}", compress_type=zipfile.ZIP_STORED)
    partial.replace(out)
    return out


def read_ssd(ssp: Path) -> etree._Element:
    """The SystemStructureDescription element of an SSP file."""
    with zipfile.ZipFile(ssp) as archive:
        return etree.fromstring(archive.read(SSD_NAME))


def read_parameter_set(ssp: Path, name: str) -> dict[str, dict[str, tuple[str, object]]]:
    """{component: {variable: (type, value)}} of the named inline parameter set; KeyError if absent."""
    found: dict[str, dict[str, tuple[str, object]]] = {}
    for component in read_ssd(ssp).iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for parameter_set in component.iterfind("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                                                "ssv:ParameterSet", NS):
            if parameter_set.get("name") == name:
                values = found.setdefault(component.get("name"), {})
                for parameter in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NS):
                    typed = parameter[0]
                    kind = etree.QName(typed).localname
                    values[parameter.get("name")] = (kind, _parse_value(kind, typed.get("value")))
    if not found:
        raise KeyError(f"{ssp}: no parameter set named '{name}'")
    return found


def _parse_value(kind: str, text: str) -> object:
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


__all__ = ["write_ssp", "read_ssd", "read_parameter_set", "connections", "parameter_sets", "SSP_NAME", "NS"]
