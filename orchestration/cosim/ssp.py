"""The closed loop as an SSP 1.0 package: `fmus/HeartLander.ssp`.

    HeartLander.ssp
        SystemStructure.ssd
        resources/HeartLanderPlant.fmu
        resources/HeartLanderEstimator.fmu
        resources/<scenario>.ssv        one parameter set per shipped closed-loop scenario

The SSD has one component per FMU, named as the master names its instances (`plant`,
`estimator`), each declaring every parameter, input and output of its FMU as a connector
with its kind and type: `ssc:Real unit="mm"` (the units defined once in `ssd:Units`, from
the FMUs' UnitDefinitions), `ssc:Enumeration name="GaitPhase"` for the Enumerations
(`truth.gait_phase`, `status`; their items in `ssd:Enumerations`). The connections are the
master's own (`master.find_connections`): every estimator input from the plant output of
the same name and the estimator's step_command to the plant's. Each shipped scenario is a
parameter set `resources/<scenario>.ssv` of both components' start values under their
hierarchical names (`plant.seed`, `estimator.synchronize`); the system has one
`ssd:ParameterBinding`, to DEFAULT_SET's file. The DefaultExperiment gives the start and stop
time; SSP 1.0 has no step size, so the step is the FMUs' own DefaultExperiment stepSize and,
for libcosim, an `osp:FixedStepAlgorithm baseStepSize` annotation.

How the hosts read that (`variant_copy` and `host_variant` make what libcosim and Ecos need
in a copy of their own):

* fmpy's `simulate_ssp` reads the connectors (the Enumerations too) and connections and
  applies no binding: the caller passes the set (`read_parameter_set`), as
  `hosts.run_fmpy_ssp` does.
* libcosim 0.0.6 aborts the process on an `ssc:Enumeration` connector ("Don't know how to
  handle Enumeration type!") and applies only bindings on components, with bare names (the
  first one): its copy has no Enumeration connectors and the chosen set as one inline
  binding per component.
* Ecos 0.7.2 loads the Enumeration connectors (and reads no FMI 2.0 Enumeration variable),
  applies only bindings on components, under bare names, and only the set it is told
  (`--parameterSet NAME`, `init(parameter_set=NAME)`): its copy has the chosen set as one
  inline binding per component.

Both libcosim's and Ecos's readers match element names with their prefixes as written
(`ssd:`, `ssc:`, `ssv:`, `osp:`), so the files use exactly those.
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
DEFAULT_SET = "stepping"
KINDS = ("parameter", "input", "output")
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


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


def ssv_path(name: str) -> str:
    """The parameter set's file inside the SSP."""
    return f"resources/{name}.ssv"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _value_text(kind: str, value: object) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    return "true" if value else "false"


def _connector(parent: etree._Element, variable) -> None:
    connector = etree.SubElement(parent, _q("ssd", "Connector"), name=variable.name, kind=variable.causality)
    if variable.type == "Enumeration":
        etree.SubElement(connector, _q("ssc", "Enumeration"), name=variable.declaredType.name)
    elif variable.type == "Real" and variable.unit:
        etree.SubElement(connector, _q("ssc", "Real"), unit=variable.unit)
    else:
        etree.SubElement(connector, _q("ssc", variable.type))


def _enumerations(components: dict[str, Described]) -> dict[str, list[tuple[str, int]]]:
    """{type name: [(item, value)]} of every Enumeration type a connector declares."""
    found: dict[str, list[tuple[str, int]]] = {}
    for described in components.values():
        for variable in described.description.modelVariables:
            if variable.causality in KINDS and variable.type == "Enumeration":
                items = [(item.name, int(item.value)) for item in variable.declaredType.items]
                if found.setdefault(variable.declaredType.name, items) != items:
                    raise ValueError(f"two Enumeration types named {variable.declaredType.name} differ")
    return found


def _units(components: dict[str, Described]) -> dict[str, object]:
    """{unit name: its BaseUnit} of every unit a Real connector declares."""
    used = {v.unit for d in components.values() for v in d.description.modelVariables
            if v.causality in KINDS and v.type == "Real" and v.unit}
    return {u.name: u.baseUnit for d in components.values() for u in d.description.unitDefinitions if u.name in used}


