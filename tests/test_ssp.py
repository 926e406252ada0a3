"""HeartLander.ssp: schema-valid SSP 1.0, connectors with units and Enumerations, the master's
connections, one .ssv parameter set per shipped scenario bound once, and the per-host variants."""
from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy.ssp.ssd as fmpy_ssd
import pytest
from fmpy import read_model_description
from lxml import etree

from estimator_fmu.interface import EVENT_INPUTS
from orchestration.cli import main
from orchestration.cosim.ssp import (
    DEFAULT_SET,
    NS,
    SSD_NAME,
    default_set,
    parameter_set_names,
    read_parameter_set,
    read_ssd,
    variant_copy,
    write_ssp,
)
from orchestration.runs.scenarios import load, shipped

COMPONENTS = {"plant": "HeartLanderPlant.fmu", "estimator": "HeartLanderEstimator.fmu"}


@pytest.fixture(scope="module")
def ssp(fmu_dir, tmp_path_factory) -> Path:
    return write_ssp(fmu_dir, tmp_path_factory.mktemp("ssp") / "HeartLander.ssp")


@pytest.fixture(scope="module")
def ssd(ssp) -> etree._Element:
    return read_ssd(ssp)


@pytest.fixture(scope="module")
def variables(fmu_dir) -> dict[str, dict]:
    return {name: {v.name: v for v in read_model_description(str(fmu_dir / file)).modelVariables}
            for name, file in COMPONENTS.items()}


def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(file=str(Path(fmpy_ssd.__file__).parent / "schema" / name))


def _components(ssd) -> dict[str, etree._Element]:
    return {c.get("name"): c for c in ssd.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}


def _connectors(component) -> dict[str, tuple[str, str]]:
    return {c.get("name"): (c.get("kind"), etree.QName(c[0]).localname)
            for c in component.iterfind("ssd:Connectors/ssd:Connector", NS)}


def test_validates_against_the_ssp_1_0_schema_fmpy_ships(ssp, ssd):
    schema = _schema("SystemStructureDescription.xsd")
    assert schema.validate(ssd), schema.error_log
    fmpy_ssd.read_ssd(str(ssp), validate=True)  # fmpy's own reader and validation


def _ssv(ssp, name) -> etree._Element:
    with zipfile.ZipFile(ssp) as archive:
        return etree.fromstring(archive.read(f"resources/{name}.ssv"))


def test_every_parameter_set_validates_against_the_parameter_values_schema(ssp):
    schema = _schema("SystemStructureParameterValues.xsd")
    assert parameter_set_names(ssp) == shipped("closed-loop")
    for name in parameter_set_names(ssp):
        document = _ssv(ssp, name)
        assert schema.validate(document), (name, schema.error_log)
        assert document.get("name") == name


def test_archive_holds_the_ssd_both_fmus_unchanged_and_one_ssv_per_scenario(ssp, fmu_dir, ssd):
    with zipfile.ZipFile(ssp) as archive:
        assert set(archive.namelist()) == {SSD_NAME, *(f"resources/{f}" for f in COMPONENTS.values()),
                                           *(f"resources/{n}.ssv" for n in shipped("closed-loop"))}
        for file in COMPONENTS.values():
            assert archive.read(f"resources/{file}") == (fmu_dir / file).read_bytes()
    for name, component in _components(ssd).items():
        assert component.get("source") == f"resources/{COMPONENTS[name]}"
        assert component.get("type") == "application/x-fmu-sharedlibrary"


def test_every_parameter_input_and_output_is_a_connector_with_its_kind_type_and_unit(ssd, variables):
    components = _components(ssd)
    assert set(components) == set(COMPONENTS)
    for name, component in components.items():
        expected = {v.name: (v.causality, v.type) for v in variables[name].values()
                    if v.causality in ("parameter", "input", "output")}
        assert _connectors(component) == expected
        for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
            variable = variables[name][connector.get("name")]
            typed = connector[0]
            if variable.type == "Real":
                assert typed.get("unit") == (variable.unit or None), connector.get("name")
            if variable.type == "Enumeration":
                assert typed.get("name") == variable.declaredType.name
    kinds = {n: _connectors(components["estimator"])[n] for n in ("status", "tracker.x", "synchronize")}
    assert kinds == {"status": ("output", "Enumeration"), "tracker.x": ("input", "Real"),
                     "synchronize": ("parameter", "Boolean")}
    assert _connectors(components["plant"])["truth.gait_phase"] == ("output", "Enumeration")


def test_units_and_enumerations_are_defined_as_the_fmus_define_them(ssd, variables):
    units = {u.get("name"): u.find("ssc:BaseUnit", NS) for u in ssd.iterfind("ssd:Units/ssc:Unit", NS)}
    used = {c.get("unit") for c in ssd.iterfind(".//ssd:Connector/ssc:Real", NS) if c.get("unit")}
    assert used and set(units) == used  # every unit a connector names, and no other
    assert units["mm"].get("m") == "1" and float(units["mm"].get("factor")) == 0.001
    assert units["Hz"].get("s") == "-1" and units["Hz"].get("factor") is None
    enumerations = {e.get("name"): {i.get("name"): int(i.get("value")) for i in e.iterfind("ssc:Item", NS)}
                    for e in ssd.iterfind("ssd:Enumerations/ssc:Enumeration", NS)}
    for component, name in (("plant", "truth.gait_phase"), ("estimator", "status")):
        declared = variables[component][name].declaredType
        assert enumerations[declared.name] == {i.name: int(i.value) for i in declared.items}
    assert enumerations["GaitPhase"]["ATTACH_BACK"] == 6 and enumerations["Status"]["COASTING"] == 6


