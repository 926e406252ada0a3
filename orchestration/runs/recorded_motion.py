"""The recorded heart motion shipped in orchestration/runs/data: four points on a beating-heart
phantom, tracked in stereo-endoscope video at 25 frames per second (see
orchestration/runs/data/README-heart-phantom-stereo.md for the source and its MIT notice).

The CSV holds `time` [s] (frame k at k / 25 s) and `point<k>.x/y/z` [mm] for k = 0..3,
converted from the MATLAB file's `measures` (12 x 750: rows 3k..3k+2 are point k's x, y, z).
Regenerate it with

    python -m orchestration.runs.recorded_motion ../shared/data/heart-phantom-stereo.mat
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data" / "heart-phantom-stereo.csv"
FRAME_RATE = 25.0  # Hz
POINTS = 4
AXES = "xyz"


@dataclass(frozen=True)
class RecordedMotion:
    time: np.ndarray    # (N,) s
    points: np.ndarray  # (POINTS, N, 3) mm

    @property
    def frame_step(self) -> float:
        return 1.0 / FRAME_RATE

    def point(self, k: int) -> np.ndarray:
        """(N, 3) positions of point k [mm]."""
        if not 0 <= k < len(self.points):
            raise ValueError(f"point must be 0..{len(self.points) - 1}, got {k}")
        return self.points[k]


def columns() -> list[str]:
    return ["time"] + [f"point{k}.{a}" for k in range(POINTS) for a in AXES]


def convert(mat_path: Path, csv_path: Path = DATA) -> Path:
    """Write the CSV from the MATLAB file (positions to 0.1 um, far below the tracks' noise)."""
    from scipy.io import loadmat  # only the conversion needs it
    measures = np.asarray(loadmat(str(mat_path))["measures"], dtype=float)
    if measures.shape[0] != 3 * POINTS:
        raise ValueError(f"{mat_path}: 'measures' must have {3 * POINTS} rows, got {measures.shape}")
    time = np.arange(measures.shape[1]) / FRAME_RATE
    table = np.column_stack([time, measures.T])
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(csv_path, table, delimiter=",", header=",".join(columns()), comments="",
               fmt=["%.2f"] + ["%.4f"] * (3 * POINTS))
    return csv_path


def read(csv_path: Path = DATA) -> RecordedMotion:
    with open(csv_path) as f:
        header = f.readline().strip().split(",")
    if header != columns():
        raise ValueError(f"{csv_path}: expected the columns {','.join(columns())}")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    points = data[:, 1:].reshape(len(data), POINTS, 3).transpose(1, 0, 2)
    return RecordedMotion(data[:, 0], np.ascontiguousarray(points))


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python -m orchestration.runs.recorded_motion MAT_FILE [CSV_FILE]")
    print(f"wrote {convert(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) == 3 else DATA)}")
