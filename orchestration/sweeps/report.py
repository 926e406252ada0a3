"""A sweep's summary: the median and 95th percentile of each metric over the runs, as a
markdown table (for docs/validation.md) and as a self-contained HTML page with the metrics'
distributions (figures embedded as data URIs, PNGs also in DIR/figures/).

Statistics are over the runs without an error; a list metric (the per-step lags) is
pooled over all steps of all runs. Where more is better (the window shares), the 95th
percentile says little (it is 100 % for nearly any sweep), so the 5th percentile, the
tail that matters, is given beside it. A time never reached (the estimate never settled) is
inf in the run table and counts as such: if more than 5 % of runs never settle, the 95th
percentile is inf. So is a failed step's lag (the estimate never reached half of the step):
it is pooled as inf, never dropped, and each run's count of failed steps has its own row.
"""
from __future__ import annotations

import html
import io
import math
from datetime import datetime
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis import html_page
from ..analysis.figures import DPI, WIDTH, save
from ..analysis.report import number

# (label, column, scale); a list column is pooled over steps, by absolute value
STATISTICS: tuple[tuple[str, str, float], ...] = (
    ("E settling to 1 mm [s]", "E_settling_1mm_s", 1.0),
    ("E settling to 0.5 mm [s]", "E_settling_05mm_s", 1.0),
    ("E RMS after 10 s [mm]", "E_rms_mm", 1.0),
    ("F RMS after 10 s [mm]", "F_rms_mm", 1.0),
    ("respiration phase error [% of cycle]", "resp_phase_error", 100.0),
    ("cardiac phase error [% of cycle]", "cardiac_phase_error", 100.0),
    ("respiration phase error against the motion phase [% of cycle]", "resp_phase_error_motion", 100.0),
    ("cardiac phase error against the motion phase [% of cycle]", "cardiac_phase_error_motion", 100.0),
    ("E error above its initial value on the way, held output [mm]", "E_rise_mm", 1.0),
    ("E error above its initial value on the way, filter E = F - R - C [mm]", "E_filter_rise_mm", 1.0),
    ("filter E = F - R - C settling to 1 mm [s]", "E_filter_settling_1mm_s", 1.0),
    ("EKF step lag, per step, absolute [s]", "ekf_step_lags_s", 1.0),
    ("EKF max step lag [s]", "ekf_max_step_lag_s", 1.0),
    ("EKF failed steps per run (never half way)", "ekf_failed_steps", 1.0),
    ("baseline min step lag [s]", "baseline_min_step_lag_s", 1.0),
    ("slip recovery to 1 mm [s]", "slip_recovery_s", 1.0),
    ("quaternion max error while stepping [deg]", "quaternion_max_error_stepping_deg", 1.0),
    ("quaternion max error in a slip and the second after [deg]", "quaternion_max_error_slip_deg", 1.0),
    ("respiration window share at onset [%]", "resp_window_share", 100.0),
    ("cardiac window share at onset [%]", "cardiac_window_share", 100.0),
    ("step onsets per run", "onsets", 1.0),
    ("wall time per run [s]", "wall_time_s", 1.0),
)


def column_values(table, column: str) -> np.ndarray:
    """The column's values over the runs without an error (lists pooled, absolute), nulls dropped."""
    if column not in table.column_names:
        return np.empty(0)
    errors = table.column("error").to_pylist()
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


# metrics whose low tail is the bad one
MORE_IS_BETTER = {"resp_window_share", "cardiac_window_share"}


def statistics(table) -> list[dict]:
    """Per metric: its label, how many values, the median and the 95th percentile (scaled),
    and for MORE_IS_BETTER metrics the 5th percentile too."""
    rows = []
    for label, column, scale in STATISTICS:
        values = column_values(table, column)
        row = {"label": label, "column": column, "count": int(len(values)),
               "median": percentile(values, 50.0) * scale, "p95": percentile(values, 95.0) * scale}
        if column in MORE_IS_BETTER:
            row["p05"] = percentile(values, 5.0) * scale
        rows.append(row)
    return rows


def _tail(row: dict) -> str:
    """The 95th percentile cell, with the 5th percentile where more is better."""
    return _cell(row["p95"]) + (f" (5th pct {_cell(row['p05'])})" if "p05" in row else "")


def failed(table) -> int:
    return sum(error is not None for error in table.column("error").to_pylist())


