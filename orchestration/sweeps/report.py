"""A sweep's summary: the median and 95th percentile of every declared metric (metric_table.py)
over the runs, as a markdown table (for docs/validation.md) and as a self-contained HTML page
with the metrics' distributions (zoomable plotly histograms, PNGs embedded for print and
also in DIR/figures/) and a link to each run's row (DIR/runs/<index>.json).

Statistics are over the runs without an error; a list metric (the per-step lags) is
pooled over all steps of all runs. Where more is better (the window shares), the 95th
percentile says little (it is 100 % for nearly any sweep), so the 5th percentile, the
tail that matters, is given beside it. A time never reached (the estimate never settled) is
inf in the run table and counts as such: if more than 5 % of runs never settle, the 95th
percentile is inf. So is a failed step's lag (the estimate never reached half of the step):
it is pooled as inf, never dropped, and each run's count of failed steps has its own row.
The histograms draw one panel per metric that has finite values, one figure per shown unit.
"""
from __future__ import annotations

import html
import io
import math
import re
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis import html_page, interactive
from ..analysis.figures import DPI, WIDTH, save
from ..analysis.metric_table import METRICS
from ..analysis.report import number
from .table import ERROR, RUN, RUNS_DIR, WALL_TIME, row_file


@dataclass(frozen=True)
class Row:
    """A row of the summary: a declared metric's, or the wall time per run."""
    heading: str
    column: str
    scale: float = 1.0
    more_is_better: bool = False
    description: str = ""
    shown_unit: str = ""


def rows_of() -> list[Row]:
    """Every declared metric's row, in declaration order, then the wall time's."""
    return [Row(m.heading, m.name, m.scale, m.better == "higher", m.description, m.shown_unit) for m in METRICS] + [
        Row("wall time per run [s]", WALL_TIME, description="The run's wall time on its worker.", shown_unit="s")]


def column_values(table, column: str) -> np.ndarray:
    """The column's values over the runs without an error (lists pooled, absolute), nulls dropped."""
    if column not in table.column_names:
        return np.empty(0)
    errors = table.column(ERROR).to_pylist()
    values = []
    for value, error in zip(table.column(column).to_pylist(), errors):
        if error is not None or value is None:
            continue
        if isinstance(value, list):
            values += [abs(v) for v in value if v is not None]
        else:
            values.append(float(value))
    return np.asarray(values, dtype=float)


def percentile(values: np.ndarray, q: float) -> float:
    """numpy's linear percentile, except that a rank next to an infinite value is inf
    (numpy gives nan there)."""
    if len(values) == 0:
        return math.nan
    ordered = np.sort(values)
    position = (len(ordered) - 1) * q / 100.0
    low, high = int(math.floor(position)), int(math.ceil(position))
    a, b, fraction = float(ordered[low]), float(ordered[high]), position - low
    if fraction == 0.0 or a == b:
        return a
    if math.isinf(b):
        return math.inf
    return float(np.percentile(ordered, q))  # its neighbours are finite


def statistics(table) -> list[dict]:
    """Per row of `rows_of`: its heading, how many values, the median and the 95th percentile
    (in the shown unit), and where more is better the 5th percentile too."""
    rows = []
    for row in rows_of():
        values = column_values(table, row.column)
        stats = {"label": row.heading, "column": row.column, "count": int(len(values)),
                 "median": percentile(values, 50.0) * row.scale, "p95": percentile(values, 95.0) * row.scale}
        if row.more_is_better:
            stats["p05"] = percentile(values, 5.0) * row.scale
        rows.append(stats)
    return rows


def _tail(row: dict) -> str:
    """The 95th percentile cell, with the 5th percentile where more is better."""
    return _cell(row["p95"]) + (f" (5th pct {_cell(row['p05'])})" if "p05" in row else "")


def failed(table) -> int:
    return sum(error is not None for error in table.column(ERROR).to_pylist())


