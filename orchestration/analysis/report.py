"""The run report: one self-contained HTML page of a run directory's results beside the paper's.

It reads only the run files (`<scenario>.csv`, `<scenario>.json`) and writes `<run>/report.html`:
a contents list linking every section and each run's files, the paper comparison, and per
scenario its facts, its metrics (rows as the declarations in metric_table.py label them) and
its figures, zoomable (plotly, `interactive.py`) with the PNG (`figures.py`, also written to
`<run>/figures/`) for print.
"""
from __future__ import annotations

import html
import json
import math
import statistics
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from matplotlib.figure import Figure

from ..cosim.record import Record
from . import figures, html_page, interactive, results
from .metric_table import BY_NAME, METRICS, NEVER_TEXT, Metric, UndeclaredMetric, declared

SHIPPED_ORDER = ("stationary", "stepping", "sync-trial", "unsync-trial")
PAPER_FILTER = "paper-"  # the prefix of a scenario run with the paper's own filter (paper-stationary, ...)
SUMMARY_HEADER = ("metric", "paper", "paper's filter here", "ours")
TRIALS = ("sync-trial", "unsync-trial")
# What the paper says of the trade between a step's wait and its timing (its section I, reference [2])
TRADE_TEXT = ("The paper times each step to the phases of least intrapericardial pressure because that pressure, "
              "varying with the heartbeat and respiration, \"significantly affects locomotion efficiency\" "
              "(its reference [2], Patronik et al., Int J Med Robot Comput Assist Surg): a step in the windows "
              "is the more efficient, \"thereby maximizing efficiency\". It gives no wait and no steps per "
              "minute; the rows above are what the trade costs here, the window shares what it buys.")
ORDER = {name: i for i, name in enumerate(BY_NAME)}  # the metrics' declaration order
DASH = "–"

def number(value: object, scale: float = 1.0) -> str:
    """A metric value for display: three significant digits, a dash for none."""
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return DASH
    if isinstance(value, int) and scale == 1.0:
        return str(value)
    v = float(value) * scale
    if not math.isfinite(v):
        return DASH if math.isnan(v) else ("∞" if v > 0 else "-∞")
    if v == 0.0:
        return "0"
    if abs(v) >= 100.0:
        return f"{v:.0f}"
    if abs(v) < 0.01:
        return f"{v:.2e}"  # three significant digits, as .3g gives the others
    return f"{v:.3g}"


def load_summaries(run_dir: Path) -> dict[str, dict]:
    """The run directory's summaries by scenario name, the shipped scenarios first."""
    found = {}
    for path in sorted(Path(run_dir).glob("*.json")):
        summary = results.read_summary(path)
        found[summary.get("scenario", path.stem)] = summary
    rank = {name: i for i, name in enumerate(SHIPPED_ORDER)}
    return dict(sorted(found.items(), key=lambda item: (rank.get(item[0], len(rank)), item[0])))


def summary_rows(run_dir: Path) -> list[tuple[str, str, str, str]]:
    """(metric label, the paper's, the paper's filter here, ours) for the scenarios present,
    then each run's real-time factor."""
    return _summary_rows(load_summaries(run_dir))


def format_table(rows: list[tuple[str, ...]], header: tuple[str, ...] = SUMMARY_HEADER) -> str:
    """The summary rows as a plain-text table: the first column left-aligned, the numbers right."""
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]

    def line(cells: tuple[str, ...]) -> str:
        return "  ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(row) for row in rows)])


def summary_metrics(scenario: str) -> list[Metric]:
    """The metrics the paper comparison shows for the scenario, in declaration order."""
    return [metric for metric in METRICS if scenario in metric.reported_for]


def shown(metric: Metric, value: object) -> str:
    """A metric's value in its shown unit; "never" for a value never reached; a list by its
    count and range."""
    if value is None and metric.never:
        return NEVER_TEXT
    if not isinstance(value, list):
        return number(value, metric.scale)
    present = sorted(v for v in value if v is not None)
    never = len(value) - len(present)
    if len(value) <= 4:
        return ", ".join(shown(metric, v) for v in value) or DASH
    text = f"{len(value)} values: min {number(present[0], metric.scale)}, " if present else f"{len(value)} values"
    if present:
        text += f"median {number(statistics.median(present), metric.scale)}, max {number(present[-1], metric.scale)}"
    return text + (f", {never} {NEVER_TEXT}" if never else "")