def _definitions(root: etree._Element, components: dict[str, Described]) -> None:
    enumerations = _enumerations(components)
    if enumerations:
        holder = etree.SubElement(root, _q("ssd", "Enumerations"))
        for name, items in enumerations.items():
            enumeration = etree.SubElement(holder, _q("ssc", "Enumeration"), name=name)
            for item, value in items:
                etree.SubElement(enumeration, _q("ssc", "Item"), name=item, value=str(value))
    units = etree.SubElement(root, _q("ssd", "Units"))
    for name, base in sorted(_units(components).items()):
        unit = etree.SubElement(units, _q("ssc", "Unit"), name=name)
        exponents = {k: str(getattr(base, k)) for k in BASE_UNITS if base is not None and getattr(base, k)}
        if base is not None and base.factor != 1.0:
            exponents["factor"] = repr(float(base.factor))
        if base is not None and base.offset:
            exponents["offset"] = repr(float(base.offset))
        etree.SubElement(unit, _q("ssc", "BaseUnit"), **exponents)


def system_structure(components: dict[str, Described], stop_time: float = STOP_TIME,
                     step_size: float = STEP_SIZE, default_set: str = DEFAULT_SET) -> etree._Element:
    """The SystemStructureDescription element of the closed loop."""
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0", name="HeartLander",
                         generationTool="heartlander")
    system = etree.SubElement(root, _q("ssd", "System"), name="HeartLander",
                              description="HeartLander closed loop: plant and estimator")
    bindings = etree.SubElement(system, _q("ssd", "ParameterBindings"))
    etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=ssv_path(default_set))
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    for name, described in components.items():
        component = etree.SubElement(elements, _q("ssd", "Component"), name=name,
                                     type="application/x-fmu-sharedlibrary", source=f"resources/{FMU_FILES[name]}")
        connectors = etree.SubElement(component, _q("ssd", "Connectors"))
        for variable in described.description.modelVariables:
            if variable.causality in KINDS:
                _connector(connectors, variable)
    wires = etree.SubElement(system, _q("ssd", "Connections"))
    for start, start_connector, end, end_connector in connections(components):
        etree.SubElement(wires, _q("ssd", "Connection"), startElement=start, startConnector=start_connector,
                         endElement=end, endConnector=end_connector)
    _definitions(root, components)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(float(step_size)))
    return root


def parameter_set(name: str, values: dict[str, dict[str, object]], components: dict[str, Described],
                  prefixed: bool = True) -> etree._Element:
    """An ssv:ParameterSet of the components' values: `component.variable` names (or, with
    `prefixed` false and one component, the bare names)."""
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]}, version="1.0",
                         name=name)
    parameters = etree.SubElement(root, _q("ssv", "Parameters"))
    for component, chosen in values.items():
        for key, value in chosen.items():
            kind = components[component].variables[key].type
            parameter = etree.SubElement(parameters, _q("ssv", "Parameter"),
                                         name=f"{component}.{key}" if prefixed else key)
            etree.SubElement(parameter, _q("ssv", kind), value=_value_text(kind, value))
    return root


def _xml(element: etree._Element) -> bytes:
    return etree.tostring(element, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(fmu_dir: Path, out: Path | None = None, stop_time: float = STOP_TIME,
              step_size: float = STEP_SIZE) -> Path:
    """Write the SSP of the FMUs in fmu_dir (default: fmu_dir/HeartLander.ssp); returns its path."""
    fmu_dir = Path(fmu_dir)
    out = Path(out) if out is not None else fmu_dir / SSP_NAME
    for file in FMU_FILES.values():
        if not (fmu_dir / file).exists():
            raise FileNotFoundError(f"FMU not found: {fmu_dir / file} (run 'heartlander build')")
    components = {name: Described(fmu_dir / file) for name, file in FMU_FILES.items()}
    sets = parameter_sets(components)
    if DEFAULT_SET not in sets:
        raise ValueError(f"the default parameter set '{DEFAULT_SET}' is no shipped closed-loop scenario")
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".part")
    with zipfile.ZipFile(partial, "w") as archive:
        archive.writestr(SSD_NAME, _xml(system_structure(components, stop_time, step_size)),
                         compress_type=zipfile.ZIP_DEFLATED)
        for name, described in components.items():  # FMUs are zips already: stored as they are
            archive.write(described.path, f"resources/{FMU_FILES[name]}", compress_type=zipfile.ZIP_STORED)
        for name, values in sets.items():
            archive.writestr(ssv_path(name), _xml(parameter_set(name, values, components)),
                             compress_type=zipfile.ZIP_DEFLATED)
    partial.replace(out)
    return out


def read_ssd(ssp: Path) -> etree._Element:
    """The SystemStructureDescription element of an SSP file."""
    with zipfile.ZipFile(ssp) as archive:
        return etree.fromstring(archive.read(SSD_NAME))


def parameter_set_names(ssp: Path) -> list[str]:
    """The names of the SSP's parameter sets (its resources/*.ssv), sorted."""
    with zipfile.ZipFile(ssp) as archive:
        return sorted(Path(n).stem for n in archive.namelist() if n.startswith("resources/") and n.endswith(".ssv"))