def markdown_table(tables: dict[str, object]) -> str:
    """One markdown table: a row per metric, the median and 95th percentile of each sweep."""
    names = list(tables)
    header = ["metric"] + [f"{name} {what}" for name in names for what in ("median", "95th pct")]
    lines = ["| " + " | ".join(header) + " |", "| --- |" + " ---: |" * (len(header) - 1)]
    counts = [cell for t in tables.values() for cell in (f"{t.num_rows} ({failed(t)} failed)", "")]
    lines.append("| runs | " + " | ".join(counts) + " |")
    stats = {name: statistics(t) for name, t in tables.items()}
    for i, row in enumerate(rows_of()):
        cells = [row.heading]
        for name in names:
            row = stats[name][i]
            cells += [_cell(row["median"]), _tail(row)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(value: float) -> str:
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return number(value)


# --- the HTML page ------------------------------------------------------------------------------
def _histograms(title: str, panels: list[tuple[str, np.ndarray, str, str]]) -> Figure:
    fig = Figure(figsize=(WIDTH, 2.6 * len(panels)), dpi=DPI, layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(panels), 1))
    fig.suptitle(title)
    for ax, (label, finite, xlabel, _) in zip(axes, panels):
        ax.hist(finite, bins=min(40, max(5, len(finite) // 5)), color="tab:blue", alpha=0.8)
        for q, style in ((50.0, "-"), (95.0, "--")):
            ax.axvline(np.percentile(finite, q), color="black", ls=style, lw=1,
                       label=f"{'median' if q == 50 else '95th percentile'} {number(np.percentile(finite, q))}")
        ax.legend(fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("count")
        ax.grid(alpha=0.3)
    return fig


def panels_of(table) -> tuple[dict[str, list[tuple[str, np.ndarray, str, str]]], list[str]]:
    """By shown unit: (title, finite values, x label, description) of each row whose finite values
    differ, its count and how many runs never reached it in the title; and the rows whose
    values are the same in every run, as `heading = value`."""
    groups: dict[str, list] = {}
    constant = []
    for row in rows_of():
        values = column_values(table, row.column) * row.scale
        finite = values[np.isfinite(values)]
        if not len(finite):
            continue
        if len(finite) == len(values) and np.all(finite == finite[0]):
            constant.append(f"{row.heading} = {number(float(finite[0]))}")
            continue
        never = len(values) - len(finite)
        title = row.heading + f", {len(values)} values" + (f" ({never} never)" if never else "")
        groups.setdefault(row.shown_unit, []).append((title, finite, row.shown_unit or "count", row.description))
    return groups, constant


def figures_of(table) -> list[tuple[str, str, Figure, object]]:
    """(file stem, caption, PNG figure, plotly figure) of the metrics' distributions, one figure
    per shown unit."""
    made = []
    for unit, panels in panels_of(table)[0].items():
        stem = "sweep_" + (re.sub(r"[^a-z0-9]+", "_", unit.replace("%", "percent")).strip("_") or "counts")
        title = f"Metrics in {unit}" if unit else "Counts and ratios"
        caption = f"{title}: the distribution over the runs, median solid, 95th percentile dashed."
        made.append((stem, caption, _histograms(title, panels), interactive.histograms(title, panels)))
    return made


def write_sweep_report(out_dir: Path, table, title: str = "sweep", description: str = "",
                       varied: dict[str, str] | None = None) -> Path:
    """Write `out_dir/report.html` (figures embedded; PNGs in `out_dir/figures/`)."""
    out_dir = Path(out_dir)
    stats = statistics(table)
    rows = [(r["label"], str(r["count"]), _cell(r["median"]), _tail(r)) for r in stats]
    drawn = figures_of(table)
    entries = ([("varied", "Varied", [])] if varied else []) + [("statistics", "Median and 95th percentile", [])]
    entries += [(stem, caption.split(":")[0], []) for stem, caption, *_ in drawn] + [("runs", "Runs", [])]
    parts = [f"<h1>Sweep {html.escape(title)}</h1>",
             f"<p class=\"muted\">{html.escape(str(out_dir))} &middot; {datetime.now():%Y-%m-%d %H:%M} &middot; "
             f"{table.num_rows} runs, {failed(table)} failed &middot; <a href=\"sweep.parquet\">sweep.parquet</a></p>"]
    if description:
        parts.append(f"<p>{html.escape(description)}</p>")
    parts.append(html_page.contents(entries))
    if varied:
        parts += [html_page.heading("varied", "Varied"),
                  html_page.table(("variable", "distribution"), list(varied.items()), numbers_from=2)]
    parts += [html_page.heading("statistics", "Median and 95th percentile"),
              html_page.table(("metric", "values", "median", "95th percentile"), rows)]
    constant = panels_of(table)[1]
    if constant:
        parts.append(f"<p class=\"muted\">The same in every run: {html.escape('; '.join(constant))}.</p>")
    for stem, caption, fig, plot in drawn:
        save(fig, out_dir / "figures" / f"{stem}.png")
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=DPI, format="png", metadata={"Software": None})
        parts.append(html_page.figure(caption, buffer.getvalue(), plot, anchor=stem, png_href=f"figures/{stem}.png"))
    parts += [html_page.heading("runs", "Runs"), _runs(table)]
    path = out_dir / "report.html"
    path.write_text(html_page.page(f"HeartLander sweep {title}", parts, interactive=bool(drawn)), encoding="utf-8")
    return path


def _runs(table) -> str:
    """Each run's row file, failed runs (with their errors) first."""
    runs, errors = table.column(RUN).to_pylist(), table.column(ERROR).to_pylist()
    failed_rows = [(html_page.cell(str(r), href=row_file(r)), e) for r, e in zip(runs, errors) if e]
    links = " ".join(f"<a href=\"{row_file(r)}\">{r}</a>" for r, e in zip(runs, errors) if not e)
    parts = []
    if failed_rows:
        parts += ["<h3>Failed runs</h3>", html_page.table(("run", "error"), failed_rows, cell_class="error")]
    parts.append(f"<details><summary>{len(runs) - len(failed_rows)} runs without an error: their rows "
                 f"({RUNS_DIR}/&lt;index&gt;.json)</summary><p class=\"runs\">{links}</p></details>")
    return "\n".join(parts)
