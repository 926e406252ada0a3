"""The metric declarations (orchestration/analysis/metric_table.py): every metric a run's summary
holds is declared, every declared one reaches the sweep's run table and both reports, an
undeclared one is refused, and no module but the table names a metric."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import pyarrow as pa
import pytest

from orchestration import cli
from orchestration.analysis import metric_table, report
from orchestration.analysis.metric_table import METRICS, REPLAY_METRICS, UndeclaredMetric, declared
from orchestration.runs.runner import fmu_paths, run_scenario
from orchestration.runs.scenarios import load
from orchestration.sweeps import report as sweep_report
from orchestration.sweeps.errors import SweepError
from orchestration.sweeps.table import arrow_table, row_of, schema

ORCHESTRATION = Path(__file__).parents[1] / "orchestration"
ALL = (*METRICS, *REPLAY_METRICS)


@pytest.fixture(scope="module")
def crawl(fmu_dir, tmp_path_factory) -> dict:
    """A crawl run long enough for steps, a slip, onsets and the steady state."""
    scenario = load("crawl", fmu_paths(fmu_dir))
    scenario.duration = 16.0
    return run_scenario(scenario, fmu_dir, tmp_path_factory.mktemp("crawl"), show_progress=False)


def test_the_declarations_are_well_formed():
    names = [metric.name for metric in ALL]
    assert len(names) == len(set(names)), "one declaration per name"
    shipped = {"stationary", "stepping", "sync-trial", "unsync-trial"}
    for metric in ALL:
        assert metric.better in ("lower", "higher", None), metric.name
        assert metric.kind in ("float", "int", "list"), metric.name
        assert metric.label and metric.description.endswith("."), metric.name
        assert metric.unit in ("", "s", "mm", "deg", "Hz", "1/min", "cycle", "fraction"), metric.name
        assert not metric.never or metric.unit == "s", f"{metric.name}: only a time is never reached"
        assert set(metric.reported_for) <= shipped, metric.name
        if isinstance(metric.paper, dict):
            assert set(metric.paper) <= set(metric.reported_for), metric.name
    assert declared("resp_phase_error").heading == "respiration phase error [% of cycle]"
    assert declared("resp_phase_error_motion").heading == "respiration phase error against the motion phase [% of cycle]"
    assert declared("cardiac_window_share").scale == 100.0 and declared("cardiac_window_share").shown_unit == "%"


def test_every_metric_of_a_run_summary_is_declared_in_declaration_order(crawl):
    metrics = crawl["metrics"]
    assert crawl["error"] is None
    order = [metric.name for metric in METRICS]
    assert list(metrics) == [name for name in order if name in metrics]
    for name in ("ekf_step_lags_s", "slip_recovery_s", "resp_window_share", "quaternion_max_error_slip_deg"):
        assert name in metrics, f"the crawl run has {name}"
    for name, value in metrics.items():
        metric = declared(name)
        if metric.kind == "int":
            assert isinstance(value, int), name
        elif metric.kind == "list":
            assert isinstance(value, list), name


def test_every_metric_of_a_replay_summary_is_declared(fmu_dir, tmp_path):
    summary = run_scenario(load("recorded-phantom", fmu_paths(fmu_dir)), fmu_dir, tmp_path, show_progress=False)
    names = [metric.name for metric in REPLAY_METRICS]
    assert list(summary["metrics"]) == [name for name in names if name in summary["metrics"]]
    assert "F_one_frame_rms_mm" in summary["metrics"]


def test_every_declared_metric_is_a_typed_column_of_the_sweep_table(crawl):
    sweep = SimpleNamespace(variations=[], types={})
    types = {field.name: field.type for field in schema(sweep)}
    expected = {"float": pa.float64(), "int": pa.int64(), "list": pa.list_(pa.float64())}
    for metric in METRICS:
        assert types[metric.name] == expected[metric.kind], metric.name
    table = arrow_table(sweep, [row_of(0, {}, crawl["metrics"], 1.0, None)])
    row = table.to_pylist()[0]
    for name, value in crawl["metrics"].items():
        assert row[name] == (math.inf if value is None and declared(name).never else value), name


def test_a_never_reached_time_is_inf_in_the_table_and_never_in_the_report():
    row = row_of(0, {}, {"E_settling_1mm_s": None, "slip_recovery_s": None, "ekf_step_lags_s": [0.01, None]}, 1.0, None)
    assert row["E_settling_1mm_s"] == math.inf and row["ekf_step_lags_s"] == [0.01, math.inf]
    assert row["slip_recovery_s"] is None, "a metric not declared `never` keeps None"
    assert report.shown(declared("E_settling_1mm_s"), None) == "never"
    assert report.shown(declared("slip_recovery_s"), None) == "–"
    assert report.shown(declared("ekf_step_lags_s"), [0.01, None]) == "0.01, never"


def test_every_declared_metric_has_its_row_in_both_reports(tmp_path):
    headings = [line.split(" | ")[0][2:] for line in sweep_report.markdown_table({"s": _tiny_table()}).splitlines()[3:]]
    assert headings[:len(METRICS)] == [metric.heading for metric in METRICS]
    summary = {"scenario": "custom", "error": None, "real_time_factor": 10.0,
               "metrics": {metric.name: 1 if metric.kind == "int" else [0.5] if metric.kind == "list" else 0.5
                           for metric in METRICS}}
    (tmp_path / "custom.json").write_text(json.dumps(summary))
    page = report.write_report(tmp_path).read_text(encoding="utf-8")
    for metric in METRICS:
        assert f'title="{metric.name}: ' in page and f">{metric.heading}<" in page.replace("&#x27;", "'"), metric.name


def test_an_undeclared_metric_is_refused_by_the_table_and_the_reports(tmp_path, capsys):
    with pytest.raises(UndeclaredMetric, match="metric 'E_wobble_mm' is not declared"):
        row_of(0, {}, {"E_wobble_mm": 1.0}, 1.0, None)
    with pytest.raises(SweepError, match="E_wobble_mm not in the run table"):
        arrow_table(SimpleNamespace(variations=[], types={}), [{"run": 0, "E_wobble_mm": 1.0}])
    (tmp_path / "custom.json").write_text(json.dumps({"scenario": "custom", "metrics": {"E_wobble_mm": 1.0}}))
    with pytest.raises(UndeclaredMetric, match=r"custom.json: metric 'E_wobble_mm' is not declared"):
        report.write_report(tmp_path)
    assert cli.main(["report", str(tmp_path)]) == 1
    assert capsys.readouterr().err.strip() == ("heartlander report: custom.json: metric 'E_wobble_mm' is not declared "
                                               "in orchestration/analysis/metric_table.py")


def test_no_module_but_the_table_names_a_metric():
    """A metric's name is a string in metric_table.py alone; `duration_s` is also the run
    summary's own field (the scenario's duration), and the words `steps`, `onsets` and `frames`
    are no metric's reference."""
    names = {metric.name for metric in ALL} - {"duration_s", "steps", "onsets", "frames"}
    found = []
    for path in ORCHESTRATION.rglob("*.py"):
        if path.name == metric_table.__name__.rsplit(".", 1)[1] + ".py":
            continue
        text = path.read_text(encoding="utf-8")
        found += [f"{path.relative_to(ORCHESTRATION)}: {name}" for name in names
                  if re.search(r"[\"']" + re.escape(name) + r"[\"']", text)]
    assert found == []


