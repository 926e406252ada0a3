"""The docs stay true to the tree: generated tables equal what `python docs/tables.py` makes
from the committed JSON, the architecture diagram's signals are the interface files'
connections, every path and link the docs name exists, and the README's test command is CI's."""
import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest

from estimator_fmu import interface as estimator
from plant_fmu import interface as plant

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
# pages that other branches add; a link to one is checked once the page exists
PENDING = {"hosts.md", "fmu-state.md", "bad-input.md"}
FOLDERS = ("plant_fmu", "estimator_fmu", "fmu_common", "orchestration", "tests", "benchmarks", "docs")


def _tables():
    spec = importlib.util.spec_from_file_location("docs_tables", DOCS / "tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tables = _tables()


def test_every_generated_region_is_what_the_committed_json_gives():
    assert tables.stale() == [], "run python docs/tables.py and commit the pages"


def test_a_hand_edited_table_is_found(tmp_path):
    for page in PAGES:
        shutil.copy(page, tmp_path / page.name)
    page = tmp_path / "validation.md"
    text = page.read_text()
    region = tables.REGION.search(text, text.index("<!-- begin table: estimator_accuracy"))
    edited = text[:region.start(3)] + region.group(3).replace("| 1.59 |", "| 1.58 |", 1) + text[region.end(3):]
    assert edited != text
    page.write_text(edited)
    assert tables.stale(tmp_path) == ["validation.md"]


def test_a_changed_result_changes_its_table(tmp_path):
    results = tmp_path / "results"
    shutil.copytree(tables.RESULTS, results)
    record = json.loads((results / "estimator_cost.json").read_text())
    record["us_per_step"]["block"] = 12345.6
    (results / "estimator_cost.json").write_text(json.dumps(record))
    assert "| `block` | 12345.6 |" in tables.estimator_cost(results)
    assert "benchmarks.md" in tables.stale(DOCS, results)


def test_every_region_is_closed_and_named_after_a_table():
    for page in PAGES:
        text = page.read_text()
        begins = re.findall(r"<!-- begin table: ([\w-]+) -->", text)
        assert len(begins) == text.count("<!-- end table -->") == len(tables.REGION.findall(text)), page.name
        assert set(begins) <= set(tables.TABLES), page.name


def test_the_sweep_table_reads_the_benchmarks_record(tmp_path):
    record = {"scaling_runs": 20, "scaling_seconds": {"1": [10.3, 10.1], "2": [5.2, 5.0]},
              "startup_seconds": {"1": 2.2, "2": 1.7}, "full_runs": 1000, "full_seconds": 224.4, "cpus": 2,
              "speedup": 2.05, "speedup_rounds": [2.05, 1.95], "tables_identical": True, "full_failed": 0}
    (tmp_path / "sweep_scaling.json").write_text(json.dumps(record))
    text = tables.sweep_scaling(tmp_path)
    assert "| 2 worker(s) | 20 | 5.1 | 0.255 | 235 | 1.7 |" in text
    assert "| full (2 workers) | 1000 | 224.4 | 0.224 | 267 | incl. |" in text


# --- the architecture diagram ------------------------------------------------------------------

def _diagram() -> str:
    text = (DOCS / "architecture.md").read_text()
    return re.search(r"```mermaid\n(.*?)```", text, re.S).group(1)


def _edge(source: str, target: str) -> set[str]:
    label = re.search(rf'^\s*{source} -->\|"(.*?)"\| {target}\s*$', _diagram(), re.M).group(1)
    return {name for name in re.split(r",|<br/>|\s", label) if name}


def _connected(inputs, outputs) -> set[str]:
    return {v.name for v in inputs} & {v.name for v in outputs}


def test_the_diagram_shows_every_signal_from_the_plant_to_the_estimator():
    assert _edge("PF", "EF") == _connected(estimator.INPUTS, plant.OUTPUTS)


def test_the_diagram_shows_every_signal_from_the_estimator_to_the_plant():
    assert _edge("EF", "PF") == _connected(plant.INPUTS, estimator.OUTPUTS)


def test_every_module_the_diagram_names_exists():
    modules = {p.name for folder in FOLDERS for p in (ROOT / folder).rglob("*.py")}
    named = set(re.findall(r"[\w]+\.py\b", _diagram()))
    assert named and named - modules == set()


# --- paths, links, commands ---------------------------------------------------------------------

PATH = re.compile(rf"(?<![\w/.])(?:{'|'.join(FOLDERS)})/[\w./*-]*")


@pytest.mark.parametrize("page", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_every_path_the_page_names_exists(page):
    missing = []
    for path in set(PATH.findall(page.read_text())):
        path = path.rstrip(".")
        if Path(path).name in PENDING:
            continue
        if not (any(ROOT.glob(path)) if "*" in path else (ROOT / path).exists()):
            missing.append(path)
    assert missing == []


@pytest.mark.parametrize("page", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_every_link_leads_to_a_file_and_heading(page):
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
        if re.match(r"\w+://", target):
            continue
        file, _, anchor = target.partition("#")
        path = (page.parent / file) if file else page
        if not path.exists():
            if path.name not in PENDING:
                broken.append(target)
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(target)
    assert broken == []


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces as hyphens."""
    headings = re.findall(r"^#+ (.+)$", page.read_text(), re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_the_readme_test_command_is_what_ci_runs():
    blocks = re.findall(r"```sh\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    assert blocks[1] in (ROOT / ".ci" / "run").read_text().splitlines()
    assert blocks[0].endswith("pip install -e . && heartlander demo")
