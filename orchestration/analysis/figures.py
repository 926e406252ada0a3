"""The paper's figures (Figs. 2-7), drawn from recorded run tables.

Each `figN_*` function takes a table (a name -> column mapping with a `time` column, as
`Record.read_csv` returns) and returns a matplotlib Figure; `save` writes it as PNG.
Figures are built without pyplot, so they draw on the Agg canvas and need no display.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy import signal

from . import baseline
from . import metrics as m
from .signals import Run, respiration_rate

DPI = 110
WIDTH = 8.0
AXES = "xyz"
HARMONICS = 5  # heart-rate harmonics marked on the spectrum (the EKF models five)
SPECTRUM_MAX_HZ = 6.5

MEASURED = {"color": "0.72", "lw": 0.7, "label": "measured (tracker)"}
TRUE_F = {"color": "black", "lw": 1.1, "label": "true F"}
EST_F = {"color": "tab:red", "lw": 1.1, "ls": "--", "label": "estimated F"}
TRUE_E = {"color": "tab:green", "lw": 1.6, "label": "true E"}
EST_E = {"color": "tab:blue", "lw": 1.3, "ls": "--", "label": "estimated E"}
BASELINE = {"color": "tab:orange", "lw": 1.4, "label": "low-pass/notch baseline"}
TRUE_R = {"color": "black", "lw": 1.1, "label": "true R"}
EST_R = {"color": "tab:red", "lw": 1.1, "ls": "--", "label": "reconstructed R"}
TRUE_C = {"color": "tab:green", "lw": 1.1, "label": "true C"}
EST_C = {"color": "tab:blue", "lw": 1.1, "ls": "--", "label": "reconstructed C"}


def save(fig: Figure, path: Path) -> Path:
    """Write the figure as a PNG (folders created, no software metadata); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png", metadata={"Software": None})
    return path


def fig2_tracker_spectrum(table: Mapping) -> Figure:
    """Fig. 2: the measured IS position over the run (top) and its power spectrum (bottom)."""
    t, y = np.asarray(table["time"]), np.asarray(table["tracker.y"])
    fig, (top, bottom) = _figure("Fig. 2 - IS position of the robot on the beating heart", 2, sharex=False)
    top.plot(t, y, color="tab:blue", lw=0.7, label="tracker y (IS axis)")
    _labels(top, "Measured IS position", "time [s]", "position [mm]")
    frequency, power, resp, heart = spectrum(table)
    bottom.semilogy(frequency, power, color="tab:blue", lw=0.9, label="tracker y")
    bottom.axvline(resp, color="tab:green", ls="--", lw=1.2, label=f"respiration {resp:.2f} Hz")
    for k in range(1, HARMONICS + 1):
        bottom.axvline(k * heart, color="tab:red", ls=":", lw=1.2,
                       label=f"heart rate {heart:.2f} Hz and harmonics" if k == 1 else None)
    bottom.set_xlim(0.0, SPECTRUM_MAX_HZ)
    _labels(bottom, "Power spectrum of the IS position", "frequency [Hz]", "power [mm²]")
    return fig