def _tiny_table():
    rows = [row_of(i, {}, {"E_settling_1mm_s": 1.0 + i, "onsets": 3}, 0.5, None) for i in range(3)]
    return arrow_table(SimpleNamespace(variations=[], types={}), rows)


def test_a_700_s_series_is_decimated_keeping_every_bucket_s_extremes_and_a_step_s_shape():
    import numpy as np

    from orchestration.analysis.interactive import MAX_POINTS, decimated
    t = np.arange(70_000) * 0.01
    rng = np.random.default_rng(1)
    y = np.where(t > 350.0, 8.0, 0.0) + rng.normal(0.0, 0.5, len(t))  # a step of 8 mm at 350 s
    x, values = decimated(t, y)
    assert len(x) <= MAX_POINTS and np.all(np.diff(x) >= 0)
    assert values.max() == np.float32(y.max()) and values.min() == np.float32(y.min())
    bucket = 700.0 / (MAX_POINTS // 2)
    assert np.max(np.diff(x)) < 2 * bucket + 0.01, "no gap wider than two buckets"
    near = (x > 349.0) & (x < 351.0)
    assert near.sum() >= 2 * 2.0 / bucket - 2, "both extremes of every bucket around the step"
    assert decimated(t[:3000], y[:3000])[0].size == 3000, "a 30 s run is drawn at full resolution"
