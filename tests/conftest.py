"""Shared fixtures: the FMUs are built once per test session from the current sources."""
from __future__ import annotations

from pathlib import Path

import pytest

from fmu_common.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir) -> Path:
    return fmu_dir / "HeartLanderPlant.fmu"


@pytest.fixture(scope="session")
def estimator_fmu(fmu_dir) -> Path:
    path = fmu_dir / "HeartLanderEstimator.fmu"
    if not path.exists():
        pytest.fail("the estimator FMU was not built")
    return path
