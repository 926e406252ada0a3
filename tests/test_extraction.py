"""An FMU instance's extracted folder is removed once nothing uses it (orchestration.cosim.extraction)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestration.cosim.fmi import Component, FmuError
from orchestration.cosim.master import CoSimulation


def test_a_closed_component_leaves_no_folder_and_a_new_one_runs(plant_fmu):
    # the process's first plant instance imports the slave's module from its folder, which so
    # stays until exit (the last test); every later one imports nothing from its own
    Component(plant_fmu, "plant").close()
    first = Component(plant_fmu, "plant")
    folder = first.unzipped
    assert (folder / "modelDescription.xml").exists()
    first.close()
    assert not folder.exists(), "the closed instance's folder is removed"
    first.close()  # a second close does nothing
    second = Component(plant_fmu, "plant")
    other = second.unzipped
    try:
        assert other != folder and other.exists()
        second.exit_initialization()
        second.do_step(0.0, 0.01)
    finally:
        second.close()
    assert not other.exists()


def test_a_refused_start_value_leaves_no_folder(plant_fmu, tmp_path, monkeypatch):
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))  # fmpy extracts into tempfile's folder
    with pytest.raises(FmuError, match="nosuch"):
        Component(plant_fmu, "plant", {"nosuch": 1.0})
    assert list(tmp_path.iterdir()) == []


def test_a_reset_and_a_new_loop_after_a_closed_one_give_the_same_record(plant_fmu, estimator_fmu):
    with CoSimulation(plant_fmu, estimator_fmu) as cosim:
        first = cosim.run(1.0)
        cosim.reset()
        again = cosim.run(1.0)
    with CoSimulation(plant_fmu, estimator_fmu) as cosim:
        folders = [c.unzipped for c in cosim.components.values()]
        fresh = cosim.run(1.0)
    assert not any(f.exists() for f in folders), "a later loop's folders go at its close"
    assert first.error is None and np.array_equal(first.data, again.data) and np.array_equal(first.data, fresh.data)


CHILD = """
import json, sys
from pathlib import Path
from orchestration.cosim.master import CoSimulation
plant, estimator = sys.argv[1:3]
seen = {}
for run in ("first", "second"):
    with CoSimulation(Path(plant), Path(estimator)) as cosim:
        folders = [c.unzipped for c in cosim.components.values()]
        assert cosim.run(0.5).error is None
    seen[run] = {"folders": [str(f) for f in folders], "after_close": [f.exists() for f in folders]}
print(json.dumps(seen))
"""


def test_a_folder_the_fmus_python_was_imported_from_stays_until_the_process_exits(plant_fmu, estimator_fmu):
    # A process that did not import the FMUs' sources runs their packages from the first
    # instances' resources/; every later instance runs those same modules.
    done = subprocess.run([sys.executable, "-c", CHILD, str(plant_fmu), str(estimator_fmu)],
                          capture_output=True, text=True, cwd=Path(__file__).parent.parent)
    assert done.returncode == 0, done.stderr[-2000:]
    seen = json.loads(done.stdout.splitlines()[-1])
    assert seen["first"]["after_close"] == [True, True], "the modules' folders outlive their instances"
    assert seen["second"]["after_close"] == [False, False], "a later instance's folder goes at its close"
    assert not any(Path(f).exists() for run in seen.values() for f in run["folders"]), "all gone at exit"
