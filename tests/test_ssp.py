"""HeartLander.ssp: schema-valid SSP 1.0, the master's connections, a parameter set per shipped scenario."""
from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy.ssp.ssd as fmpy_ssd
import pytest
from fmpy import read_model_description
from lxml import etree

from estimator_fmu.interface import EVENT_INPUTS
from orchestration.cli import main
from orchestration.cosim.ssp import NS, SSD_NAME, read_parameter_set, read_ssd, write_ssp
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


def test_inline_parameter_sets_validate_against_the_parameter_values_schema(ssd):
    # The SSD schema takes ParameterValues' content laxly: check each ParameterSet by itself.
    schema = _schema("SystemStructureParameterValues.xsd")
    sets = list(ssd.iterfind(".//ssd:ParameterValues/ssv:ParameterSet", NS))
    assert len(sets) == 2 * len(shipped("closed-loop"))
    for parameter_set in sets:
        alone = etree.fromstring(etree.tostring(parameter_set))
        assert schema.validate(alone), (parameter_set.get("name"), schema.error_log)


def test_archive_holds_the_ssd_and_both_fmus_unchanged(ssp, fmu_dir, ssd):
    with zipfile.ZipFile(ssp) as archive:
        assert set(archive.namelist()) == {SSD_NAME, *(f"resources/{f}" for f in COMPONENTS.values())}
        for file in COMPONENTS.values():
            assert archive.read(f"resources/{file}") == (fmu_dir / file).read_bytes()
    for name, component in _components(ssd).items():
        assert component.get("source") == f"resources/{COMPONENTS[name]}"
        assert component.get("type") == "application/x-fmu-sharedlibrary"


def test_every_input_and_output_but_the_enumerations_is_a_connector_with_its_kind_and_type(ssd, variables):
    components = _components(ssd)
    assert set(components) == set(COMPONENTS)
    for name, component in components.items():
        expected = {v.name: (v.causality, v.type) for v in variables[name].values()
                    if v.causality in ("input", "output") and v.type != "Enumeration"}
        assert _connectors(component) == expected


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


def test_bindings_are_on_both_components_in_the_same_order(ssd):
    # libcosim applies each component's first set: the sets must line up across components.
    orders = [[s.get("name") for s in c.iterfind("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                                                  "ssv:ParameterSet", NS)] for c in _components(ssd).values()]
    assert orders == [shipped("closed-loop"), shipped("closed-loop")]


def test_default_experiment_with_the_step_size_libcosim_reads(ssd):
    experiment = ssd.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == 30.0
    annotation = experiment.find("ssd:Annotations/ssc:Annotation", NS)
    assert annotation.get("type") == "com.opensimulationplatform"
    algorithm = annotation.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(algorithm.get("baseStepSize")) == 0.01


def test_prefixes_are_the_ones_libcosim_and_ecos_match_literally(ssp):
    with zipfile.ZipFile(ssp) as archive:
        text = archive.read(SSD_NAME).decode()
    for tag in ("<ssd:SystemStructureDescription", "<ssd:Component", "<ssc:Real/>", "<ssv:ParameterSet",
                "<ssc:Annotation", "<osp:FixedStepAlgorithm"):
        assert tag in text


def test_missing_fmu_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="HeartLanderPlant.fmu"):
        write_ssp(tmp_path, tmp_path / "x.ssp")


def test_build_writes_the_ssp_beside_the_fmus(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "HeartLander.ssp").exists()
    assert f"wrote {tmp_path / 'HeartLander.ssp'}" in capsys.readouterr().out
    fmpy_ssd.read_ssd(str(tmp_path / "HeartLander.ssp"), validate=True)
