"""The figures of the FMUs run alone (docs/plant.md, docs/estimator.md) with fmpy (`python docs/make_figures.py` after `heartlander build`).

Each figure is made from the same call as the docs' command line:
  fmpy simulate fmus/HeartLanderPlant.fmu --stop-time 30 --output-interval 0.01 [--start-values operator.step_interval 3 operator.direct true]
  fmpy simulate fmus/HeartLanderEstimator.fmu --input-file orchestration/runs/data/stepping_tracker.csv --stop-time 20 --output-interval 0.01
"""
from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
from matplotlib.figure import Figure

from orchestration.runs.recording import DATA

HERE = Path(__file__).parent
FMUS = HERE.parent / "fmus"


def plant_alone() -> Figure:
    still = fmpy.simulate_fmu(str(FMUS / "HeartLanderPlant.fmu"), stop_time=30, output_interval=0.01)
    crawl = fmpy.simulate_fmu(str(FMUS / "HeartLanderPlant.fmu"), stop_time=30, output_interval=0.01,
                              start_values={"operator.step_interval": 3.0, "operator.direct": True})
    fig = Figure(figsize=(9, 6.5), dpi=110)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(still["time"], still["tracker.y"], color="0.7", lw=0.8, label="tracker.y (measured)")
    top.plot(still["time"], still["truth.F.y"], color="C0", lw=1.2, label="truth.F.y (noiseless)")
    top.plot(still["time"], still["truth.E.y"], color="C3", lw=1.5, label="truth.E.y (location on the stationary heart)")
    top.set(ylabel="y [mm]", title="fmpy simulate HeartLanderPlant.fmu: the robot still")
    top.legend(loc="upper right", fontsize=8)
    for axis, color in zip("xyz", ("C0", "C1", "C2")):
        bottom.plot(crawl["time"], crawl[f"truth.E.{axis}"] - crawl[f"truth.E.{axis}"][0], color=color,
                    label=f"truth.E.{axis} - start")
    bottom.plot(crawl["time"], crawl["truth.step_count"], "k--", lw=1, label="truth.step_count")
    bottom.set(xlabel="time [s]", ylabel="displacement [mm] / steps",
               title="--start-values operator.step_interval 3 operator.direct true: the robot crawls")
    bottom.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def estimator_alone() -> Figure:
    recorded = np.genfromtxt(DATA, delimiter=",", names=True, deletechars="")
    estimate = fmpy.simulate_fmu(str(FMUS / "HeartLanderEstimator.fmu"), stop_time=20, output_interval=0.01,
                                 input=recorded)
    fig = Figure(figsize=(9, 6.5), dpi=110)
    top, bottom = fig.subplots(2, 1, sharex=True)
    t = estimate["time"]
    top.plot(t, recorded["tracker.x"], color="0.75", lw=0.8, label="tracker.x (input)")
    top.plot(t, recorded["truth.F.x"], color="C0", lw=1, label="truth.F.x")
    top.plot(t, estimate["F.x"], color="C1", lw=1, ls="--", label="F.x (estimate)")
    top.plot(t, recorded["truth.E.x"], color="C3", lw=1.5, label="truth.E.x")
    top.plot(t, estimate["E.x"], color="k", lw=1.2, ls="--", label="E.x (estimate)")
    top.set(ylabel="x [mm]", title="fmpy simulate HeartLanderEstimator.fmu --input-file stepping_tracker.csv")
    top.legend(loc="upper left", fontsize=8, ncol=2)
    error = np.linalg.norm(np.column_stack([estimate[f"E.{a}"] - recorded[f"truth.E.{a}"] for a in "xyz"]), axis=1)
    bottom.semilogy(t, np.maximum(error, 1e-3), color="k", label="|E - truth.E|")
    bottom.axhline(1.0, color="C3", ls=":", lw=1)
    bottom.axhline(0.5, color="C3", ls=":", lw=1)
    bottom.set(xlabel="time [s]", ylabel="error [mm]", title="E converges in about 1.5 s and follows both steps without lag")
    bottom.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    for name, make in (("plant-alone.png", plant_alone), ("estimator-alone.png", estimator_alone)):
        make().savefig(HERE / name)
        print(f"wrote {HERE / name}")
