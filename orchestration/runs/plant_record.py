"""A test bed heart seen as a recorded track: the plant FMU alone, through FMI, with the robot
still, its `truth.F` sampled at a frame rate with Gaussian noise added, beside the readouts the
plant gives over each frame.

The plant steps at PLANT_STEP; frame k is read at t_k = k x frame_step. A readout's value is
its value at t_k; an event (an R wave, an inspiration) belongs to frame k when it came in any
plant step that ended in (t_k-1, t_k], as an ECG or a ventilator sampled at the frame rate
would report it. The noise is numpy's default generator seeded NOISE_SEED + seed, so a track
is the same on every run for the same FMU and seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cosim.fmi import Component
from .replay import STILL_NO_READOUTS, ReplayInputs
from .scenarios import load

PLANT_STEP = 0.01  # s
FRAME_STEP = 0.04  # s: 25 fps
SECONDS = 30.0
NOISE = 0.1        # mm, the standard deviation added to truth.F per axis
NOISE_SEED = 1000
TRUTH = ("truth.F.x", "truth.F.y", "truth.F.z", "truth.heart_rate")
READOUTS = ("resp_rate", "heart_rate", "ventilator.valid", "ecg.valid", "ecg.r_wave", "ecg.r_wave_valid",
            "ventilator.inspiration", "ventilator.inspiration_valid")
EVENTS = ("ecg.r_wave", "ventilator.inspiration")


@dataclass(frozen=True)
class PlantTrack:
    seed: int
    time: np.ndarray        # (N,) s
    z: np.ndarray           # (N, 3) mm: truth.F plus noise
    truth_F: np.ndarray     # (N, 3) mm
    heart_rate: np.ndarray  # (N,) Hz: truth.heart_rate
    readouts: dict[str, np.ndarray]  # READOUTS by name, (N,) each


def still_settings(scenario: str = "porcine") -> dict[str, object]:
    """A shipped scenario's plant settings without its operator (no steps)."""
    return {name: value for name, value in load(scenario).plant.items() if not name.startswith("operator.")}


def sample(plant_fmu: Path, seed: int, settings: dict[str, object] | None = None, seconds: float = SECONDS,
           frame_step: float = FRAME_STEP, noise: float = NOISE) -> PlantTrack:
    """The plant's heart under `settings` (default: porcine.toml's, still) as a track (module docstring)."""
    every = int(round(frame_step / PLANT_STEP))
    if abs(every * PLANT_STEP - frame_step) > 1e-12 or every < 1:
        raise ValueError(f"frame_step must be a whole number of plant steps ({PLANT_STEP} s), got {frame_step}")
    frames = int(round(seconds / frame_step))  # t_0 .. seconds - frame_step
    start = dict(still_settings() if settings is None else settings) | {"seed": seed}
    comp = Component(plant_fmu, "plant", start)
    try:
        comp.exit_initialization()
        truth, readouts = comp.signals(TRUTH), comp.signals(READOUTS)
        order = [[n for g in readouts for n in g.names].index(name) for name in READOUTS]
        events = [READOUTS.index(name) for name in EVENTS]
        rows, pending = [], np.zeros(len(READOUTS), dtype=bool)
        for i in range(frames * every - every + 1):
            flat = np.array([float(v) for g in readouts for v in comp.get(g)])[order]
            pending[events] |= flat[events] != 0
            if i % every == 0:
                flat[events] = pending[events]
                pending[:] = False
                rows.append(np.concatenate([np.array([float(v) for g in truth for v in comp.get(g)]), flat]))
            if i < frames * every - every:
                comp.do_step(i * PLANT_STEP, PLANT_STEP)
    finally:
        comp.close()
    table = np.array(rows)
    names = [n for g in truth for n in g.names]
    truth_F = table[:, [names.index(f"truth.F.{a}") for a in "xyz"]]
    rng = np.random.default_rng(NOISE_SEED + seed)
    return PlantTrack(seed, np.arange(frames) * frame_step, truth_F + rng.normal(0.0, noise, truth_F.shape), truth_F,
                      table[:, names.index("truth.heart_rate")],
                      {name: table[:, len(TRUTH) + i] for i, name in enumerate(READOUTS)})


def replay_inputs(track: PlantTrack, input_names: list[str], readouts: bool) -> ReplayInputs:
    """The estimator's inputs for the track replayed as a still robot's tracker (replay.py's
    defaults), with the plant's readouts if `readouts`, else none."""
    n = len(track.time)
    columns = {name: np.full(n, float(value)) for name, value in STILL_NO_READOUTS.items() if name in input_names}
    columns.update({f"tracker.{a}": track.z[:, j] for j, a in enumerate("xyz")})
    if readouts:
        columns.update({name: values for name, values in track.readouts.items() if name in input_names})
    return ReplayInputs(track.time, columns)
