"""The HTML report and its summary table, built from short real runs."""
from __future__ import annotations

import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest
from browser import Page, find_chromium

from orchestration.analysis import report
from orchestration.analysis.metric_table import declared
from orchestration.analysis.results import read_summary
from orchestration.runs.runner import run_scenario
from orchestration.runs.scenarios import Scenario

TRIAL = {"operator.step_interval": 2.0, "operator.steps": 15, "operator.start_time": 3.0, "robot.turn_angle": 20.0}
SCENARIOS = [
    Scenario(name="stationary", description="still robot", duration=12.0),
    Scenario(name="stepping", description="two steps and a slip", duration=20.0,
             plant={"operator.start_time": 10.0, "operator.step_interval": 6.0, "operator.steps": 2, "slip.time": 15.0},
             estimator={"synchronize": False}),
    Scenario(name="sync-trial", description="synchronized steps", duration=60.0, plant=TRIAL,
             estimator={"synchronize": True}),
    Scenario(name="unsync-trial", description="unsynchronized steps", duration=60.0, plant=TRIAL,
             estimator={"synchronize": False}),
]
FIGURES = 6  # Figs. 2 and 3 (stationary), 4-6 (stepping), 7 (both trials)
PNG = "data:image/png;base64,"


def images(page: str) -> int:
    """The PNGs embedded as images."""
    return len(re.findall(r'<img[^>]*\bsrc="' + re.escape(PNG), page))