def default_set(ssp: Path) -> str:
    """The name of the parameter set the system's ParameterBinding applies."""
    binding = read_ssd(ssp).find("ssd:System/ssd:ParameterBindings/ssd:ParameterBinding", NS)
    return Path(binding.get("source")).stem


def read_parameter_set(ssp: Path, name: str) -> dict[str, dict[str, tuple[str, object]]]:
    """{component: {variable: (type, value)}} of the named parameter set; KeyError if absent."""
    with zipfile.ZipFile(ssp) as archive:
        try:
            text = archive.read(ssv_path(name))
        except KeyError:
            raise KeyError(f"{ssp}: no parameter set named '{name}' (there are: "
                           f"{', '.join(parameter_set_names(ssp))})") from None
    found: dict[str, dict[str, tuple[str, object]]] = {}
    for parameter in etree.fromstring(text).iterfind("ssv:Parameters/ssv:Parameter", NS):
        component, _, variable = parameter.get("name").partition(".")
        typed = parameter[0]
        kind = etree.QName(typed).localname
        found.setdefault(component, {})[variable] = (kind, _parse_value(kind, typed.get("value")))
    return found


HOSTS_WITH_VARIANTS = ("libcosim", "ecos")


def host_variant(ssd: Path, parameter_set: str, host: str) -> None:
    """Rewrite an unpacked SSP's SSD (`ssd`, beside its resources/) in place into the variant
    `host` reads (`variant_of`)."""
    text = (Path(ssd).parent / ssv_path(parameter_set)).read_bytes()
    tree = etree.parse(str(ssd))
    _make_variant(tree.getroot(), text, parameter_set, host)
    tree.write(str(ssd), xml_declaration=True, encoding="UTF-8")


def variant_copy(ssp: Path, parameter_set: str, host: str, folder: Path) -> Path:
    """A copy of the SSP in `folder`, named as the SSP, whose SSD is the variant `host` reads."""
    out = Path(folder) / Path(ssp).name
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(out, "w") as target:
        try:
            text = source.read(ssv_path(parameter_set))
        except KeyError:
            raise KeyError(f"{ssp}: no parameter set named '{parameter_set}'") from None
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == SSD_NAME:
                root = etree.fromstring(data)
                _make_variant(root, text, parameter_set, host)
                data = _xml(root)
            target.writestr(item, data)
    return out


def _make_variant(root: etree._Element, ssv: bytes, parameter_set: str, host: str) -> None:
    """The SSD as libcosim or Ecos runs `parameter_set`: both apply only bindings on components,
    under bare names (libcosim the first, Ecos the one named), so the set becomes one inline
    binding per component in place of the system's; libcosim 0.0.6 also aborts on an
    ssc:Enumeration connector, so its variant has none (Ecos 0.7.2 loads them and reads no
    FMI 2.0 Enumeration variable)."""
    if host not in HOSTS_WITH_VARIANTS:
        raise ValueError(f"no variant of the system file for {host} (known: {', '.join(HOSTS_WITH_VARIANTS)})")
    system = root.find("ssd:System", NS)
    for bindings in system.findall("ssd:ParameterBindings", NS):
        system.remove(bindings)
    by_component: dict[str, list[etree._Element]] = {}
    for parameter in etree.fromstring(ssv).iterfind("ssv:Parameters/ssv:Parameter", NS):
        component, _, variable = parameter.get("name").partition(".")
        parameter.set("name", variable)
        by_component.setdefault(component, []).append(parameter)
    for component in system.iterfind("ssd:Elements/ssd:Component", NS):
        connectors = component.find("ssd:Connectors", NS)
        for connector in connectors.findall("ssd:Connector", NS):
            if host == "libcosim" and connector.find("ssc:Enumeration", NS) is not None:
                connectors.remove(connector)
        bindings = etree.Element(_q("ssd", "ParameterBindings"))
        holder = etree.SubElement(etree.SubElement(bindings, _q("ssd", "ParameterBinding")), _q("ssd", "ParameterValues"))
        chosen = etree.SubElement(holder, _q("ssv", "ParameterSet"), version="1.0", name=parameter_set)
        etree.SubElement(chosen, _q("ssv", "Parameters")).extend(by_component.get(component.get("name"), []))
        connectors.addnext(bindings)


def _parse_value(kind: str, text: str) -> object:
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


__all__ = ["write_ssp", "read_ssd", "host_variant", "variant_copy", "read_parameter_set", "parameter_set_names", "default_set", "connections",
           "parameter_sets", "SSP_NAME", "NS", "DEFAULT_SET"]
