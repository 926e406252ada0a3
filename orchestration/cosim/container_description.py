"""The closed-loop container's model description, completed from the FMUs it holds.

fmu-manipulation-toolbox writes the container's variables with their names and descriptions
only. `complete(container_md, inner_mds, spec)` adds what the FMUs inside declare:

* each Real's `declaredType`, `unit`, `displayUnit`, `min`, `max`, `nominal`, and each Integer's
  `min`, `max`, from the variable it stands for, with the FMUs' UnitDefinitions and
  TypeDefinitions (the unit `s` for the independent `time`);
* the dependencies of every output and initial unknown, mapped through the container: an inner
  dependency on an input fed by a link becomes that link's source's own dependencies; on an
  exposed parameter, that container parameter; an input the container leaves unconnected keeps
  its start value and is no dependency. An unknown the inner FMU does not describe stays
  undescribed (every known, as FMI 2.0 reads an absent `dependencies`);
* the project's `author`, `version`, `license` and `copyright`, as the FMUs carry them
  (`fmu_common.documentation.project_metadata`).

`spec` is the container's JSON description (orchestration.cosim.container.description), which
says what each container variable is: an output `[fmu, name, exposed]`, a parameter
`[exposed, fmu, name]`, a link `[fmu, output, fmu, input]`; the toolbox names every other
variable `<fmu stem, lower case>.<name>`.
"""
from __future__ import annotations

from pathlib import Path

from lxml import etree

from fmu_common.documentation import ABOUT
from fmu_common.documentation import project_metadata as _project_metadata

PARSER = etree.XMLParser(remove_blank_text=True)

DESCRIPTION = ("HeartLander's closed loop: the plant and the estimator FMUs of HeartLander.ssp "
               "connected and stepped together")
REAL_ATTRIBUTES = ("declaredType", "unit", "displayUnit", "min", "max", "nominal")
INTEGER_ATTRIBUTES = ("min", "max")


def project_metadata() -> dict[str, str]:
    """author, version, license and copyright of the model description: the FMUs' own."""
    about = _project_metadata("orchestration")
    return {key: about[key] for key in ABOUT}


class _Fmu:
    """One inner FMU's variables and model structure."""

    def __init__(self, description: bytes):
        self.root = etree.fromstring(description, PARSER)
        self.variables = self.root.findall("ModelVariables/ScalarVariable")
        self.by_name = {v.get("name"): v for v in self.variables}
        self.index = {v.get("name"): i for i, v in enumerate(self.variables, 1)}

    def dependencies(self, section: str, name: str) -> list[str] | None:
        """The names an unknown of `section` depends on; None when undescribed."""
        for unknown in self.root.iterfind(f"ModelStructure/{section}/Unknown"):
            if int(unknown.get("index")) == self.index[name]:
                text = unknown.get("dependencies")
                return None if text is None else [self.variables[int(k) - 1].get("name") for k in text.split()]
        return None


class _Container:
    def __init__(self, root: etree._Element, inner: dict[str, bytes], spec: dict):
        self.root = root
        self.fmus = {file: _Fmu(description) for file, description in inner.items()}
        self.variables = root.findall("ModelVariables/ScalarVariable")
        self.index = {v.get("name"): i for i, v in enumerate(self.variables, 1)}
        self.source = {exposed: (fmu, name) for fmu, name, exposed in spec["output"]}
        self.source |= {exposed: (fmu, name) for exposed, fmu, name in spec["input"]}
        self.exposed = {(fmu, name): exposed for exposed, fmu, name in spec["input"]}
        self.feeder = {(to_fmu, to): (fmu, out) for fmu, out, to_fmu, to in spec["link"]}

    def inner_variable(self, name: str) -> etree._Element | None:
        fmu, inner = self.source.get(name) or self._local(name)
        return self.fmus[fmu].by_name.get(inner) if fmu else None

    def _local(self, name: str) -> tuple[str | None, str | None]:
        for fmu in self.fmus:
            prefix = Path(fmu).stem.lower() + "."
            if name.startswith(prefix):
                return fmu, name[len(prefix):]
        return None, None

    def dependencies(self, section: str, fmu: str, name: str, seen: frozenset = frozenset()) -> set[int] | None:
        """The container indices (fmu, name)'s unknown in `section` depends on; None when unknown."""
        if (fmu, name) in seen:
            return None
        inner = self.fmus[fmu].dependencies(section, name)
        if inner is None:
            return None
        found: set[int] = set()
        for known in inner:
            if (fmu, known) in self.exposed:  # an exposed parameter (or input) of the container
                found.add(self.index[self.exposed[fmu, known]])
            elif (fmu, known) in self.feeder:  # an input fed by a link
                more = self.dependencies(section, *self.feeder[fmu, known], seen | {(fmu, name)})
                if more is None:
                    return None
                found |= more
            elif self.fmus[fmu].by_name[known].get("causality") not in ("input", "parameter"):
                return None  # a state or other known the container does not show
        return found


def _copy_definitions(root: etree._Element, fmus: list[_Fmu]) -> None:
    """The inner FMUs' UnitDefinitions and TypeDefinitions (by name, first seen), before ModelVariables."""
    after = root.find("CoSimulation")  # FMI 2.0's order: CoSimulation, UnitDefinitions, TypeDefinitions, ...
    for tag, item, extra in (("UnitDefinitions", "Unit", ["s"]), ("TypeDefinitions", "SimpleType", [])):
        chosen: dict[str, etree._Element] = {}
        for fmu in fmus:
            for element in fmu.root.iterfind(f"{tag}/{item}"):
                chosen.setdefault(element.get("name"), element)
        for name in extra:
            if name not in chosen:
                unit = etree.Element(item, name=name)
                etree.SubElement(unit, "BaseUnit", s="1")
                chosen[name] = unit
        if chosen:
            section = etree.Element(tag)
            section.extend(etree.fromstring(etree.tostring(e), PARSER) for e in chosen.values())
            after.addnext(section)
            after = section


def _copy_attributes(container: _Container) -> None:
    for variable in container.variables:
        kind = variable[0]
        if variable.get("causality") == "independent":
            kind.set("unit", "s")
            variable.set("description", variable.get("description") or "Simulation time")
            continue
        inner = container.inner_variable(variable.get("name"))
        if inner is None or inner[0].tag != kind.tag:
            continue
        names = REAL_ATTRIBUTES if kind.tag == "Real" else INTEGER_ATTRIBUTES if kind.tag == "Integer" else ()
        for attribute in names:
            if inner[0].get(attribute) is not None:
                kind.set(attribute, inner[0].get(attribute))
        if not variable.get("description") and inner.get("description"):
            variable.set("description", inner.get("description"))


def _map_structure(container: _Container) -> None:
    for section in ("Outputs", "InitialUnknowns"):
        for unknown in container.root.iterfind(f"ModelStructure/{section}/Unknown"):
            name = container.variables[int(unknown.get("index")) - 1].get("name")
            fmu, inner = container.source.get(name) or container._local(name)
            found = container.dependencies(section, fmu, inner) if fmu else None
            if found is not None:
                unknown.set("dependencies", " ".join(str(k) for k in sorted(found)))


def complete(description: bytes, inner: dict[str, bytes], spec: dict) -> bytes:
    """The container's model description with units, dependencies and the project's metadata."""
    root = etree.fromstring(description, PARSER)
    container = _Container(root, inner, spec)
    _copy_definitions(root, list(container.fmus.values()))
    _copy_attributes(container)
    _map_structure(container)
    for key, value in project_metadata().items():
        root.set(key, value)
    root.set("description", DESCRIPTION)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


__all__ = ["complete", "project_metadata"]
