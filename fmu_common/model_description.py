"""What pythonfmu 0.7 leaves out of a model description, added to the tree it builds.

pythonfmu writes neither units nor type definitions nor enumerations nor bounds nor
InitialUnknowns nor output dependencies; `complete` adds them (the guid is untouched), so that
the FMUs follow the Modelica Reference FMUs' conventions and `fmpy validate` is clean.

Bounds: each bounded Real or Integer parameter declares `min` and `max` from its declaration
(fmu_common.parameters.fmi_bounds); the binary shim refuses a value outside them at the set
call, from the same attributes (fmu_common/shim).

Enumerations (FMI 2.0, section 2.2.3): pythonfmu registers an enumerated output as an
Integer, which is how a host accesses it (fmi2GetInteger); `complete` declares its type, a
`<SimpleType><Enumeration>` with one `<Item>` per value under TypeDefinitions, and turns
the variable's `<Integer/>` into `<Enumeration declaredType=.../>`, so that hosts read the
items' names.

Dependencies (FMI 2.0, section 2.2.8): without a `dependencies` attribute a host must assume
that an output depends directly on every input. Our outputs change only in doStep, so each
`<Outputs>` entry declares `dependencies=""` (no direct feedthrough). In Initialization
Mode the knowns are the inputs and the variables with initial="exact" (our parameters): the
outputs are computed at exitInitializationMode from the parameters and, for an FMU that
starts from its inputs (the estimator's filter), from those inputs; each `<InitialUnknowns>`
entry lists exactly those.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from xml.etree.ElementTree import Element, SubElement

from .interface import Enumeration

# unit -> (SimpleType name, quantity, SI factor, base-unit exponents)
UNITS: dict[str, tuple[str, str, float, dict[str, int]]] = {
    "mm": ("Length", "Length", 1e-3, {"m": 1}),
    "mm/s": ("Velocity", "Velocity", 1e-3, {"m": 1, "s": -1}),
    "mm2": ("LengthVariance", "LengthVariance", 1e-6, {"m": 2}),
    "mm2/s": ("LengthVarianceRate", "LengthVarianceRate", 1e-6, {"m": 2, "s": -1}),
    "mm2/s2": ("VelocityVariance", "VelocityVariance", 1e-6, {"m": 2, "s": -2}),
    "1/mm": ("PerLength", "PerLength", 1e3, {"m": -1}),
    "1/mm2": ("PerArea", "PerArea", 1e6, {"m": -2}),
    "1/s": ("Rate", "Rate", 1.0, {"s": -1}),
    "s": ("Time", "Time", 1.0, {"s": 1}),
    "Hz": ("Frequency", "Frequency", 1.0, {"s": -1}),
    "Hz2": ("FrequencyVariance", "FrequencyVariance", 1.0, {"s": -2}),
    "Hz2/s": ("FrequencyVarianceRate", "FrequencyVarianceRate", 1.0, {"s": -3}),
    "rad/s": ("AngularVelocity", "AngularVelocity", 1.0, {"rad": 1, "s": -1}),
    "rad2/s": ("PhaseVarianceRate", "PhaseVarianceRate", 1.0, {"rad": 2, "s": -1}),
    "deg": ("Angle", "Angle", math.pi / 180.0, {"rad": 1}),
    "1": ("Dimensionless", "Dimensionless", 1.0, {}),
}


def check_unit(name: str, unit: str) -> None:
    """Raise ValueError when a variable's unit has no definition here."""
    if unit not in UNITS:
        raise ValueError(f"variable '{name}': unit '{unit}' has no definition")


