"""A run's files in the FMI hosts' own convention, fed back to the estimator FMU by fmpy and
fmusim; the library's failed runs; the command line's checks of what it is given.

The run's CSV holds the variable names alone in its header; its units and Enumeration items
are in the run's JSON. `fmpy simulate --input-file` takes the run's CSV as it is (fmpy ignores
the columns that name no input); fmusim refuses such a column ("Variable truth.E.x not
found."), so it gets `heartlander inputs`'s file of the estimator's inputs alone. Both give
the estimator outputs of the run: Booleans, Integers and Enumerations equal, Reals to 1e-9
(fmpy and fmusim interpolate Real inputs linearly; at a sample time that gives the sample
again, but for the last bits: measured 1.6e-13 mm).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from command_line import heartlander, one_line
from fmpy import read_model_description

from fmu_common.host_env import native_env
from orchestration import cli
from orchestration.cosim import native_hosts
from orchestration.cosim.record import MissingColumn, Record, RecordError
from orchestration.runs import replay
from orchestration.runs.recording import DATA
from orchestration.runs.runner import run_scenario
from orchestration.runs.scenarios import load
from orchestration.runs.simulation import RunError, simulate

STOP = 30.0


@pytest.fixture(scope="module")
def stepping_run(fmu_dir, tmp_path_factory) -> Path:
    """The stepping scenario's run files, written by `heartlander run`."""
    out = tmp_path_factory.mktemp("stepping")
    assert cli.main(["run", "stepping", "--fmus", str(fmu_dir), "--out", str(out)]) == 0
    return out