def write_report(run_dir: Path) -> Path:
    """Write `run_dir/report.html` (figures embedded) and the figures' PNGs into `run_dir/figures/`."""
    run_dir = Path(run_dir)
    summaries = load_summaries(run_dir)
    drawn = {need for entries in FIGURES.values() for *_, needs in entries for need in needs}
    tables = {name: _table(run_dir / f"{name}.csv") for name in summaries if name in drawn}
    sections, entries = [], [("paper", "Ours vs the paper", [])]
    if _trials(summaries):
        entries.append(("trials", "What synchronizing costs", []))
    for name, summary in summaries.items():
        anchor = _anchor(name)
        figs = _figures(name, summaries, tables, run_dir / "figures")
        sections.append(_section(name, anchor, summary, figs, run_dir))
        figure_links = [(f"#{anchor}-{stem}", caption.split(":")[0]) for stem, caption, *_ in figs]
        entries.append((anchor, name, _run_files(name, run_dir) + figure_links))
    body = ["<h1>HeartLander co-simulation report</h1>",
            f"<p class=\"muted\">{html.escape(str(run_dir))} &middot; {datetime.now():%Y-%m-%d %H:%M}</p>",
            html_page.contents(entries), html_page.heading("paper", "Ours vs the paper"),
            html_page.table(SUMMARY_HEADER, _summary_rows(summaries)), *_trials(summaries), *sections]
    path = run_dir / "report.html"
    path.write_text(html_page.page("HeartLander report", body, interactive=True), encoding="utf-8")
    return path


def _anchor(name: str) -> str:
    return name.replace(" ", "-")


def _run_files(name: str, run_dir: Path) -> list[tuple[str, str]]:
    """(relative link, text) of the run's files present in `run_dir`."""
    return [(f"{name}{suffix}", suffix[1:].upper()) for suffix in (".json", ".csv") if (run_dir / f"{name}{suffix}").exists()]


def paper_filter_of(scenario: str) -> str | None:
    """The scenario a paper's-filter run (`paper-stationary`) is the paper's filter of, else None."""
    return scenario[len(PAPER_FILTER):] if scenario.startswith(PAPER_FILTER) else None


def _metric_value(summary: dict | None, metric: Metric) -> str:
    return shown(metric, (summary.get("metrics") or {}).get(metric.name)) if summary is not None else DASH