def spectrum(table: Mapping) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The IS position's power spectrum up to SPECTRUM_MAX_HZ (frequency, power) and the
    respiration and heart rates [Hz]."""
    t, y = np.asarray(table["time"]), np.asarray(table["tracker.y"])
    frequency, power = signal.periodogram(y, fs=1.0 / _step(t), window="hann", detrend="constant",
                                          scaling="spectrum")
    shown = (frequency > 0) & (frequency <= SPECTRUM_MAX_HZ)
    return frequency[shown], power[shown], _rate(table, "resp_rate"), _rate(table, "heart_rate")


def fig3_stationary(table: Mapping, first: float = 10.0) -> Figure:
    """Fig. 3: IS measured, true and estimated position (top), reconstructed cycles (bottom)."""
    part = until(table, first)
    t = part["time"]
    fig, (top, bottom) = _figure(f"Fig. 3 - Stationary robot, IS axis, first {first:g} s", 2)
    top.plot(t, part["tracker.y"], **MEASURED)
    top.plot(t, part["truth.F.y"], **TRUE_F)
    top.plot(t, part["F.y"], **EST_F)
    top.plot(t, part["truth.E.y"], **TRUE_E)
    top.plot(t, part["E.y"], **EST_E)
    _labels(top, "Measured and estimated position", None, "y [mm]")
    for name, style in (("truth.R.y", TRUE_R), ("R.y", EST_R), ("truth.C.y", TRUE_C), ("C.y", EST_C)):
        bottom.plot(t, part[name], **style)
    _labels(bottom, "Respiration and cardiac cycles reconstructed from the Fourier series",
            "time [s]", "y [mm]")
    return fig


def fig4_stepping_position(table: Mapping) -> Figure:
    """Fig. 4: measured, true and estimated position in x, y and z, steps and slips shaded."""
    return _per_axis(table, "Fig. 4 - Position while the robot steps", lambda axis: (
        (f"tracker.{axis}", MEASURED), (f"truth.F.{axis}", TRUE_F), (f"F.{axis}", EST_F),
        (f"truth.E.{axis}", TRUE_E), (f"E.{axis}", EST_E)))


def fig5_stepping_cycles(table: Mapping) -> Figure:
    """Fig. 5: reconstructed respiration and cardiac cycles in x, y and z, with the truth."""
    return _per_axis(table, "Fig. 5 - Reconstructed cycles while the robot steps", lambda axis: (
        (f"truth.R.{axis}", TRUE_R), (f"R.{axis}", EST_R), (f"truth.C.{axis}", TRUE_C), (f"C.{axis}", EST_C)))


def _per_axis(table: Mapping, title: str, lines) -> Figure:
    """One panel per axis, each with the (column, style) pairs `lines(axis)` gives, steps and
    slips shaded."""
    t = np.asarray(table["time"])
    fig, axes = _figure(title, 3, height=7.0)
    for ax, axis in zip(axes, AXES):
        for name, style in lines(axis):
            ax.plot(t, table[name], **style)
        _shade_motion(ax, table)
        ax.set_ylabel(f"{axis} [mm]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    _figure_legend(fig, axes[0])
    return fig


def fig6_ekf_vs_baseline(table: Mapping, max_steps: int = 4,
                         before: float = 0.8, after: float = 2.4) -> Figure:
    """Fig. 6: displacement along each step of true E, EKF E and the baseline filter, lags annotated.

    Lags are the run's step lags as its metrics have them (`signals.Run`) when they are one
    per step, else (a step left out for a slip) every step's, slips not excluded.
    """
    t = np.asarray(table["time"])
    E, E_true = m.vectors(table, "E."), m.vectors(table, "truth.E.")
    tracker = m.vectors(table, "tracker.")
    filtered = baseline.apply(tracker, 1.0 / _step(t), respiration_rate(table))
    steps = steps_of(E_true, m.extending(table))
    if not steps:
        raise ValueError("fig6_ekf_vs_baseline: the run has no complete step")
    ekf_lags, baseline_lags = lags_of(table, len(steps), t, E, E_true, filtered)
    shown = steps[:max_steps]
    fig = Figure(figsize=(WIDTH, 5.0), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, len(shown), sharey=True, squeeze=False)[0]
    fig.suptitle("Fig. 6 - EKF against the low-pass/notch baseline during steps")
    for k, (ax, (start, begin, direction, length)) in enumerate(zip(axes, shown)):
        window = (t >= t[start] - before) & (t <= t[start] + after)
        for samples, style in ((tracker, MEASURED), (E_true, TRUE_E), (filtered, BASELINE), (E, EST_E)):
            ax.plot(t[window], (samples[window] - begin) @ direction, **style)
        ax.axhline(length / 2, color="0.4", ls=":", lw=1.0, label="half step")
        ax.text(0.97, 0.05, f"EKF lag {1000 * ekf_lags[k]:.1f} ms\nbaseline lag {baseline_lags[k]:.2f} s",
                transform=ax.transAxes, ha="right", va="bottom",
                bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85})
        _labels(ax, f"Step {k + 1} at {t[start]:.1f} s", "time [s]",
                "displacement along the step [mm]" if k == 0 else None, legend=False)
    _figure_legend(fig, axes[0])
    return fig


def fig7_phase_histograms(unsync_table: Mapping, sync_table: Mapping, windows: Mapping[str, float]) -> Figure:
    """Fig. 7: normalized histograms of the true phases at step onsets, unsynchronized (top)
    and synchronized (bottom), the acceptable windows dashed and their share in the titles."""
    fig = Figure(figsize=(WIDTH, 6.5), dpi=DPI, layout="constrained")
    axes = fig.subplots(2, 2)
    fig.suptitle("Fig. 7 - True physiological phase at step onsets")
    cycles = (("respiration", "truth.resp_phase", (-1.0, 1.0), "resp"),
              ("cardiac", "truth.cardiac_phase", (0.0, 1.0), "cardiac"))
    for row, (label, table) in zip(axes, (("unsynchronized", unsync_table), ("synchronized", sync_table))):
        starts = m.onsets(m.extending(table))
        for ax, (cycle, column, span, key) in zip(row, cycles):
            lower, upper = windows[f"window.{key}.lower"], windows[f"window.{key}.upper"]
            phases = np.asarray(table[column])[starts]
            _phase_histogram(ax, phases, span, (lower, upper))
            share = m.window_share(phases, lower, upper)
            _labels(ax, f"{cycle}, {label}: {_percent(share)} in window", f"{cycle} phase",
                    "share of steps", legend=False)
    _figure_legend(fig, axes[0, 0])
    return fig


def _figure(title: str, rows: int, height: float = 6.0, sharex: bool = True) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(WIDTH, height), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=sharex)
    fig.suptitle(title)
    return fig, axes


def _labels(ax, title: str, xlabel: str | None, ylabel: str | None, legend: bool = True) -> None:
    ax.set_title(title)
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=9, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def _figure_legend(fig: Figure, ax) -> None:
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize=9)


def motion_spans(table: Mapping) -> list[tuple[str, str, list[tuple[float, float]]]]:
    """(label, colour, [(start, end) time]) of the steps (extension phases) and of the slips."""
    t = np.asarray(table["time"])
    shading = ((m.extending(table), "tab:purple", "step (extension)"),
               (np.asarray(table["truth.slipping"]) > 0.5, "tab:red", "slip"))
    return [(label, color, [(float(t[start]), float(t[stop - 1])) for start, stop in m.runs(mask)])
            for mask, color, label in shading]


def _shade_motion(ax, table: Mapping) -> None:
    """Shade the steps (extension phases) and the slips."""
    for label, color, spans in motion_spans(table):
        for i, (start, end) in enumerate(spans):
            ax.axvspan(start, end, color=color, alpha=0.15, lw=0, label=label if i == 0 else None)


def steps_of(E_true: np.ndarray, extension: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """(onset index, true E before, unit direction, length) of each step `metrics.step_lags` scores."""
    steps = []
    for start, stop in m.runs(extension):
        if start == 0 or stop >= len(E_true):
            continue
        begin = E_true[start - 1]
        length = float(np.linalg.norm(E_true[stop] - begin))
        if length > 0.0:
            steps.append((start, begin, (E_true[stop] - begin) / length, length))
    return steps


def lags_of(table: Mapping, count: int, t, E, E_true, filtered) -> tuple[list, list]:
    run = Run(table, {})
    if len(run.ekf_lags) == len(run.baseline_lags) == count:
        return run.ekf_lags, run.baseline_lags
    extension = m.extending(table)
    return m.step_lags(t, E, E_true, extension), m.step_lags(t, filtered, E_true, extension, after=5.0)


def _phase_histogram(ax, phases: np.ndarray, span: tuple[float, float], window: tuple[float, float]) -> None:
    bins = np.linspace(*span, 21)
    if len(phases):
        ax.hist(phases, bins=bins, weights=np.full(len(phases), 1.0 / len(phases)),
                color="tab:blue", alpha=0.75, edgecolor="white", label="steps")
    for i, edge in enumerate(window):
        ax.axvline(edge, color="black", ls="--", lw=1.3, label="acceptable window" if i == 0 else None)
    ax.set_xlim(*span)


def _percent(share: float) -> str:
    return f"{100 * share:.0f} %" if np.isfinite(share) else "no steps"


def until(table: Mapping, end: float) -> dict[str, np.ndarray]:
    keep = np.asarray(table["time"]) <= end
    return {name: np.asarray(column)[keep] for name, column in table.items()}


def _step(t: np.ndarray) -> float:
    return float(np.median(np.diff(t)))


def _rate(table: Mapping, name: str) -> float:
    """The phantom's (true) rate over the run, else the measured one [Hz]."""
    column = table.get(f"truth.{name}", table.get(name))
    return float(np.median(column))