def estimator_outputs(fmu: Path) -> dict[str, str]:
    return {v.name: v.type for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"}


def assert_same_outputs(run: Record, replayed: Record, types: dict[str, str]) -> None:
    assert len(replayed.time) == len(run.time) and np.allclose(replayed.time, run.time, rtol=0, atol=1e-9)
    for name, kind in types.items():
        difference = np.nanmax(np.abs(replayed[name] - run[name]))
        assert np.array_equal(np.isnan(replayed[name]), np.isnan(run[name])), name
        assert difference <= (1e-9 if kind == "Real" else 0.0), (name, difference)


# --- the CSV convention --------------------------------------------------------------------------

def test_a_runs_csv_header_holds_the_names_alone_and_its_json_the_units_and_items(stepping_run, estimator_fmu):
    header = (stepping_run / "stepping.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "tracker.x" in header and "status" in header and "truth.gait_phase" in header
    assert all("[" not in name and "{" not in name and " " not in name for name in header)
    summary = json.loads((stepping_run / "stepping.json").read_text())
    assert list(summary["units"]) == header
    assert summary["units"]["tracker.x"] == "mm" and summary["units"]["time"] == "s"
    assert summary["enumerations"]["status"]["COASTING"] == 6
    record = Record.read_csv(stepping_run / "stepping.csv")
    assert record.units["E.x"] == "mm" and record.enumerations["truth.gait_phase"]["ATTACH_BACK"] == 6
    assert record.source == stepping_run / "stepping.csv"


def test_a_record_reads_back_bit_for_bit_with_integers_written_as_integers(tmp_path):
    data = np.array([[0.0, 0.1 + 0.2, 1.0, -0.0, np.nan], [0.01, 1e-300, 0.0, 3.0, np.inf]])
    record = Record(["time", "x", "flag", "count", "odd"], {"time": "s", "x": "mm"}, data,
                    enumerations={"count": {"A": 0, "B": 3}})
    record.write_csv(tmp_path / "r.csv")
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "time,x,flag,count,odd" and lines[1] == "0,0.30000000000000004,1,-0,nan"
    back = Record.read_csv(tmp_path / "r.csv")
    assert np.array_equal(back.data, data, equal_nan=True) and np.signbit(back["count"][0])
    assert back.units == {"time": "s", "x": "mm", "flag": "", "count": "", "odd": ""}
    assert back.enumerations == {"count": {"A": 0, "B": 3}}


def test_a_csv_without_its_json_reads_with_empty_units_and_fmpys_quoted_booleans_read_too(tmp_path):
    (tmp_path / "f.csv").write_text('"time","x","on"\n0,1.5,True\n0.01,2.5,False\n')
    record = Record.read_csv(tmp_path / "f.csv")
    assert record.columns == ["time", "x", "on"] and record.units == {"time": "", "x": "", "on": ""}
    assert record["on"].tolist() == [1.0, 0.0] and record.enumerations == {}


def test_the_shipped_tracker_record_is_in_the_same_convention(stepping_run, estimator_fmu):
    shipped = Record.read_csv(DATA)
    run = Record.read_csv(stepping_run / "stepping.csv")
    header = DATA.read_text().splitlines()[0].split(",")
    assert header == shipped.columns and header[0] == "time"
    for name in shipped.columns:  # the same names, units and items as a run's columns of that name
        assert shipped.units[name] == run.units[name], name
    assert shipped.enumerations["truth.gait_phase"] == run.enumerations["truth.gait_phase"]
    discrete = [n for n, v in {v.name: v for v in read_model_description(str(estimator_fmu)).modelVariables}.items()
                if v.causality == "input" and v.type != "Real"]
    rows = [line.split(",") for line in DATA.read_text().splitlines()[1:3]]
    for name in discrete:  # Booleans as 0/1 in both, as fmusim requires
        assert rows[0][header.index(name)] in ("0", "1"), name
    run_rows = [line.split(",") for line in (stepping_run / "stepping.csv").read_text().splitlines()[1:3]]
    run_header = (stepping_run / "stepping.csv").read_text().splitlines()[0].split(",")
    assert all(run_rows[0][run_header.index(n)] in ("0", "1") for n in discrete)


def test_fmpy_simulate_on_a_runs_csv_gives_the_runs_estimator_outputs(stepping_run, estimator_fmu, tmp_path):
    out = tmp_path / "fmpy.csv"
    done = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(estimator_fmu),
                           "--input-file", str(stepping_run / "stepping.csv"), "--stop-time", str(STOP),
                           "--output-interval", "0.01", "--start-values", "synchronize", "false",  # stepping's
                           "--output-file", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "missing input" not in done.stdout + done.stderr  # every input found by its name
    assert_same_outputs(Record.read_csv(stepping_run / "stepping.csv"), Record.read_csv(out),
                        estimator_outputs(estimator_fmu))


def test_fmusim_on_the_runs_input_file_gives_the_runs_estimator_outputs(stepping_run, estimator_fmu, tmp_path):
    try:
        fmusim = native_hosts.fmusim_executable()
    except native_hosts.HostError as error:
        pytest.skip(str(error))
    inputs = tmp_path / "inputs.csv"
    assert cli.main(["inputs", str(stepping_run / "stepping.csv"), "--fmu", str(estimator_fmu),
                     "--out", str(inputs)]) == 0
    names = {v.name for v in read_model_description(str(estimator_fmu)).modelVariables if v.causality == "input"}
    header = inputs.read_text().splitlines()[0].split(",")
    assert header[0] == "time" and set(header[1:]) == names  # only inputs: fmusim refuses any other column
    out = tmp_path / "fmusim.csv"
    done = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", "0.01",
                           "--start-value", "synchronize", "false", "--input-file", str(inputs),
                           "--output-file", str(out), str(estimator_fmu)],
                          env=native_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr + done.stdout
    assert_same_outputs(Record.read_csv(stepping_run / "stepping.csv"), Record.read_csv(out),
                        estimator_outputs(estimator_fmu))
    refused = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "0.1", "--input-file",
                              str(stepping_run / "stepping.csv"), str(estimator_fmu)],
                             env=native_env(), capture_output=True, text=True, timeout=600)
    assert refused.returncode != 0 and "not found" in refused.stderr + refused.stdout  # why the inputs file


# --- the library: a failed run raises ----------------------------------------------------------

BAD_PLANT = {"robot.step_length": 30.0}  # within its bounds, refused by the plant at its first step


def test_a_failed_run_raises_with_the_partial_record_unless_asked_for_it(plant_fmu, estimator_fmu):
    with pytest.raises(RunError, match="robot.step_length") as failure:
        simulate(plant_fmu, estimator_fmu, 1.0, 0.01, BAD_PLANT)
    assert isinstance(failure.value.record, Record) and len(failure.value.record.time) == 1
    assert failure.value.record.error == str(failure.value)
    record = simulate(plant_fmu, estimator_fmu, 1.0, 0.01, BAD_PLANT, raise_on_error=False)
    assert record.error is not None and len(record.time) == 1
    assert simulate(plant_fmu, estimator_fmu, 0.1, 0.01).error is None


