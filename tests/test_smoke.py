"""One fast test for each area whose own tests are marked slow: a sweep on a one-worker Dask
cluster, and a second of the stepping scenario in each FMI host against the master. The slow
tests (`pytest -m slow`) show the same at full length."""
from __future__ import annotations

import os

import numpy as np
import pyarrow.parquet as pq
import pytest

from orchestration import cli
from orchestration.cosim import hosts
from orchestration.cosim.master import simulate
from orchestration.cosim.ssp import write_ssp
from orchestration.runs.scenarios import load
from orchestration.sweeps.runner import TABLE_FILE

REQUIRE = os.environ.get("HEARTLANDER_REQUIRE_HOSTS") == "1"
STOP, STEP = 1.0, 0.01
COMPARED = ("E.x", "E.y", "E.z", "truth.E.x", "truth.E.y", "truth.E.z", "F.y")


def test_a_sweep_of_two_runs_on_one_worker_writes_its_table(fmu_dir, tmp_path):
    status = cli.main(["sweep", "crawl", "--n", "2", "--duration", "12", "--workers", "1", "--out", str(tmp_path),
                       "--fmus", str(fmu_dir), "--vary", "plant.seed=randint(1,1000)"])
    assert status == 0
    table = pq.read_table(tmp_path / TABLE_FILE).to_pylist()
    assert [row["run"] for row in table] == [0, 1] and all(row["error"] is None for row in table)
    assert all(row["duration_s"] == 12.0 and row["E_rms_mm"] > 0 for row in table)


@pytest.fixture(scope="module")
def short_reference(plant_fmu, estimator_fmu) -> dict[str, np.ndarray]:
    scenario = load("stepping")
    result = simulate(plant_fmu, estimator_fmu, STOP, STEP, scenario.start_values("plant"),
                      scenario.start_values("estimator"))
    assert result.error is None
    return {name: result[name] for name in ("time", *COMPARED)}


@pytest.mark.parametrize("host", ["fmpy_ssp", "libcosim", "ecospy", "ecos_cli"])
def test_a_second_in_each_host_matches_the_master(host, fmu_dir, tmp_path, short_reference):
    ssp = write_ssp(fmu_dir, tmp_path / "HeartLander.ssp")
    try:
        record = hosts.HOSTS[host](ssp, STOP, STEP, "stepping")
    except hosts.HostError as error:
        (pytest.fail if REQUIRE else pytest.skip)(f"{host} cannot run here: {error}")
    k_ref = np.round(short_reference["time"] / STEP).astype(int)
    k_host = np.round(record["time"] / STEP).astype(int)
    common = np.intersect1d(k_ref, k_host[k_host >= 1])  # Ecos starts the estimator without t0's inputs
    assert len(common) >= STOP / STEP - 1
    tolerance = 5e-7 + 1e-9 if host == "ecos_cli" else 1e-9  # its CSV's 6 decimals
    for name in COMPARED:
        a = short_reference[name][np.searchsorted(k_ref, common)]
        b = record[name][np.searchsorted(k_host, common)]
        assert np.max(np.abs(a - b)) <= tolerance, (host, name)