def _summary_rows(summaries: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    """Per scenario (a paper's-filter run beside the scenario it is the paper's filter of) and
    metric it reports: the paper's number, the paper's filter here, ours; then the real-time factors."""
    ours = {name: summary for name, summary in summaries.items() if paper_filter_of(name) is None}
    paper = {paper_filter_of(name): summary for name, summary in summaries.items() if paper_filter_of(name)}
    scenarios = [*ours, *(name for name in paper if name not in ours)]
    rows = [(f"{metric.heading} ({scenario})", number(metric.paper_value(scenario), metric.scale),
             _metric_value(paper.get(scenario), metric), _metric_value(ours.get(scenario), metric))
            for scenario in scenarios for metric in summary_metrics(scenario)]
    rows += [(f"real-time factor ({scenario})", DASH,
              number(paper[scenario].get("real_time_factor")) if scenario in paper else DASH,
              number(ours[scenario].get("real_time_factor")) if scenario in ours else DASH)
             for scenario in scenarios]
    return rows


def trial_rows(summaries: dict[str, dict]) -> list[tuple[str, ...]]:
    """The synchronized and unsynchronized trials side by side, ours and (where run) the paper's
    filter's: (metric heading, then a value per trial run present)."""
    runs = [name for prefix in ("", PAPER_FILTER) for name in (prefix + trial for trial in TRIALS) if name in summaries]
    return [(metric.heading, *(_metric_value(summaries[run], metric) for run in runs))
            for metric in summary_metrics(TRIALS[0])]


def _trials(summaries: dict[str, dict]) -> list[str]:
    runs = [name for prefix in ("", PAPER_FILTER) for name in (prefix + trial for trial in TRIALS) if name in summaries]
    if not runs:
        return []
    return [html_page.heading("trials", "What synchronizing costs"),
            html_page.table(("metric", *runs), trial_rows(summaries)), f"<p>{html.escape(TRADE_TEXT)}</p>"]


def _table(path: Path) -> Record | None:
    """The run's recorded table, or None when it has fewer than two samples."""
    if not path.exists():
        return None
    with open(path) as f:
        if sum(1 for _ in f) < 3:
            return None
    return Record.read_csv(path)


# By scenario: (file stem, caption, drawing from (summaries, tables): the figures module, the PNG's
# or the interactive one's, the runs it needs)
_Drawing = Callable[[object, dict, dict], Figure]
FIGURES: dict[str, list[tuple[str, str, _Drawing, tuple[str, ...]]]] = {
    "stationary": [
        ("fig2_tracker_spectrum", "Fig. 2: IS position of the robot on the beating heart (top) and its power "
         "spectrum (bottom): respiration one harmonic, the heartbeat several.",
         lambda f, s, t: f.fig2_tracker_spectrum(t["stationary"]), ("stationary",)),
        ("fig3_stationary", "Fig. 3: IS measured and estimated position (top); respiration and cardiac cycles "
         "reconstructed from the estimated Fourier series (bottom).",
         lambda f, s, t: f.fig3_stationary(t["stationary"]), ("stationary",)),
    ],
    "stepping": [
        ("fig4_stepping_position", "Fig. 4: measured and estimated position while the robot steps, "
         "x, y and z; steps and the slip shaded.",
         lambda f, s, t: f.fig4_stepping_position(t["stepping"]), ("stepping",)),
        ("fig5_stepping_cycles", "Fig. 5: respiration and cardiac cycles reconstructed from the estimated "
         "Fourier series while the robot steps, x, y and z.",
         lambda f, s, t: f.fig5_stepping_cycles(t["stepping"]), ("stepping",)),
        ("fig6_ekf_vs_baseline", "Fig. 6: EKF estimate of E against the low-pass/notch filters around each "
         "step; the cascaded filters lag.",
         lambda f, s, t: f.fig6_ekf_vs_baseline(t["stepping"]), ("stepping",)),
    ],
    "sync-trial": [
        ("fig7_phase_histograms", "Fig. 7: normalized histograms of the true respiration and cardiac phase at "
         "step onsets, unsynchronized (top) and synchronized (bottom); acceptable windows dashed.",
         lambda f, s, t: f.fig7_phase_histograms(t["unsync-trial"], t["sync-trial"], s["sync-trial"]["windows"]),
         ("unsync-trial", "sync-trial")),
    ],
}


def _figures(name: str, summaries: dict, tables: dict, out_dir: Path) -> list[tuple[str, str, bytes, object]]:
    """(file stem, caption, PNG bytes, plotly figure) of the scenario's figures whose runs are all
    present; PNGs saved too."""
    drawn = []
    for stem, caption, draw, needs in FIGURES.get(name, []):
        if all(tables.get(need) is not None for need in needs):
            path = figures.save(draw(figures, summaries, tables), out_dir / f"{stem}.png")
            drawn.append((stem, caption, path.read_bytes(), draw(interactive, summaries, tables)))
    return drawn


def _section(name: str, anchor: str, summary: dict, drawn: list, run_dir: Path) -> str:
    parts = [html_page.heading(anchor, name)]
    files = " ".join(f"<a href=\"{html.escape(href)}\">{text}</a>" for href, text in _run_files(name, run_dir))
    if files:
        parts.append(f"<p class=\"muted\">Run files: {files}</p>")
    if summary.get("description"):
        parts.append(f"<p>{html.escape(summary['description'])}</p>")
    if summary.get("error"):
        parts.append(f"<p class=\"error\">Run error: {html.escape(str(summary['error']))}</p>")
    parts.append(f"<p class=\"muted\">{html.escape(_run_facts(summary))}</p>")
    messages = [f"{component}: {text}" for component, lines in (summary.get("fmu_messages") or {}).items()
                for text in lines]
    if messages:
        parts.append("<details><summary>FMU messages</summary><pre>"
                     + html.escape("\n".join(messages)) + "</pre></details>")
    rows = _metric_rows(name, summary.get("metrics") or {})
    parts.append(html_page.table(("metric", "ours", "paper"), rows) if rows else "<p class=\"muted\">No metrics.</p>")
    for stem, caption, png, plot in drawn:
        parts.append(html_page.figure(caption, png, plot, anchor=f"{anchor}-{stem}", png_href=f"figures/{stem}.png"))
    return "<section>\n" + "\n".join(parts) + "\n</section>"


def _metric_rows(scenario: str, metrics: dict) -> list[tuple]:
    """(metric heading with its name and description on hover, ours, the paper's) per metric, in
    declaration order."""
    try:
        declarations = sorted((declared(key) for key in metrics), key=lambda metric: ORDER[metric.name])
    except UndeclaredMetric as error:
        raise UndeclaredMetric(f"{scenario}.json: {error}") from None
    return [(html_page.cell(metric.heading, title=f"{metric.name}: {metric.description}"),
             shown(metric, metrics[metric.name]), number(metric.paper_value(paper_filter_of(scenario) or scenario), metric.scale))
            for metric in declarations]


def _run_facts(summary: dict) -> str:
    starts = summary.get("start_values", {})
    values = "; ".join(f"{component}: " + (", ".join(f"{k} = {json.dumps(v)}" for k, v in starts[component].items()) or "defaults")
                       for component in starts)
    return (f"duration {number(summary.get('duration_s'))} s, step {number(summary.get('step_size_s'))} s, "
            f"seed {summary.get('seed')}, wall time {number(summary.get('wall_time_s'))} s, "
            f"real-time factor {number(summary.get('real_time_factor'))}; start values: {values}")
