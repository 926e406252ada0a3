"""The gait phases and status codes are FMI Enumerations: their types are in the model
description, hosts read the items' names, and the values a run records are items of their
type. They are Enumeration connectors of the system file, but of the copy libcosim runs
(orchestration.cosim.ssp says why)."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from fmpy import read_model_description

from estimator_fmu import interface as estimator_interface
from estimator_fmu.status import Status
from orchestration.analysis import metrics as m
from orchestration.cosim.fmi import enumeration_items
from orchestration.cosim.record import Record
from orchestration.cosim.ssp import NS, read_ssd, variant_copy, write_ssp
from orchestration.runs.simulation import simulate
from plant_fmu import interface as plant_interface
from plant_fmu.robot import GaitPhase

CASES = {"plant": (plant_interface, "truth.gait_phase", GaitPhase),
         "estimator": (estimator_interface, "status", Status)}


@pytest.mark.parametrize("which", list(CASES))
def test_the_model_description_declares_the_enumeration_with_its_items(which, request):
    interface, name, members = CASES[which]
    description = read_model_description(str(request.getfixturevalue(f"{which}_fmu")))
    variable = next(v for v in description.modelVariables if v.name == name)
    assert variable.type == "Enumeration" and variable.declaredType.name == members.__name__
    assert enumeration_items(description, name) == {member.name: int(member) for member in members}
    items = {item.name: item.description for item in variable.declaredType.items}
    assert all(items.values()), "every item is described"
    assert interface.ENUMERATIONS[name].items == tuple((n, int(members[n]), d) for n, d in items.items())


def test_a_variable_that_is_no_enumeration_has_no_items(plant_fmu):
    with pytest.raises(KeyError, match="truth.step_count"):
        enumeration_items(read_model_description(str(plant_fmu)), "truth.step_count")


def test_the_enumerations_are_enumeration_connectors_of_the_system_file_but_of_libcosims_copy(fmu_dir, tmp_path,
                                                                                              request):
    ssp = write_ssp(fmu_dir, tmp_path / "HeartLander.ssp")
    root = read_ssd(ssp)
    # libcosim 0.0.6's SSP parser aborts the host process on an ssc:Enumeration connector: its copy has none
    (tmp_path / "libcosim").mkdir()
    variant = read_ssd(variant_copy(ssp, "stepping", "libcosim", tmp_path / "libcosim"))
    assert variant.find(".//ssd:Connector/ssc:Enumeration", NS) is None
    for component, (_, name, members) in CASES.items():
        description = read_model_description(str(request.getfixturevalue(f"{component}_fmu")))
        connector = root.find(f".//ssd:Component[@name='{component}']/ssd:Connectors/ssd:Connector[@name='{name}']", NS)
        assert connector.get("kind") == "output" and connector[0].get("name") == members.__name__
        items = root.find(f"ssd:Enumerations/ssc:Enumeration[@name='{members.__name__}']", NS)
        assert {i.get("name"): int(i.get("value")) for i in items} == enumeration_items(description, name)
        others = {v.name for v in description.modelVariables
                  if v.causality in ("parameter", "input", "output") and v.type != "Enumeration"}
        connectors = variant.find(f".//ssd:Component[@name='{component}']/ssd:Connectors", NS)
        assert {c.get("name") for c in connectors.iterfind("ssd:Connector", NS)} == others


def test_a_run_records_only_items_of_the_types_and_the_master_names_them(plant_fmu, estimator_fmu, tmp_path):
    start = {"operator.start_time": 2.0, "operator.step_interval": 2.0, "operator.steps": 1}
    record = simulate(plant_fmu, estimator_fmu, 6.0, 0.01, plant_start=start)
    assert record.error is None
    phases = read_model_description(str(plant_fmu))
    gait = enumeration_items(phases, "truth.gait_phase")
    assert set(np.unique(record["truth.gait_phase"]).astype(int)) == set(gait.values()), "one step goes through all"
    status = enumeration_items(read_model_description(str(estimator_fmu)), "status")
    seen = set(np.unique(record["status"]).astype(int))
    assert seen <= set(status.values()) and {status["TRACKING"], status["STEPPING"]} <= seen
    assert record.enumerations == {"truth.gait_phase": gait, "status": status}, "the record carries the items"
    record.write_csv(tmp_path / "run.csv")
    again = Record.read_csv(tmp_path / "run.csv")
    assert again.enumerations == record.enumerations and again.columns == record.columns
    np.testing.assert_array_equal(again["truth.gait_phase"], record["truth.gait_phase"])
    with open(tmp_path / "run.csv", newline="") as f:  # a plain CSV: one header line, numbers below
        header, *rows = list(csv.reader(f))
    assert len(header) == len(record.columns) and all(len(row) == len(header) for row in rows)
    np.testing.assert_array_equal(np.array(rows, dtype=float), again.data)
    assert list(m.onsets(m.extending(record))) == [int(np.argmax(record["truth.gait_phase"] == gait["EXTEND"]))]


def test_the_unrecorded_items_are_the_plants(plant_fmu):
    # a table without items (the shipped recorded CSVs) is read with these: they must still hold
    declared = enumeration_items(read_model_description(str(plant_fmu)), m.GAIT_PHASE)
    for name, value in m.UNRECORDED_ITEMS[m.GAIT_PHASE].items():
        assert declared[name] == value, f"{m.GAIT_PHASE} renumbered {name}: tables without items would misread it"