def test_a_failed_run_scenario_writes_its_files_then_raises_and_logs(fmu_dir, tmp_path, caplog):
    scenario = load("stationary", None)
    scenario.plant.update(BAD_PLANT)
    with caplog.at_level("INFO", logger="heartlander"), pytest.raises(RunError) as failure:
        run_scenario(scenario, fmu_dir, tmp_path, show_progress=False)
    assert failure.value.summary["error"] and (tmp_path / "stationary.csv").exists()
    assert json.loads((tmp_path / "stationary.json").read_text())["error"] == failure.value.summary["error"]
    assert any(r.name == "heartlander" and "stationary failed" in r.getMessage() for r in caplog.records)
    summary = run_scenario(scenario, fmu_dir, tmp_path, show_progress=False, raise_on_error=False)
    assert summary["error"]


def test_a_failed_replay_raises_unless_asked(estimator_fmu):
    frames = replay.ReplayInputs(np.arange(3) * 0.04, {"tracker.x": np.zeros(3), "tracker.y": np.zeros(3),
                                                       "tracker.z": np.zeros(3)})
    with pytest.raises(RunError) as failure:
        replay.simulate(estimator_fmu, frames, 0.0)  # a zero step: refused by the FMU
    assert failure.value.record.error
    assert replay.simulate(estimator_fmu, frames, 0.0, raise_on_error=False).error


# --- the command line ----------------------------------------------------------------------------

