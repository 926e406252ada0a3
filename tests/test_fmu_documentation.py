"""Each FMU documents itself (fmu_common/documentation.py): its page lists every variable with
its unit and range, its picture and licences travel with it, and its model description says
its version, author, copyright and licence, from the project's metadata."""
from __future__ import annotations

import re
import struct
import tomllib
import zipfile
from html.parser import HTMLParser
from pathlib import Path
from xml.etree import ElementTree

import pytest

from fmu_common.documentation import ABOUT, DESCRIPTION, project_metadata, with_attributes
from fmu_common.parameters import range_text

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ("documentation/index.html", "documentation/model.png", "model.png", "documentation/licenses/license.txt")


class Rows(HTMLParser):
    """The text of every table row of a page, cell by cell, and every URL it refers to."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self.references: list[str] = []
        self.tags: set[str] = set()
        self.in_cell = False

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        self.references += [value for name, value in attrs if name in ("src", "href")]
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self.rows[-1].append("")
            self.in_cell = True

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.in_cell = False

    def handle_data(self, data):
        if self.in_cell:
            self.rows[-1][-1] += data


def read(fmu: Path, name: str) -> bytes:
    with zipfile.ZipFile(fmu) as archive:
        return archive.read(name)


@pytest.fixture(params=["plant", "estimator"])
def fmu(request) -> Path:
    return request.getfixturevalue(f"{request.param}_fmu")


def test_the_fmu_carries_its_page_picture_and_licences(fmu):
    with zipfile.ZipFile(fmu) as archive:
        assert set(ENTRIES) <= set(archive.namelist())
    picture = read(fmu, "documentation/model.png")
    assert picture[:8] == b"\x89PNG\r\n\x1a\n" and picture == read(fmu, "model.png")
    width, height = struct.unpack(">II", picture[16:24])
    assert 300 <= width <= 1000 and 200 <= height <= 1000, (width, height)
    licence = read(fmu, "documentation/licenses/license.txt").decode()
    assert (ROOT / "LICENSE").read_text() in licence and "MIT License" in licence
    for carried in re.findall(r"^  (\S+\.txt)$", licence, re.MULTILINE):
        assert read(fmu, f"documentation/licenses/{carried}")


def test_the_page_lists_every_model_variable_with_its_unit_and_range(fmu):
    page = Rows()
    page.feed(read(fmu, "documentation/index.html").decode())
    rows = {row[0]: row for row in page.rows if len(row) == 8 and row[0] != "name"}
    root = ElementTree.fromstring(read(fmu, DESCRIPTION))
    variables = root.findall("ModelVariables/ScalarVariable")
    assert len(rows) == len(variables) > 100
    for variable in variables:
        typed = variable[0]
        name, causality, _, kind, unit, shown, _, description = rows[variable.get("name")]
        assert (causality, kind, unit, description) == (variable.get("causality"), typed.tag, typed.get("unit") or "",
                                                       variable.get("description")), name
        low, high = typed.get("min"), typed.get("max")
        if low or high:
            assert shown == range_text(float(low or "-inf"), float(high or "inf")), name
    assert rows["cardiac.frequency" if "Plant" in fmu.name else "noise_preset"][5] in ("(0, 5]", "[0, 1]")
    assert page.references == ["model.png"] and not page.tags & {"script", "link", "iframe", "object"}


def test_the_model_description_says_version_author_copyright_and_licence_from_the_project(fmu):
    root = ElementTree.fromstring(read(fmu, DESCRIPTION))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert root.get("version") == project["version"]
    assert root.get("author") == project["authors"][0]["name"]
    assert root.get("license") == project["license"]["text"] == "MIT"
    assert root.get("copyright") == next(line for line in (ROOT / "LICENSE").read_text().splitlines()
                                         if line.startswith("Copyright"))


def test_setting_the_attributes_changes_the_root_start_tag_alone(plant_fmu):
    description = read(plant_fmu, DESCRIPTION)
    about = {name: f"{name} <&\"'>" if name != "author" else "a \"b\"" for name in ABOUT}
    changed = with_attributes(description, about)
    root = ElementTree.fromstring(changed)
    assert {name: root.get(name) for name in ABOUT} == about
    assert root.get("guid") == ElementTree.fromstring(description).get("guid")
    head = description.index(b">", description.index(b"<fmiModelDescription")) + 1
    assert changed.endswith(description[head:])
    assert with_attributes(changed, project_metadata("plant_fmu")) == with_attributes(description, project_metadata("plant_fmu"))


def test_the_shim_keeps_the_documented_guid(plant_fmu):
    root = ElementTree.fromstring(read(plant_fmu, DESCRIPTION))
    assert root.get("guid") in read(plant_fmu, "documentation/index.html").decode()


def test_the_project_is_mit_licensed_and_its_shipped_data_allow_it():
    licence = (ROOT / "LICENSE").read_text()
    assert licence.startswith("MIT License\n") and "Permission is hereby granted, free of charge" in licence
    for notice in (ROOT / "orchestration/runs/data").glob("LICENSE-*"):
        assert notice.read_text().startswith("MIT License\n"), notice.name


def test_the_fmi3_twins_document_themselves(tmp_path):
    from orchestration.cli import main

    assert main(["build", "--out", str(tmp_path), "--fmi", "3"]) == 0
    for fmu in (tmp_path / "fmi3").glob("*.fmu"):
        with zipfile.ZipFile(fmu) as archive:
            assert set(ENTRIES) <= set(archive.namelist())
            root = ElementTree.fromstring(archive.read(DESCRIPTION))
            page = archive.read("documentation/index.html").decode()
        assert all(root.get(name) for name in ABOUT)
        assert all(f"<code>{v.get('name')}</code>" in page for v in root.find("ModelVariables"))


def test_the_installed_metadata_says_what_pyproject_says(monkeypatch, tmp_path):
    from types import SimpleNamespace

    from fmu_common import documentation

    from_source = project_metadata("plant_fmu")
    (tmp_path / "plant_fmu").mkdir()  # a package folder with no pyproject.toml beside it: an installed one
    monkeypatch.setattr(documentation.importlib.util, "find_spec",
                        lambda name: SimpleNamespace(origin=str(tmp_path / "plant_fmu" / "__init__.py")))
    assert project_metadata("plant_fmu") == from_source