def markdown_table(tables: dict[str, object]) -> str:
    """One markdown table: a row per metric, the median and 95th percentile of each sweep."""
    names = list(tables)
    header = ["metric"] + [f"{name} {what}" for name in names for what in ("median", "95th pct")]
    lines = ["| " + " | ".join(header) + " |", "| --- |" + " ---: |" * (len(header) - 1)]
    counts = [cell for t in tables.values() for cell in (f"{t.num_rows} ({failed(t)} failed)", "")]
    lines.append("| runs | " + " | ".join(counts) + " |")
    stats = {name: statistics(t) for name, t in tables.items()}
    for i, (label, _, _) in enumerate(STATISTICS):
        cells = [label]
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
def _histograms(title: str, panels: list[tuple[str, np.ndarray, str]]) -> Figure:
    fig = Figure(figsize=(WIDTH, 2.6 * len(panels)), dpi=DPI, layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(panels), 1))
    fig.suptitle(title)
    for ax, (label, values, xlabel) in zip(axes, panels):
        finite = values[np.isfinite(values)]
        never = len(values) - len(finite)
        if len(finite):
            ax.hist(finite, bins=min(40, max(5, len(finite) // 5)), color="tab:blue", alpha=0.8)
            for q, style in ((50.0, "-"), (95.0, "--")):
                ax.axvline(np.percentile(finite, q), color="black", ls=style, lw=1,
                           label=f"{'median' if q == 50 else '95th percentile'} {number(np.percentile(finite, q))}")
            ax.legend(fontsize=8)
        ax.set_title(label + (f" ({never} runs never)" if never else "") + f", {len(values)} values", fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("count")
        ax.grid(alpha=0.3)
    return fig


def figures_of(table) -> list[tuple[str, str, Figure]]:
    """(file stem, caption, figure) of the metrics' distributions."""
    v = lambda column, scale=1.0: column_values(table, column) * scale  # noqa: E731
    return [
        ("sweep_convergence", "Convergence time: until the estimate of E stays within 1 mm (0.5 mm below), "
         "before the robot first moves.",
         _histograms("Convergence", [("E settling to 1 mm", v("E_settling_1mm_s"), "s"),
                                     ("E settling to 0.5 mm", v("E_settling_05mm_s"), "s")])),
        ("sweep_step_lag", "EKF step lag: the time at which the estimate reaches half of each step minus "
         "the truth's, absolute, every step of every run (top), and each run's largest (bottom).",
         _histograms("EKF step lag", [("per step", v("ekf_step_lags_s", 1000.0), "ms"),
                                      ("per run, largest", v("ekf_max_step_lag_s", 1000.0), "ms")])),
        ("sweep_phase_errors", "Mean absolute phase error after 10 s, respiration and cardiac.",
         _histograms("Phase errors", [("respiration", v("resp_phase_error", 100.0), "% of a cycle"),
                                      ("cardiac", v("cardiac_phase_error", 100.0), "% of a cycle")])),
        ("sweep_window_shares", "Share of step onsets inside the safe phase windows, per run.",
         _histograms("Window shares at step onsets", [("respiration", v("resp_window_share", 100.0), "%"),
                                                      ("cardiac", v("cardiac_window_share", 100.0), "%")])),
    ]


def write_sweep_report(out_dir: Path, table, title: str = "sweep", description: str = "",
                       varied: dict[str, str] | None = None) -> Path:
    """Write `out_dir/report.html` (figures embedded; PNGs in `out_dir/figures/`)."""
    out_dir = Path(out_dir)
    stats = statistics(table)
    rows = [(r["label"], str(r["count"]), _cell(r["median"]), _tail(r)) for r in stats]
    parts = [f"<h1>Sweep {html.escape(title)}</h1>",
             f"<p class=\"muted\">{html.escape(str(out_dir))} &middot; {datetime.now():%Y-%m-%d %H:%M} &middot; "
             f"{table.num_rows} runs, {failed(table)} failed</p>"]
    if description:
        parts.append(f"<p>{html.escape(description)}</p>")
    if varied:
        parts += ["<h2>Varied</h2>", html_page.table(("variable", "distribution"), list(varied.items()), numbers_from=2)]
    parts += ["<h2>Median and 95th percentile</h2>",
              html_page.table(("metric", "values", "median", "95th percentile"), rows)]
    for stem, caption, fig in figures_of(table):
        save(fig, out_dir / "figures" / f"{stem}.png")
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=DPI, format="png", metadata={"Software": None})
        parts.append(html_page.figure(caption, buffer.getvalue()))
    errors = [(r, e) for r, e in zip(table.column("run").to_pylist(), table.column("error").to_pylist()) if e]
    if errors:
        parts += ["<h2>Failed runs</h2>",
                  html_page.table(("run", "error"), [(str(r), e) for r, e in errors[:200]], cell_class="error")]
        if len(errors) > 200:
            parts.append(f"<p class=\"muted\">{len(errors) - 200} more</p>")
    path = out_dir / "report.html"
    path.write_text(html_page.page(f"HeartLander sweep {title}", parts), encoding="utf-8")
    return path