def test_version_comes_from_the_package_metadata(capsys):
    import importlib.metadata
    with pytest.raises(SystemExit) as done:
        cli.make_parser().parse_args(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"heartlander {importlib.metadata.version('heartlander')}"
    assert cli.main(["--version"]) == 0


@pytest.mark.parametrize("out", ["", "  ", "file"])
def test_out_must_name_a_folder(fmu_dir, tmp_path, capsys, out):
    (tmp_path / "file").write_text("x")
    target = out if out != "file" else str(tmp_path / "file")
    assert cli.main(["run", "stationary", "--fmus", str(fmu_dir), "--out", target]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "folder" in err[0], err
    assert not list(Path.cwd().glob("stationary.*"))


@pytest.mark.parametrize("assignment", ["x=1\nx=2", "plant.seed=1\nplant.seed=2", "plant.seed=1 # two",
                                        "plant.seed=[1, 2]", "plant.seed=1, plant.x=2", 'plant.seed="3"'])
def test_set_takes_one_name_and_value_and_nothing_else(fmu_dir, tmp_path, capsys, assignment):
    assert cli.main(["run", "stationary", "--fmus", str(fmu_dir), "--out", str(tmp_path), "--set", assignment]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "NAME=VALUE" in err[0] or "not one number" in err[0], err
    assert not (tmp_path / "stationary.csv").exists()


def test_a_failed_run_says_so_in_one_line_and_never_wrote(fmu_dir, tmp_path, capfd):
    done = heartlander(capfd, "run", "stationary", "--fmus", str(fmu_dir), "--out", str(tmp_path),
                       "--set", "plant.robot.step_length=30", cwd=tmp_path)
    line = one_line(done)
    assert "robot.step_length" in line and "stationary.csv" in line
    assert "wrote" not in done.stdout


def test_a_start_value_out_of_bounds_is_refused_in_one_line_before_the_run(fmu_dir, tmp_path, capfd):
    done = heartlander(capfd, "run", "stationary", "--fmus", str(fmu_dir), "--out", str(tmp_path),
                       "--set", "plant.cardiac.frequency=-1", cwd=tmp_path)
    assert "cardiac.frequency = -1 is outside its range (0, 5]" in one_line(done)
    assert "wrote" not in done.stdout


def test_verbose_shows_the_librarys_messages(fmu_dir, tmp_path, capfd):
    done = heartlander(capfd, "--verbose", "run", "stationary", "--fmus", str(fmu_dir), "--out", str(tmp_path),
                       "--set", "plant.robot.step_length=30", cwd=tmp_path)
    assert done.returncode == 1 and "heartlander: stationary failed" in done.stderr


# --- heartlander report on malformed run files ---------------------------------------------------

@pytest.fixture
def run_dir(stepping_run, tmp_path) -> Path:
    for suffix in (".csv", ".json"):
        (tmp_path / f"stepping{suffix}").write_bytes((stepping_run / f"stepping{suffix}").read_bytes())
    return tmp_path


def _drop_column(csv: Path, name: str) -> None:
    lines = [line.split(",") for line in csv.read_text().splitlines()]
    i = lines[0].index(name)
    csv.write_text("\n".join(",".join(row[:i] + row[i + 1:]) for row in lines) + "\n")


def _summary(run_dir: Path, **changes) -> None:
    path = run_dir / "stepping.json"
    path.write_text(json.dumps(json.loads(path.read_text()) | changes))


@pytest.mark.parametrize("case, named, says", [
    ("missing column", "stepping.csv", "no column 'E.x'"),
    ("missing column, no units", "stepping.csv", "no column 'E.x'"),
    ("a list", "stepping.json", "got a list"),
    ("metrics a string", "stepping.json", "'metrics' must be"),
    ("duration a string", "stepping.json", "'duration_s' must be a number"),
    ("scenario a path", "stepping.json", "'scenario' must be a plain name"),
    ("not JSON", "stepping.json", "not valid JSON"),
    ("binary CSV", "stepping.csv", "stepping.csv"),
    ("a value no number", "stepping.csv", "could not convert"),
    ("a row too long", "stepping.csv", "the number of columns changed"),
])
def test_report_answers_a_malformed_run_file_in_one_line_naming_it(run_dir, case, named, says, capfd):
    csv, summary = run_dir / "stepping.csv", run_dir / "stepping.json"
    if case.startswith("missing column"):
        _drop_column(csv, "E.x")
        if case.endswith("no units"):  # nothing lists the columns: the figure that needs it names the file
            data = json.loads(summary.read_text())
            summary.write_text(json.dumps({k: v for k, v in data.items() if k not in ("units", "enumerations")}))
    elif case == "a list":
        summary.write_text("[1, 2, 3]\n")
    elif case == "metrics a string":
        _summary(run_dir, metrics="x")
    elif case == "duration a string":
        _summary(run_dir, duration_s="long")
    elif case == "scenario a path":
        _summary(run_dir, scenario="../elsewhere")
    elif case == "not JSON":
        summary.write_text("{\"scenario\": ")
    elif case == "binary CSV":
        csv.write_bytes(b"time,x\n\xff\xfe\x00\x01\n")
        _summary(run_dir, units={})
    elif case == "a row too long":
        csv.write_text(csv.read_text().replace("\n0.01,", "\n0.01,7,", 1))
    else:
        csv.write_text(csv.read_text().replace("\n0.01,", "\nabc,", 1))
        _summary(run_dir, units={})
    line = one_line(heartlander(capfd, "report", str(run_dir), cwd=run_dir))
    assert named in line and says in line, line


def test_report_of_the_intact_run_files_is_written(run_dir, capfd):
    done = heartlander(capfd, "report", str(run_dir), cwd=run_dir, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (run_dir / "report.html").exists() and done.stdout.startswith("wrote ")


def test_missing_column_names_the_file_it_was_read_from(run_dir):
    _drop_column(run_dir / "stepping.csv", "E.x")
    _summary(run_dir, units={})
    record = Record.read_csv(run_dir / "stepping.csv")
    with pytest.raises(MissingColumn, match="no column 'E.x' in .*stepping.csv"):
        record["E.x"]
    with pytest.raises(KeyError):  # still a mapping's KeyError
        record["E.x"]
    assert record.get("E.x") is None


def test_a_csv_that_lacks_a_column_its_json_lists_is_refused(run_dir):
    _drop_column(run_dir / "stepping.csv", "F.y")
    with pytest.raises(RecordError, match=r"stepping.csv: no column 'F.y' \(listed in stepping.json\)"):
        Record.read_csv(run_dir / "stepping.csv")