def complete(root: Element, units: dict[str, str], output_indices: list[int],
             initial_dependencies: list[int] = (), enumerations: Mapping[str, Enumeration] | None = None,
             bounds: Mapping[str, tuple] | None = None) -> Element:
    """Add the unit and type definitions, each Real's unit and declared type, the enumerated
    variables' types (`enumerations`: variable name -> Enumeration), the bounds (`bounds`:
    variable name -> (min, max), None for no bound), no direct feedthrough on the Outputs, and
    the InitialUnknowns (the outputs, by their 1-based index, each depending on the knowns at
    `initial_dependencies`) to pythonfmu's model description."""
    _add_unit_definitions(root, units)
    _add_units_to_variables(root, units)
    add_bounds(root.find("ModelVariables"), bounds or {})
    _add_enumerations(root, enumerations or {})
    _declare_no_feedthrough(root)
    _add_initial_unknowns(root, output_indices, initial_dependencies)
    return root


def _add_unit_definitions(root: Element, units: dict[str, str]) -> None:
    used = sorted(set(units.values()), key=list(UNITS).index)
    if not used:
        return
    position = list(root).index(root.find("CoSimulation")) + 1
    unit_defs = Element("UnitDefinitions")
    type_defs = Element("TypeDefinitions")
    for unit in used:
        type_name, quantity, factor, exponents = UNITS[unit]
        unit_node = SubElement(unit_defs, "Unit", name=unit)
        base = {k: str(v) for k, v in exponents.items()}
        if factor != 1.0:
            base["factor"] = repr(factor)
        SubElement(unit_node, "BaseUnit", base)
        simple = SubElement(type_defs, "SimpleType", name=type_name)
        SubElement(simple, "Real", quantity=quantity, unit=unit)
    root.insert(position, unit_defs)
    root.insert(position + 1, type_defs)


def _add_units_to_variables(root: Element, units: dict[str, str]) -> None:
    for node in root.find("ModelVariables"):
        unit = units.get(node.get("name"))
        real = node.find("Real")
        if unit and real is not None:
            real.set("declaredType", UNITS[unit][0])
            real.set("unit", unit)


def add_bounds(variables: Element, bounds: Mapping[str, tuple]) -> None:
    """Set `min` and `max` on the type element of each variable in `bounds` (FMI 2.0's
    ScalarVariable/Real, FMI 3.0's Float64 or Int32 itself)."""
    for node in variables:
        found = bounds.get(node.get("name"))
        if found is None:
            continue
        typed = node if node.tag != "ScalarVariable" else next(iter(node))
        for attribute, value in zip(("min", "max"), found):
            if value is not None:
                typed.set(attribute, repr(value) if isinstance(value, float) else str(value))


def _add_enumerations(root: Element, enumerations: Mapping[str, Enumeration]) -> None:
    if not enumerations:
        return
    type_defs = root.find("TypeDefinitions")
    if type_defs is None:
        type_defs = Element("TypeDefinitions")
        root.insert(list(root).index(root.find("CoSimulation")) + 1, type_defs)
    declared: set[str] = set()
    for declared_type in enumerations.values():
        if declared_type.name not in declared:
            declared.add(declared_type.name)
            simple = SubElement(type_defs, "SimpleType", name=declared_type.name)
            items = SubElement(simple, "Enumeration")
            for name, value, description in declared_type.items:
                SubElement(items, "Item", name=name, value=str(value), description=description)
    for node in root.find("ModelVariables"):
        declared_type = enumerations.get(node.get("name"))
        if declared_type is not None:
            integer = node.find("Integer")
            if integer is None:
                raise ValueError(f"variable '{node.get('name')}': an enumeration must be registered as an Integer")
            integer.tag = "Enumeration"
            integer.set("declaredType", declared_type.name)


def _declare_no_feedthrough(root: Element) -> None:
    outputs = root.find("ModelStructure/Outputs")
    for unknown in outputs if outputs is not None else ():
        unknown.set("dependencies", "")


def _add_initial_unknowns(root: Element, output_indices: list[int], dependencies: list[int]) -> None:
    if not output_indices:
        return
    initial = SubElement(root.find("ModelStructure"), "InitialUnknowns")
    listed = " ".join(map(str, sorted(set(dependencies))))  # FMI: ascending indices
    for index in output_indices:
        SubElement(initial, "Unknown", index=str(index), dependencies=listed)
