"""The three records the candidates are scored on, as (N, 3) tracks at 25 fps.

* in vivo: /work/shared/data/heart-invivo-stereo-600.mat (4 points, 600 frames); frames 0-479
  are the only ones any choice may be tuned on, 480-599 are scored;
* phantom: orchestration/runs/data/heart-phantom-stereo.csv (4 points, 750 frames);
* porcine: the plant core's truth.F under porcine.toml's plant settings with no operator steps,
  stepped at 0.01 s, every 4th sample (25 fps), 0.1 mm of Gaussian noise added (seeds 1-8,
  30 s); truth.heart_rate sampled alongside. Generated once and cached under results/.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
INVIVO = Path("/work/shared/data/heart-invivo-stereo-600.mat")
PHANTOM = ROOT / "orchestration" / "runs" / "data" / "heart-phantom-stereo.csv"
PORCINE_TOML = ROOT / "orchestration" / "runs" / "scenarios" / "porcine.toml"
CACHE = Path(__file__).parent / "results"
FRAME_STEP = 0.04  # s
PORCINE_SECONDS = 30.0
PORCINE_NOISE = 0.1  # mm, added to truth.F
PLANT_STEP = 0.01  # s


@dataclass
class Track:
    name: str
    z: np.ndarray                 # (N, 3) mm
    dt: float = FRAME_STEP
    split: int = 0                # first scored frame
    heart_rate: np.ndarray | None = None  # (N,) truth [Hz] where known
    info: dict = field(default_factory=dict)


def _split(n: int) -> int:
    return int(round(0.8 * n))


def invivo() -> list[Track]:
    from scipy.io import loadmat
    m = np.asarray(loadmat(str(INVIVO))["measures"], dtype=float)
    return [Track(f"invivo{k}", m[3 * k:3 * k + 3].T.copy(), split=_split(m.shape[1])) for k in range(4)]


def phantom() -> list[Track]:
    table = np.loadtxt(PHANTOM, delimiter=",", skiprows=1)
    return [Track(f"phantom{k}", table[:, 1 + 3 * k:4 + 3 * k].copy(), split=_split(len(table)))
            for k in range(4)]


def porcine_settings() -> dict:
    plant = dict(tomllib.loads(PORCINE_TOML.read_text())["plant"])
    for name in [n for n in plant if n.startswith("operator.")]:
        del plant[name]  # no steps
    return plant


def _porcine_truth(seed: int, frame_step: float) -> tuple[np.ndarray, np.ndarray]:
    from plant_fmu.parameters import PlantParameters
    from plant_fmu.plant import Plant
    params = PlantParameters()
    names = {f.metadata["name"]: f.name for f in params.__dataclass_fields__.values() if "name" in f.metadata}
    for name, value in {**porcine_settings(), "seed": seed}.items():
        setattr(params, names[name], value)
    plant = Plant(params)
    every = int(round(frame_step / PLANT_STEP))
    F, rate = [], []
    for i in range(int(round(PORCINE_SECONDS / PLANT_STEP))):
        if i % every == 0:
            F.append([plant.outputs[f"truth.F.{a}"] for a in "xyz"])
            rate.append(plant.outputs["truth.heart_rate"])
        plant.step(PLANT_STEP, False)
    return np.array(F), np.array(rate)


def porcine(seeds: range = range(1, 9), frame_step: float = FRAME_STEP) -> list[Track]:
    """The porcine test bed sampled every `frame_step` s (25 fps by default; 0.01: 100 Hz)."""
    CACHE.mkdir(exist_ok=True)
    tracks = []
    rate_tag = "" if frame_step == FRAME_STEP else f"-{int(round(1 / frame_step))}hz"
    for seed in seeds:
        path = CACHE / f"porcine-seed{seed}{rate_tag}.npz"
        if not path.exists():
            F, rate = _porcine_truth(seed, frame_step)
            noise = np.random.default_rng(1000 + seed).normal(0.0, PORCINE_NOISE, F.shape)
            np.savez(path, F=F, z=F + noise, heart_rate=rate)
        data = np.load(path)
        tracks.append(Track(f"porcine{seed}{rate_tag}", data["z"], dt=frame_step, split=_split(len(data["z"])),
                            heart_rate=data["heart_rate"], info={"truth_F": data["F"]}))
    return tracks
