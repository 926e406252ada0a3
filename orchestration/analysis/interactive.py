"""The report's figures as plotly figures: zoomable, with the values under the pointer.

The same drawings as `figures.py` (whose PNGs stay beside them for print and the docs), in
the same styles. A time series of more than MAX_POINTS samples is min-max decimated: each of
MAX_POINTS / 2 equal buckets keeps its lowest and its highest sample, so no peak is lost and
a 700 s run at 0.01 s still shows a step (0.07 s a bucket) when zoomed in.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import plotly.graph_objects as go
from matplotlib.colors import to_hex
from plotly.subplots import make_subplots

from . import baseline, figures
from . import metrics as m
from .signals import respiration_rate

MAX_POINTS = 20_000  # per trace
HEIGHT_PER_ROW = 260  # px
_DASH = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}


def decimated(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) as float32, min-max decimated to at most `max_points` samples, in time order."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if len(t) <= max_points:
        return t.astype(np.float32), y.astype(np.float32)
    edges = np.linspace(0, len(t), max_points // 2 + 1).astype(int)
    keep = []
    for start, stop in zip(edges[:-1], edges[1:]):
        if stop > start:
            part = y[start:stop]
            keep += sorted({start + int(np.argmin(part)), start + int(np.argmax(part))})
    index = np.asarray(keep)
    return t[index].astype(np.float32), y[index].astype(np.float32)


def _line(style: Mapping) -> dict:
    return {"color": to_hex(style["color"]), "width": 1.3 * style.get("lw", 1.0), "dash": _DASH[style.get("ls", "-")]}


def _series(fig: go.Figure, t, y, style: Mapping, row: int, col: int = 1, first: bool = True) -> None:
    x, values = decimated(t, y)
    fig.add_trace(go.Scatter(x=x, y=values, mode="lines", name=style["label"], line=_line(style),
                             legendgroup=style["label"], showlegend=first), row=row, col=col)


def _layout(fig: go.Figure, title: str, rows: int) -> go.Figure:
    fig.update_layout(title=title, height=round(120 + HEIGHT_PER_ROW * rows), template="plotly_white",
                      hovermode="x unified", hoverlabel={"namelength": -1}, margin={"l": 60, "r": 20, "t": 80, "b": 50},
                      legend={"orientation": "h", "y": -75 / (HEIGHT_PER_ROW * rows), "yanchor": "top"})
    return fig


def _shade(fig: go.Figure, table: Mapping, rows: int) -> None:
    """The steps and slips as shaded spans on every row (one list of shapes: adding them one by
    one takes plotly a time that grows with their square)."""
    shapes = []
    for label, color, spans in figures.motion_spans(table):
        for start, end in spans:
            for row in range(1, rows + 1):
                axis = "" if row == 1 else str(row)
                shapes.append({"type": "rect", "xref": f"x{axis}", "yref": f"y{axis} domain", "x0": start, "x1": end,
                               "y0": 0, "y1": 1, "fillcolor": to_hex(color), "opacity": 0.15, "line": {"width": 0},
                               "layer": "below"})
        if spans:  # a legend entry for the shading
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="markers", name=label,
                                     marker={"color": to_hex(color), "symbol": "square", "opacity": 0.4}), row=1, col=1)
    fig.update_layout(shapes=[*fig.layout.shapes, *shapes])


def fig2_tracker_spectrum(table: Mapping) -> go.Figure:
    fig = make_subplots(rows=2, cols=1, subplot_titles=("Measured IS position", "Power spectrum of the IS position"))
    _series(fig, table["time"], table["tracker.y"], {"color": "tab:blue", "lw": 0.7, "label": "tracker y (IS axis)"}, 1)
    frequency, power, resp, heart = figures.spectrum(table)
    fig.add_trace(go.Scatter(x=frequency, y=power, mode="lines", name="tracker y spectrum",
                             line={"color": to_hex("tab:blue"), "width": 1.2}), row=2, col=1)
    fig.add_vline(x=resp, line={"color": to_hex("tab:green"), "dash": "dash"}, row=2, col=1,
                  annotation_text=f"respiration {resp:.2f} Hz")
    for k in range(1, figures.HARMONICS + 1):
        fig.add_vline(x=k * heart, line={"color": to_hex("tab:red"), "dash": "dot"}, row=2, col=1,
                      annotation_text=f"{k}× heart rate {heart:.2f} Hz" if k == 1 else f"{k}×")
    fig.update_yaxes(type="log", title_text="power [mm²]", row=2, col=1)
    fig.update_yaxes(title_text="position [mm]", row=1, col=1)
    fig.update_xaxes(title_text="time [s]", row=1, col=1)
    fig.update_xaxes(title_text="frequency [Hz]", range=[0, figures.SPECTRUM_MAX_HZ], row=2, col=1)
    return _layout(fig, "Fig. 2 - IS position of the robot on the beating heart", 2)


def fig3_stationary(table: Mapping, first: float = 10.0) -> go.Figure:
    part = figures.until(table, first)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, subplot_titles=(
        "Measured and estimated position", "Respiration and cardiac cycles reconstructed from the Fourier series"))
    for name, style in (("tracker.y", figures.MEASURED), ("truth.F.y", figures.TRUE_F), ("F.y", figures.EST_F),
                        ("truth.E.y", figures.TRUE_E), ("E.y", figures.EST_E)):
        _series(fig, part["time"], part[name], style, 1)
    for name, style in (("truth.R.y", figures.TRUE_R), ("R.y", figures.EST_R), ("truth.C.y", figures.TRUE_C),
                        ("C.y", figures.EST_C)):
        _series(fig, part["time"], part[name], style, 2)
    fig.update_yaxes(title_text="y [mm]")
    fig.update_xaxes(title_text="time [s]", row=2, col=1)
    return _layout(fig, f"Fig. 3 - Stationary robot, IS axis, first {first:g} s", 2)


def _per_axis(table: Mapping, title: str, lines) -> go.Figure:
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.05)
    for row, axis in enumerate(figures.AXES, start=1):
        for name, style in lines(axis):
            _series(fig, table["time"], table[name], style, row, first=row == 1)
        fig.update_yaxes(title_text=f"{axis} [mm]", row=row, col=1)
    _shade(fig, table, 3)
    fig.update_xaxes(title_text="time [s]", row=3, col=1)
    return _layout(fig, title, 3)


def fig4_stepping_position(table: Mapping) -> go.Figure:
    return _per_axis(table, "Fig. 4 - Position while the robot steps", lambda axis: (
        (f"tracker.{axis}", figures.MEASURED), (f"truth.F.{axis}", figures.TRUE_F), (f"F.{axis}", figures.EST_F),
        (f"truth.E.{axis}", figures.TRUE_E), (f"E.{axis}", figures.EST_E)))


def fig5_stepping_cycles(table: Mapping) -> go.Figure:
    return _per_axis(table, "Fig. 5 - Reconstructed cycles while the robot steps", lambda axis: (
        (f"truth.R.{axis}", figures.TRUE_R), (f"R.{axis}", figures.EST_R), (f"truth.C.{axis}", figures.TRUE_C),
        (f"C.{axis}", figures.EST_C)))


def fig6_ekf_vs_baseline(table: Mapping, max_steps: int = 4,
                         before: float = 0.8, after: float = 2.4) -> go.Figure:
    t = np.asarray(table["time"])
    E, E_true, tracker = m.vectors(table, "E."), m.vectors(table, "truth.E."), m.vectors(table, "tracker.")
    filtered = baseline.apply(tracker, 1.0 / float(np.median(np.diff(t))), respiration_rate(table))
    steps = figures.steps_of(E_true, m.extending(table))
    if not steps:
        raise ValueError("fig6_ekf_vs_baseline: the run has no complete step")
    ekf_lags, baseline_lags = figures.lags_of(table, len(steps), t, E, E_true, filtered)
    shown = steps[:max_steps]
    fig = make_subplots(rows=1, cols=len(shown), shared_yaxes=True,
                        subplot_titles=[f"Step {k + 1} at {t[start]:.1f} s" for k, (start, *_) in enumerate(shown)])
    for k, (start, begin, direction, length) in enumerate(shown):
        window = (t >= t[start] - before) & (t <= t[start] + after)
        for samples, style in ((tracker, figures.MEASURED), (E_true, figures.TRUE_E), (filtered, figures.BASELINE),
                               (E, figures.EST_E)):
            _series(fig, t[window], (samples[window] - begin) @ direction, style, 1, k + 1, first=k == 0)
        fig.add_hline(y=length / 2, line={"color": "#666666", "dash": "dot"}, row=1, col=k + 1)
        fig.add_annotation(text=f"EKF lag {1000 * ekf_lags[k]:.1f} ms<br>baseline lag {baseline_lags[k]:.2f} s",
                           xref=f"x{k + 1 if k else ''} domain", yref=f"y{k + 1 if k else ''} domain",
                           x=0.97, y=0.05, showarrow=False, xanchor="right", yanchor="bottom",
                           bgcolor="rgba(255,255,255,0.85)")
        fig.update_xaxes(title_text="time [s]", row=1, col=k + 1)
    fig.update_yaxes(title_text="displacement along the step [mm]", row=1, col=1)
    return _layout(fig, "Fig. 6 - EKF against the low-pass/notch baseline during steps", 1.6)


def fig7_phase_histograms(unsync_table: Mapping, sync_table: Mapping, windows: Mapping[str, float]) -> go.Figure:
    cycles = (("respiration", "truth.resp_phase", (-1.0, 1.0), "resp"),
              ("cardiac", "truth.cardiac_phase", (0.0, 1.0), "cardiac"))
    runs = (("unsynchronized", unsync_table), ("synchronized", sync_table))
    titles = []
    for label, table in runs:
        starts = m.onsets(m.extending(table))
        for cycle, column, _, key in cycles:
            share = m.window_share(np.asarray(table[column])[starts], windows[f"window.{key}.lower"],
                                   windows[f"window.{key}.upper"])
            titles.append(f"{cycle}, {label}: {_percent(share)} in window")
    fig = make_subplots(rows=2, cols=2, subplot_titles=titles)
    for row, (_, table) in enumerate(runs, start=1):
        starts = m.onsets(m.extending(table))
        for col, (cycle, column, span, key) in enumerate(cycles, start=1):
            phases = np.asarray(table[column])[starts]
            fig.add_trace(go.Histogram(x=phases, xbins={"start": span[0], "end": span[1], "size": (span[1] - span[0]) / 20},
                                       histnorm="probability", name="steps", marker_color=to_hex("tab:blue"),
                                       opacity=0.75, showlegend=row == col == 1), row=row, col=col)
            for edge in (windows[f"window.{key}.lower"], windows[f"window.{key}.upper"]):
                fig.add_vline(x=edge, line={"color": "black", "dash": "dash"}, row=row, col=col)
            fig.update_xaxes(title_text=f"{cycle} phase", range=list(span), row=row, col=col)
            fig.update_yaxes(title_text="share of steps", row=row, col=col)
    return _layout(fig, "Fig. 7 - True physiological phase at step onsets", 2)


def histograms(title: str, panels: list[tuple[str, np.ndarray, str, str]]) -> go.Figure:
    """One histogram per panel (title, finite values, x label, hover text of the panel's metric),
    median and 95th percentile marked."""
    fig = make_subplots(rows=len(panels), cols=1, subplot_titles=[p[0] for p in panels], vertical_spacing=0.6 / len(panels))
    for row, (_, values, xlabel, description) in enumerate(panels, start=1):
        fig.add_trace(go.Histogram(x=values, nbinsx=min(40, max(5, len(values) // 5)), name=xlabel,
                                   marker_color=to_hex("tab:blue"), opacity=0.8, showlegend=False,
                                   hovertemplate=f"%{{x}}: %{{y}} runs<extra>{description}</extra>"), row=row, col=1)
        for q, dash in ((50.0, "solid"), (95.0, "dash")):
            fig.add_vline(x=float(np.percentile(values, q)), line={"color": "black", "dash": dash, "width": 1},
                          row=row, col=1, annotation_text="median" if q == 50 else "95th pct")
        fig.update_xaxes(title_text=xlabel, row=row, col=1)
        fig.update_yaxes(title_text="count", row=row, col=1)
    return _layout(fig, title, len(panels))


def _percent(share: float) -> str:
    return f"{100 * share:.0f} %" if np.isfinite(share) else "no steps"