@pytest.fixture(scope="module")
def run_dir(fmu_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    for scenario in SCENARIOS:
        run_scenario(scenario, fmu_dir, out, show_progress=False)
    return out


@pytest.fixture(scope="module")
def page(run_dir) -> str:
    return report.write_report(run_dir).read_text(encoding="utf-8")


def table_rows(table: str) -> dict[str, tuple[str, ...]]:
    """A table's rows: label -> its numbers."""
    return {row[0]: tuple(row[1:]) for row in (re.findall(r"<td[^>]*>(.*?)</td>", tr) for tr in
                                                 re.findall(r"<tr>(.*?)</tr>", table)) if row}


def summary_table(page: str) -> dict[str, tuple[str, ...]]:
    """The first table's rows: label -> (paper, the paper's filter here, ours)."""
    return table_rows(page.split("<table>", 1)[1].split("</table>", 1)[0])


def test_the_report_embeds_every_figure_and_writes_the_pngs(run_dir, page):
    assert (run_dir / "report.html").exists()
    assert images(page) == FIGURES
    assert len(list((run_dir / "figures").glob("*.png"))) == FIGURES


def test_the_report_is_self_contained(page):
    """Nothing loaded from elsewhere: no linked style sheet, every script inline, every image a data URI."""
    assert "<link" not in page and "@import" not in page
    assert re.findall(r"<script[^>]*\bsrc=", page) == []
    assert all(src.startswith(PNG) for src in re.findall(r'<img[^>]*\bsrc="([^"]*)"', page))
    assert page.count("<script>") == 1 + FIGURES, "plotly.js once, then one script per figure"
    assert page.count('class="plotly-graph-div"') == FIGURES


def test_the_contents_link_every_section_and_each_run_s_files(run_dir, page):
    contents = page.split('<nav id="contents">', 1)[1].split("</nav>", 1)[0]
    anchors = re.findall(r'<a href="#([^"]+)">', contents)
    assert anchors == ["paper", "trials", *(scenario.name for scenario in SCENARIOS)]
    for anchor in anchors:
        assert f'id="{anchor}"' in page
    for scenario in SCENARIOS:
        for suffix in (".json", ".csv"):
            assert f'href="{scenario.name}{suffix}"' in contents and (run_dir / f"{scenario.name}{suffix}").exists()
    for png in (run_dir / "figures").glob("*.png"):
        assert f'href="figures/{png.name}"' in page
    figure_links = re.findall(r'<a class="file" href="#([^"]+)">Fig\. \d</a>', contents)
    assert len(figure_links) == FIGURES and all(f'<figure id="{anchor}"' in page for anchor in figure_links)


def test_metric_rows_have_their_units_in_one_form(page):
    stationary = page.split('<h2 id="stationary">', 1)[1].split("</table>", 1)[0]
    labels = re.findall(r'<td><span title="([^:"]+): [^"]*">([^<]*)</span></td>', stationary)
    assert ("resp_phase_error", "respiration phase error [% of cycle]") in labels
    assert ("resp_phase_error_motion", "respiration phase error against the motion phase [% of cycle]") in labels
    for name, label in labels:
        assert label == declared(name).heading


def test_the_summary_table_shows_the_run_metrics_and_the_papers(run_dir, page):
    rows = summary_table(page)
    for scenario in ("stationary", "stepping", "sync-trial", "unsync-trial"):
        for metric in report.summary_metrics(scenario):
            value = read_summary(run_dir / f"{scenario}.json")["metrics"][metric.name]
            paper, paper_filter, ours = rows[f"{metric.heading} ({scenario})"]
            assert paper_filter == "–", "no paper's-filter run in the folder"
            assert float(ours) == pytest.approx(value * metric.scale, rel=0.01, abs=1e-9), metric.name
    for scenario in ("stationary", "stepping", "sync-trial", "unsync-trial"):
        factor = read_summary(run_dir / f"{scenario}.json")["real_time_factor"]
        assert float(rows[f"real-time factor ({scenario})"][2]) == pytest.approx(factor, rel=0.01)
    assert rows["respiration window share at onset [%] (sync-trial)"][0] == "94"
    assert rows["cardiac window share at onset [%] (sync-trial)"][0] == "77"
    assert rows["respiration window share at onset [%] (unsync-trial)"][0] == "35"
    assert rows["baseline min step lag [s] (stepping)"][0] == "0.6"
    assert rows["E settling to 1 mm [s] (stationary)"][0] == "2"
    assert rows["E RMS after 10 s [mm] (stationary)"][0] == "–"


def test_the_trials_stand_side_by_side_with_what_synchronizing_costs(run_dir, page):
    """The synchronized request waits for the windows, the unsynchronized one only the onset
    delay; the fewer steps a minute follow; the paper's words on the trade stand beside them."""
    section = page.split('<h2 id="trials">', 1)[1].split("</table>", 1)[0]
    assert re.findall(r"<th>(.*?)</th>", section) == ["metric", "sync-trial", "unsync-trial"]
    rows = table_rows(section)
    summaries = {name: read_summary(run_dir / f"{name}.json")["metrics"] for name in ("sync-trial", "unsync-trial")}
    for name in ("step_wait_mean_s", "step_wait_p95_s", "steps_per_minute", "cardiac_window_share"):
        metric = declared(name)
        assert [float(v) for v in rows[metric.heading]] == pytest.approx(
            [summaries[trial][name] * metric.scale for trial in ("sync-trial", "unsync-trial")], rel=0.01)
    sync, unsync = summaries["sync-trial"], summaries["unsync-trial"]
    assert sync["step_wait_mean_s"] > 3 * unsync["step_wait_mean_s"] > 0.0
    assert unsync["step_wait_p95_s"] < 0.2, "unsynchronized: the command's onset delay alone"
    assert sync["steps_per_minute"] < unsync["steps_per_minute"]
    assert len(sync["step_waits_s"]) == sync["onsets"] <= sync["step_requests"]
    assert report.TRADE_TEXT in page.replace("&quot;", '"')


def test_each_scenario_has_its_section_with_its_description(page):
    for scenario in SCENARIOS:
        assert f'<h2 id="{scenario.name}">' in page
        assert scenario.description in page
    assert 'class="error"' not in page


def test_a_run_error_is_shown_in_red(run_dir, tmp_path):
    for suffix in (".csv", ".json"):
        shutil.copy(run_dir / f"stationary{suffix}", tmp_path / f"stationary{suffix}")
    summary = read_summary(tmp_path / "stationary.json")
    summary["error"] = "fmi2DoStep failed at t = 3.2 s <plant>"
    (tmp_path / "stationary.json").write_text(json.dumps(summary))
    page = report.write_report(tmp_path).read_text(encoding="utf-8")
    assert '<p class="error">Run error: fmi2DoStep failed at t = 3.2 s &lt;plant&gt;</p>' in page
    assert images(page) == 2  # Figs. 2 and 3 only


def test_summary_rows_of_hand_written_summaries(tmp_path):
    def write(name, metrics, factor):
        (tmp_path / f"{name}.json").write_text(json.dumps({"scenario": name, "real_time_factor": factor,
                                                           "error": None, "metrics": metrics}))
    write("stepping", {"ekf_max_step_lag_s": 0.0, "baseline_min_step_lag_s": 0.6866, "lag_ratio": 68.65,
                       "slip_recovery_s": None}, 47.78)
    write("unsync-trial", {"resp_window_share": 0.40667, "cardiac_window_share": 0.5, "step_wait_mean_s": 0.11,
                           "step_wait_p95_s": 0.12, "steps_per_minute": 19.9}, 1234.4)
    write("paper-stepping", {"ekf_max_step_lag_s": 0.004, "baseline_min_step_lag_s": 0.6866}, 9.5)
    assert report.summary_rows(tmp_path) == [
        ("EKF max step lag [s] (stepping)", "0", "4.00e-03", "0"),
        ("EKF failed steps (never half way) (stepping)", "–", "–", "–"),
        ("baseline min step lag [s] (stepping)", "0.6", "0.687", "0.687"),
        ("baseline / EKF lag ratio (stepping)", "–", "–", "68.7"),
        ("slip recovery to 1 mm [s] (stepping)", "–", "–", "–"),
        ("quaternion max error in a slip and the second after [deg] (stepping)", "–", "–", "–"),
        ("respiration window share at onset [%] (unsync-trial)", "35", "–", "40.7"),
        ("cardiac window share at onset [%] (unsync-trial)", "63", "–", "50"),
        ("respiration window share at onset, labelled from the track [%] (unsync-trial)", "35", "–", "–"),
        ("cardiac window share at onset, labelled from the track [%] (unsync-trial)", "63", "–", "–"),
        ("mean wait from request to onset [s] (unsync-trial)", "–", "–", "0.11"),
        ("95th-percentile wait from request to onset [s] (unsync-trial)", "–", "–", "0.12"),
        ("steps per minute [1/min] (unsync-trial)", "–", "–", "19.9"),
        ("real-time factor (stepping)", "–", "9.5", "47.8"),
        ("real-time factor (unsync-trial)", "–", "–", "1234"),
    ]


def test_format_table_aligns_the_columns():
    lines = report.format_table([("a metric", "2", "1.4", "1.5"), ("a longer metric", "–", "90", "100")]).splitlines()
    assert lines[0].split("  ")[0].strip() == "metric" and lines[0].endswith("paper's filter here  ours")
    assert len({len(line) for line in lines}) == 1
    assert lines[3].startswith("a longer metric") and lines[3].endswith("–                   90   100")


# --- in a real browser ----------------------------------------------------------------------------
needs_browser = pytest.mark.skipif(find_chromium() is None or importlib.util.find_spec("tornado") is None,
                                   reason="no Chromium installed (apt-get install chromium), or no tornado to drive it")
FIRST_PLOT = "document.querySelector('.plotly-graph-div')"


def _plot_area(browser: Page) -> list[float]:
    """The first figure scrolled into view; its first plot area's box (left, top, width, height)."""
    return browser.evaluate(f"""(() => {{ const d = {FIRST_PLOT}; d.scrollIntoView();
        const r = d.querySelector('.nsewdrag').getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; }})()""")


def _hover_text(browser: Page) -> str:
    return browser.evaluate(f"{FIRST_PLOT}.querySelector('.hoverlayer').textContent")


def _pause(browser: Page, ms: int = 400) -> None:
    browser.evaluate(f"new Promise(done => setTimeout(done, {ms}))")


@needs_browser
def test_the_report_loads_without_a_script_error_and_its_figures_answer_the_pointer(run_dir, page):
    with Page(run_dir / "report.html") as browser:
        drawn = browser.evaluate("[...document.querySelectorAll('.plotly-graph-div')]"
                                 ".filter(d => d._fullLayout && d.querySelector('svg.main-svg')).length")
        assert drawn == FIGURES
        left, top, width, height = _plot_area(browser)
        browser.mouse_move(left + width / 2, top + height / 2)
        _pause(browser)
        assert "tracker y (IS axis)" in _hover_text(browser), "the values under the pointer"
        before = browser.evaluate(f"{FIRST_PLOT}._fullLayout.xaxis.range")
        browser.drag((left + 0.4 * width, top + height / 2), (left + 0.6 * width, top + height / 2))
        _pause(browser)
        after = browser.evaluate(f"{FIRST_PLOT}._fullLayout.xaxis.range")
        span = before[1] - before[0]
        assert after[1] - after[0] == pytest.approx(0.2 * span, rel=0.1), (before, after)
        shown = ("[...document.querySelectorAll('figure.interactive')].map(f => "
                 "[getComputedStyle(f.querySelector('.plot')).display, getComputedStyle(f.querySelector('.static')).display])")
        assert browser.evaluate(shown) == [["block", "none"]] * FIGURES, "the plot on screen"
        browser.emulate_print()
        assert browser.evaluate(shown) == [["none", "block"]] * FIGURES, "the PNG in print"
        assert browser.errors == []


@needs_browser
def test_the_sweep_report_loads_without_a_script_error_with_only_panels_of_values(tmp_path):
    import pyarrow as pa

    from orchestration.sweeps import report as sweep_report
    from orchestration.sweeps.table import row_of
    rows = [row_of(i, {}, {"E_settling_1mm_s": 1.0 + 0.1 * i, "E_rms_mm": 0.2 + 0.01 * i, "onsets": 0}, 0.5 + i, None)
            for i in range(8)]
    table = pa.Table.from_pylist(rows)
    page = sweep_report.write_sweep_report(tmp_path, table, "test").read_text(encoding="utf-8")
    assert "0 values" not in page and "step onsets [" not in page
    with Page(tmp_path / "report.html") as browser:
        titles = browser.evaluate("[...document.querySelectorAll('.plotly-graph-div')]"
                                  ".map(d => d.layout.annotations.filter(a => a.text.includes('values')).map(a => a.text))")
        assert titles == [["E settling to 1 mm [s], 8 values", "wall time per run [s], 8 values"],
                          ["E RMS after 10 s [mm], 8 values"]]
        left, top, width, height = _plot_area(browser)
        browser.mouse_move(left + width / 2, top + height / 2)
        _pause(browser)
        assert "runs" in _hover_text(browser)
        assert browser.errors == []
