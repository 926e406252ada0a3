"""The run report: one self-contained HTML page of a run directory's results beside the paper's.

It reads only the run files (`<scenario>.csv`, `<scenario>.json`), writes the figures as
PNGs into `<run>/figures/` and embeds them in `<run>/report.html` as data URIs.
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
from . import figures, html_page, results
from .evaluate import paper_value

SHIPPED_ORDER = ("stationary", "stepping", "sync-trial", "unsync-trial")
DASH = "–"

# (label, scenario, metric, scale): the "ours vs the paper" rows, shares and phase errors in %
SUMMARY = (
    ("E settling to 1 mm [s]", "stationary", "E_settling_1mm_s", 1.0),
    ("E RMS after 10 s [mm]", "stationary", "E_rms_mm", 1.0),
    ("F RMS after 10 s [mm]", "stationary", "F_rms_mm", 1.0),
    ("respiration phase error [% of cycle]", "stationary", "resp_phase_error", 100.0),
    ("cardiac phase error [% of cycle]", "stationary", "cardiac_phase_error", 100.0),
    ("E error above its initial value, filter E = F - R - C [mm]", "stationary", "E_filter_rise_mm", 1.0),
    ("cardiac phase error against the motion phase [% of cycle]", "stationary", "cardiac_phase_error_motion", 100.0),
    ("EKF max step lag [s]", "stepping", "ekf_max_step_lag_s", 1.0),
    ("EKF failed steps (never half way)", "stepping", "ekf_failed_steps", 1.0),
    ("baseline min step lag [s]", "stepping", "baseline_min_step_lag_s", 1.0),
    ("baseline / EKF lag ratio", "stepping", "lag_ratio", 1.0),
    ("slip recovery to 1 mm [s]", "stepping", "slip_recovery_s", 1.0),
    ("quaternion max error in a slip and the second after [deg]", "stepping", "quaternion_max_error_slip_deg", 1.0),
    ("respiration window share at onset [%]", "sync-trial", "resp_window_share", 100.0),
    ("cardiac window share at onset [%]", "sync-trial", "cardiac_window_share", 100.0),
    ("respiration window share at onset [%]", "unsync-trial", "resp_window_share", 100.0),
    ("cardiac window share at onset [%]", "unsync-trial", "cardiac_window_share", 100.0),
)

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


def summary_rows(run_dir: Path) -> list[tuple[str, str, str]]:
    """(metric label, ours, the paper's) for the scenarios present, then each run's real-time factor."""
    return _summary_rows(load_summaries(run_dir))


def format_table(rows: list[tuple[str, str, str]]) -> str:
    """The summary rows as a plain-text table."""
    header = ("metric", "ours", "paper")
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(3)]
    lines = [f"{header[0]:<{widths[0]}}  {header[1]:>{widths[1]}}  {header[2]:>{widths[2]}}",
             "  ".join("-" * w for w in widths)]
    lines += [f"{a:<{widths[0]}}  {b:>{widths[1]}}  {c:>{widths[2]}}" for a, b, c in rows]
    return "\n".join(lines)


def write_report(run_dir: Path) -> Path:
    """Write `run_dir/report.html` (figures embedded) and the figures' PNGs into `run_dir/figures/`."""
    run_dir = Path(run_dir)
    summaries = load_summaries(run_dir)
    drawn = {need for entries in FIGURES.values() for *_, needs in entries for need in needs}
    tables = {name: _table(run_dir / f"{name}.csv") for name in summaries if name in drawn}
    sections = [_section(name, summary, _figures(name, summaries, tables, run_dir / "figures"))
                for name, summary in summaries.items()]
    body = ["<h1>HeartLander co-simulation report</h1>",
            f"<p class=\"muted\">{html.escape(str(run_dir))} &middot; {datetime.now():%Y-%m-%d %H:%M}</p>",
            "<h2>Ours vs the paper</h2>", html_page.table(("metric", "ours", "paper"), _summary_rows(summaries)),
            *sections]
    path = run_dir / "report.html"
    path.write_text(html_page.page("HeartLander report", body), encoding="utf-8")
    return path


def _summary_rows(summaries: dict[str, dict]) -> list[tuple[str, str, str]]:
    rows = [(f"{label} ({scenario})", number(summaries[scenario].get("metrics", {}).get(metric), scale),
             number(paper_value(metric, scenario), scale))
            for label, scenario, metric, scale in SUMMARY if scenario in summaries]
    rows += [(f"real-time factor ({name})", number(summary.get("real_time_factor")), DASH)
             for name, summary in summaries.items()]
    return rows


def _table(path: Path) -> Record | None:
    """The run's recorded table, or None when it has fewer than two samples."""
    if not path.exists():
        return None
    with open(path) as f:
        if sum(1 for _ in f) < 3:
            return None
    return Record.read_csv(path)


# By scenario: (file stem, caption, drawing from (summaries, tables), the runs it needs)
_Drawing = Callable[[dict, dict], Figure]
FIGURES: dict[str, list[tuple[str, str, _Drawing, tuple[str, ...]]]] = {
    "stationary": [
        ("fig2_tracker_spectrum", "Fig. 2: IS position of the robot on the beating heart (top) and its power "
         "spectrum (bottom): respiration one harmonic, the heartbeat several.",
         lambda s, t: figures.fig2_tracker_spectrum(t["stationary"]), ("stationary",)),
        ("fig3_stationary", "Fig. 3: IS measured and estimated position (top); respiration and cardiac cycles "
         "reconstructed from the estimated Fourier series (bottom).",
         lambda s, t: figures.fig3_stationary(t["stationary"]), ("stationary",)),
    ],
    "stepping": [
        ("fig4_stepping_position", "Fig. 4: measured and estimated position while the robot steps, "
         "x, y and z; steps and the slip shaded.",
         lambda s, t: figures.fig4_stepping_position(t["stepping"]), ("stepping",)),
        ("fig5_stepping_cycles", "Fig. 5: respiration and cardiac cycles reconstructed from the estimated "
         "Fourier series while the robot steps, x, y and z.",
         lambda s, t: figures.fig5_stepping_cycles(t["stepping"]), ("stepping",)),
        ("fig6_ekf_vs_baseline", "Fig. 6: EKF estimate of E against the low-pass/notch filters around each "
         "step; the cascaded filters lag.",
         lambda s, t: figures.fig6_ekf_vs_baseline(t["stepping"], s["stepping"].get("metrics")), ("stepping",)),
    ],
    "sync-trial": [
        ("fig7_phase_histograms", "Fig. 7: normalized histograms of the true respiration and cardiac phase at "
         "step onsets, unsynchronized (top) and synchronized (bottom); acceptable windows dashed.",
         lambda s, t: figures.fig7_phase_histograms(t["unsync-trial"], t["sync-trial"], s["sync-trial"]["windows"]),
         ("unsync-trial", "sync-trial")),
    ],
}


def _figures(name: str, summaries: dict, tables: dict, out_dir: Path) -> list[tuple[str, bytes]]:
    """(caption, PNG bytes) of the scenario's figures whose runs are all present; PNGs saved too."""
    drawn = []
    for stem, caption, draw, needs in FIGURES.get(name, []):
        if all(tables.get(need) is not None for need in needs):
            path = figures.save(draw(summaries, tables), out_dir / f"{stem}.png")
            drawn.append((caption, path.read_bytes()))
    return drawn


def _section(name: str, summary: dict, drawn: list[tuple[str, bytes]]) -> str:
    parts = [f"<h2 id=\"{html.escape(name)}\">{html.escape(name)}</h2>"]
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
    metrics = summary.get("metrics") or {}
    rows = [(*_metric_cell(key, value), number(paper_value(key, name), _scale(key))) for key, value in metrics.items()]
    parts.append(html_page.table(("metric", "ours", "paper"), rows) if rows else "<p class=\"muted\">No metrics.</p>")
    for caption, png in drawn:
        parts.append(html_page.figure(caption, png))
    return "<section>\n" + "\n".join(parts) + "\n</section>"


def _run_facts(summary: dict) -> str:
    starts = summary.get("start_values", {})
    values = "; ".join(f"{component}: " + (", ".join(f"{k} = {json.dumps(v)}" for k, v in starts[component].items()) or "defaults")
                       for component in starts)
    return (f"duration {number(summary.get('duration_s'))} s, step {number(summary.get('step_size_s'))} s, "
            f"seed {summary.get('seed')}, wall time {number(summary.get('wall_time_s'))} s, "
            f"real-time factor {number(summary.get('real_time_factor'))}; start values: {values}")


def _scale(key: str) -> float:
    return 100.0 if key.endswith(("_share", "_phase_error")) else 1.0


def _metric_cell(key: str, value: object) -> tuple[str, str]:
    """The metric's label and its value; lists shown by their count and range."""
    label = f"{key} [%]" if _scale(key) != 1.0 else key
    if not isinstance(value, list):
        return label, number(value, _scale(key))
    present = sorted(v for v in value if v is not None)
    if len(present) <= 4:
        return label, ", ".join(number(v) for v in value) or DASH
    return label, (f"{len(value)} values: min {number(present[0])}, median {number(statistics.median(present))}, "
                   f"max {number(present[-1])}")

