"""The command line's bounds: a bad value, a run too large for memory, an Integer beyond
FMI's 32 bits, a file that is too large or no regular file (/dev/zero, a FIFO): one line on
stderr, exit status 1, refused before anything is allocated or read."""
from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import pytest
from command_line import heartlander, one_line

from orchestration import cli
from orchestration.cosim.master import CoSimulation
from orchestration.limits import MAX_FILE_BYTES, MAX_POINTS, LimitError, check_points, open_bounded, points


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


# --- files: bounded, regular, read only once checked ----------------------------------------------

REPLAY = 'kind = "replay"\ndescription = "x"\nduration = 10.0\nstep_size = 0.04\n[replay]\nfile = "{file}"\npoint = 0\n'


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "pipe.csv"
    os.mkfifo(path)
    return path


def test_a_replay_file_that_is_dev_zero_is_refused_before_a_byte_is_read(fmu_dir, tmp_path, capfd):
    scenario = tmp_path / "zero.toml"
    scenario.write_text(REPLAY.format(file="/dev/zero"))
    done = heartlander(capfd, "run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path), cwd=tmp_path)
    one_line(done, "/dev/zero", "device")


def test_a_replay_file_that_is_a_fifo_is_refused_without_waiting_for_a_writer(fmu_dir, tmp_path, fifo, capfd):
    scenario = tmp_path / "fifo.toml"
    scenario.write_text(REPLAY.format(file=fifo))
    one_line(heartlander(capfd, "run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path), cwd=tmp_path),
            str(fifo), "a FIFO")


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "/proc/self/status"])
def test_a_scenario_file_that_is_no_regular_file_is_refused(fmu_dir, tmp_path, fifo, target, capfd):
    path = str(fifo) if target == "fifo" else target
    link = tmp_path / "link.toml"
    link.symlink_to(path)  # by a name that looks like a scenario, too
    for name in (path, str(link)):
        one_line(heartlander(capfd, "run", name, "--fmus", str(fmu_dir), "--out", str(tmp_path), cwd=tmp_path), name)


def test_a_file_beyond_its_bound_is_refused_by_size(fmu_dir, tmp_path, monkeypatch, capsys):
    big = tmp_path / "big.csv"
    big.write_text("time,point0.x,point0.y,point0.z\n" + "0,0,0,0\n" * 1000)
    scenario = tmp_path / "big.toml"
    scenario.write_text(REPLAY.format(file=big))
    monkeypatch.setitem(MAX_FILE_BYTES, "csv", 4096)
    tracemalloc.start()
    try:
        assert cli.main(["run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path)]) == 1
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "big.csv: 8,032 bytes; a CSV file may hold at most 4,096" in err[0], err
    monkeypatch.setitem(MAX_FILE_BYTES, "toml", 16)
    assert cli.main(["run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path)]) == 1
    assert "big.toml" in capsys.readouterr().err and peak < 10 * 2**20


def test_open_bounded_checks_the_open_descriptor(tmp_path, fifo):
    (tmp_path / "ok.json").write_text("{}")
    with open_bounded(tmp_path / "ok.json", "json") as file:
        assert file.read() == b"{}"
    for path, words in ((fifo, "a FIFO"), (tmp_path, "a folder"), (Path("/dev/null"), "device")):
        with pytest.raises(LimitError, match=words):
            open_bounded(path, "csv")
    with pytest.raises(FileNotFoundError, match="nosuch.csv"):
        open_bounded(tmp_path / "nosuch.csv", "csv")


def test_report_refuses_run_files_that_are_fifos_or_devices(tmp_path, fifo, capfd):
    (tmp_path / "a.json").write_text('{"scenario": "pipe"}')  # its CSV is the FIFO pipe.csv
    one_line(heartlander(capfd, "report", str(tmp_path), cwd=tmp_path), "pipe.csv", "a FIFO")
    (tmp_path / "a.json").unlink()
    (tmp_path / "b.json").symlink_to("/dev/zero")
    one_line(heartlander(capfd, "report", str(tmp_path), cwd=tmp_path), "b.json", "device")


def test_inputs_and_sweep_specs_are_bounded_too(fmu_dir, tmp_path, fifo, capfd):
    one_line(heartlander(capfd, "inputs", "/dev/zero", "--fmu", str(fmu_dir / "HeartLanderEstimator.fmu"), cwd=tmp_path),
            "/dev/zero")
    spec = tmp_path / "spec.toml"
    os.mkfifo(spec)
    one_line(heartlander(capfd, "sweep", "--spec", str(spec), "--fmus", str(fmu_dir), cwd=tmp_path), "spec.toml", "a FIFO")


def test_an_fmu_that_is_a_fifo_is_refused(fmu_dir, tmp_path, capfd):
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    (fmus / "HeartLanderEstimator.fmu").symlink_to(fmu_dir / "HeartLanderEstimator.fmu")
    os.mkfifo(fmus / "HeartLanderPlant.fmu")
    one_line(heartlander(capfd, "run", "stationary", "--fmus", str(fmus), "--out", str(tmp_path), cwd=tmp_path),
            "HeartLanderPlant.fmu", "a FIFO")


@pytest.mark.parametrize("content, says", [(b"\x00\xff\xfe binary", "not valid TOML"),
                                           (b"duration = [\n", "not valid TOML")])
def test_a_bad_toml_file_is_named(fmu_dir, tmp_path, content, says, capfd):
    scenario = tmp_path / "bad.toml"
    scenario.write_bytes(content)
    one_line(heartlander(capfd, "run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path), cwd=tmp_path),
            "bad.toml", says)


def test_a_bad_replay_csv_is_named(fmu_dir, tmp_path, capfd):
    bad = tmp_path / "frames.csv"
    bad.write_text("time,point0.x,point0.y,point0.z\n0,1,2,x\n")
    scenario = tmp_path / "frames.toml"
    scenario.write_text(REPLAY.format(file=bad))
    one_line(heartlander(capfd, "run", str(scenario), "--fmus", str(fmu_dir), "--out", str(tmp_path), cwd=tmp_path),
            "frames.csv", "could not convert")


def test_an_fmu_that_is_no_fmu_is_named(fmu_dir, tmp_path, capsys):
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    (fmus / "HeartLanderEstimator.fmu").symlink_to(fmu_dir / "HeartLanderEstimator.fmu")
    (fmus / "HeartLanderPlant.fmu").write_bytes(b"not a zip")
    assert cli.main(["run", "stationary", "--fmus", str(fmus), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "HeartLanderPlant.fmu: not an FMU fmpy can read" in err[0], err
