"""The command line's bounds: a bad value, a run too large for memory, an Integer beyond
FMI's 32 bits: one line on stderr, exit status 1, refused before anything is allocated."""
from __future__ import annotations

import tracemalloc

import pytest

from orchestration import cli
from orchestration.cosim.master import CoSimulation
from orchestration.limits import MAX_POINTS, LimitError, check_points, points


def run_cli(argv: list[str], capsys) -> tuple[int, list[str]]:
    status = cli.main(argv)
    return status, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("line, message", [
    ("duration = 1e7", "communication points"), ("duration = 3e5", "communication points"),
    ("step_size = 1e-7", "communication points"), ("step_size = 5e-324", "communication points"),
    ("seed = 4294967301", "32-bit"), ("seed = -1", "non-negative"), ("duration = nan", "positive"),
])
def test_a_bad_scenario_value_is_one_line_and_exit_1(fmu_dir, tmp_path, capsys, line, message):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(f'description = "x"\n{line}\n')
    status, err = run_cli(["run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path)], capsys)
    assert status == 1 and len(err) == 1 and message in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "bad.csv").exists()


@pytest.mark.parametrize("argv, message", [
    (["run", "stationary", "--set", f"plant.seed={2**32 + 5}"], "32-bit"),
    (["run", "stationary", "--set", "plant.slip.count=-2147483649"], "32-bit"),
    (["run", "stationary", "--set", "estimator.gate.position=nan"], "finite"),
    (["sweep", "stationary", "--n", str(10**12)], "number of runs"),
    (["sweep", "stationary", "--n", "1e12"], "invalid int value"),
    (["sweep", "stationary", "--n", "2", "--duration", "1e9"], "communication points"),
    (["sweep", "stationary", "--n", "2", "--vary", f"plant.seed=randint(0,{2**32 + 5})"], "32-bit"),
    (["sweep", "stationary", "--n", "2", "--vary", "plant.cardiac.frequency=uniform(1,inf)"], "finite"),
    (["sweep", "stationary", "--n", "2", "--workers", "0"], "--workers"),
    (["run"], "required"),
])
def test_a_bad_command_line_value_is_one_line_and_exit_1(fmu_dir, tmp_path, capsys, argv, message):
    status, err = run_cli(argv + ["--fmus", str(fmu_dir), "--out", str(tmp_path / "out")], capsys)
    assert status == 1 and len(err) == 1 and message in err[0], err


def test_the_points_bound():
    assert points(30.0, 0.01) == 3001 and points(1.0, 5e-324) == float("inf")
    assert check_points(MAX_POINTS - 1, 1.0, "x") == MAX_POINTS
    with pytest.raises(LimitError, match="communication points"):
        check_points(MAX_POINTS, 1.0, "x")


def test_the_master_refuses_a_record_too_large_before_allocating_it(plant_fmu, estimator_fmu):
    with CoSimulation(plant_fmu, estimator_fmu, step_size=0.01) as cosim:
        tracemalloc.start()
        try:
            with pytest.raises(LimitError, match="communication points"):
                cosim.run(1e7)  # 1e9 points: 276 GiB
            cosim.step_size = 1e-7
            with pytest.raises(LimitError):
                cosim.run(30.0)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < 10 * 2**20, f"{peak / 2**20:.0f} MiB allocated before refusing"
        cosim.step_size = 0.01
        assert cosim.run(0.5).error is None  # and the loop still runs