def test_every_closed_loop_connection_is_present_and_well_typed(ssd, variables):
    plant, estimator = variables["plant"], variables["estimator"]
    expected = {("plant", n, "estimator", n) for n, v in estimator.items()
                if v.causality == "input" and n in plant and plant[n].causality == "output"}
    expected.add(("estimator", "step_command", "plant", "step_command"))
    unsourced = {n for n, v in estimator.items() if v.causality == "input" and n not in plant}
    assert unsourced <= set(EVENT_INPUTS), "every estimator input but the patient's events comes from the plant"
    assert len(expected) == 1 + sum(v.causality == "input" for v in estimator.values()) - len(unsourced)
    found = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in ssd.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert len(found) == len(set(found)) and set(found) == expected
    connectors = {name: _connectors(c) for name, c in _components(ssd).items()}
    for start, start_connector, end, end_connector in found:
        start_kind, start_type = connectors[start][start_connector]
        end_kind, end_type = connectors[end][end_connector]
        assert (start_kind, end_kind) == ("output", "input")
        assert start_type == end_type == variables[end][end_connector].type
    kinds = {n: connectors["estimator"][n][1] for n in ("suction.front", "suction.back", "step_request", "tracker.x")}
    assert kinds == {"suction.front": "Boolean", "suction.back": "Boolean", "step_request": "Boolean", "tracker.x": "Real"}


def test_every_shipped_scenario_has_a_parameter_set_with_its_start_values(ssp, variables):
    for name in shipped("closed-loop"):
        scenario = load(name)
        found = read_parameter_set(ssp, name)
        # the robot moves only on step_command by default: nothing to switch off in the sets
        assert {k: v for k, (_, v) in found["plant"].items()} == scenario.start_values("plant")
        assert {k: v for k, (_, v) in found.get("estimator", {}).items()} == scenario.start_values("estimator")
        assert found["plant"]["seed"] == ("Integer", scenario.seed)
        for component, values in found.items():
            for key, (kind, _) in values.items():
                assert variables[component][key].causality == "parameter" and variables[component][key].type == kind
    assert read_parameter_set(ssp, "stepping")["plant"]["operator.steps"] == ("Integer", 2)
    assert variables["plant"]["operator.direct"].start in (False, "false")
    assert read_parameter_set(ssp, "stepping")["estimator"] == {"synchronize": ("Boolean", False)}
    names = [p.get("name") for p in _ssv(ssp, "stepping").iterfind("ssv:Parameters/ssv:Parameter", NS)]
    assert "plant.seed" in names and "estimator.synchronize" in names  # hierarchical: element.connector
    with pytest.raises(KeyError, match="no parameter set named 'nosuch'"):
        read_parameter_set(ssp, "nosuch")


def test_one_parameter_binding_on_the_system_to_the_default_set(ssd, ssp):
    bindings = ssd.findall(".//ssd:ParameterBinding", NS)
    assert len(bindings) == 1 and bindings[0].getparent().getparent().tag == f"{{{NS['ssd']}}}System"
    assert bindings[0].get("source") == f"resources/{DEFAULT_SET}.ssv" and default_set(ssp) == DEFAULT_SET
    assert not ssd.findall(".//ssd:ParameterValues", NS)  # no inline sets for a tool to mix


def test_default_experiment_with_the_step_size_libcosim_reads(ssd, variables):
    experiment = ssd.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == 30.0
    annotation = experiment.find("ssd:Annotations/ssc:Annotation", NS)
    assert annotation.get("type") == "com.opensimulationplatform"
    algorithm = annotation.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(algorithm.get("baseStepSize")) == 0.01


def test_the_fmus_declare_the_step_that_ssp_1_0_has_no_attribute_for(fmu_dir):
    for file in COMPONENTS.values():
        experiment = read_model_description(str(fmu_dir / file)).defaultExperiment
        assert float(experiment.stepSize) == 0.01 and float(experiment.stopTime) == 30.0


@pytest.mark.parametrize("host", ["libcosim", "ecos"])
def test_a_host_variant_binds_the_chosen_set_on_each_component(ssp, tmp_path, host):
    variant = read_ssd(variant_copy(ssp, "porcine", host, tmp_path))
    assert variant.find("ssd:System/ssd:ParameterBindings", NS) is None
    chosen = read_parameter_set(ssp, "porcine")
    for component in _components(variant).values():
        sets = component.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS)
        assert [s.get("name") for s in sets] == ["porcine"]
        names = {p.get("name") for p in sets[0].iterfind("ssv:Parameters/ssv:Parameter", NS)}
        assert names == set(chosen.get(component.get("name"), {}))  # bare names, as these hosts match them
        has_enumerations = component.find("ssd:Connectors/ssd:Connector/ssc:Enumeration", NS) is not None
        assert has_enumerations == (host == "ecos")  # libcosim 0.0.6 aborts on one
    assert _schema("SystemStructureDescription.xsd").validate(variant)


def test_prefixes_are_the_ones_libcosim_and_ecos_match_literally(ssp):
    with zipfile.ZipFile(ssp) as archive:
        text = archive.read(SSD_NAME).decode()
    for tag in ("<ssd:SystemStructureDescription", "<ssd:Component", '<ssc:Real unit="mm"/>', "<ssc:Boolean/>",
                "<ssd:ParameterBinding", "<ssc:Annotation", "<osp:FixedStepAlgorithm"):
        assert tag in text


def test_missing_fmu_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="HeartLanderPlant.fmu"):
        write_ssp(tmp_path, tmp_path / "x.ssp")


def test_build_writes_the_ssp_beside_the_fmus(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "HeartLander.ssp").exists()
    assert f"wrote {tmp_path / 'HeartLander.ssp'}" in capsys.readouterr().out
    fmpy_ssd.read_ssd(str(tmp_path / "HeartLander.ssp"), validate=True)
