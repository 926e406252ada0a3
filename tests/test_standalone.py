"""`heartlander build --standalone`: FMUs that carry their own Python (fmu_common/standalone.py).

The slow tests build the standalone FMUs once, then run them in fmusim (HEARTLANDER_FMUSIM) in a
mount namespace where every Python on the machine is hidden (tests/hidden_python.py), against
fmpy in this process to 1e-12; and in a Python host, which keeps its own interpreter.
"""
from __future__ import annotations

import glob
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import shim_builds
from hidden_python import can_hide, hidden, python_folders, without_python
from test_shim import read_fmusim

from fmu_common.host_env import libpython
from fmu_common.standalone import PREFIX, SITE, STDLIB_ZIP, VERSION, StandaloneError, no_execution_tool, stdlib_files

FMUSIM = os.environ.get("HEARTLANDER_FMUSIM")
MAX_SIZE = 40e6  # bytes, per FMU file
STOP, STEP = 2.0, 0.01


def test_the_model_description_declares_no_execution_tool():
    description = b'<fmiModelDescription><CoSimulation needsExecutionTool="true" modelIdentifier="X"/>'
    assert no_execution_tool(description) == description.replace(b'"true"', b'"false"')
    bare = b'<fmiModelDescription><CoSimulation modelIdentifier="X"/>'
    assert b'needsExecutionTool="false"' in no_execution_tool(bare)


def test_a_model_importing_another_third_party_package_is_refused():
    with pytest.raises(StandaloneError, match="scipy"):
        stdlib_files({"scipy": "/some/venv/lib/python3.11/site-packages/scipy/__init__.py"})


def test_the_standard_library_goes_in_by_whole_packages_with_its_extension_modules():
    import json.decoder
    sources, extensions = stdlib_files({"json.decoder": json.decoder.__file__, "math": getattr(math, "__file__", None),
                                        "numpy": np.__file__})
    names = {p.relative_to(Path(json.__file__).parent.parent).as_posix() for p in sources}
    assert {"json/__init__.py", "json/decoder.py", "json/encoder.py"} <= names
    if getattr(math, "__file__", None):  # math is an extension module in most builds
        assert {p.name for p in extensions} == {Path(math.__file__).name}


def test_the_small_build_needs_its_execution_tool(plant_fmu):
    assert fmpy.read_model_description(str(plant_fmu)).coSimulation.needsExecutionTool


# --- the standalone build ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def standalone(tmp_path_factory) -> Path:
    """`heartlander build --standalone` in a child process (shim_builds.cli_build)."""
    shim_builds.require_shim(2, "a standalone FMU needs the shim: no C compiler")
    out = tmp_path_factory.mktemp("standalone")
    done = shim_builds.cli_build(out, "--standalone")
    assert (out / "HeartLanderPlant.fmu").exists() and (out / "HeartLanderEstimator.fmu").exists(), done.stderr
    return out  # without fmu-manipulation-toolbox the build stops before the closed loop, whose cases skip


NAMES = ["HeartLanderPlant", "HeartLanderEstimator", "HeartLanderClosedLoop"]


def fmu_file(folder: Path, name: str) -> Path:
    path = folder / f"{name}.fmu"
    if not path.exists():
        pytest.skip(f"{path.name} was not built (fmu-manipulation-toolbox missing)")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_each_standalone_fmu_is_within_40_mb(standalone, name):
    size = fmu_file(standalone, name).stat().st_size
    print(f"{name}.fmu: {size / 1e6:.1f} MB")
    assert size <= MAX_SIZE


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES[:2])
def test_a_standalone_fmu_carries_its_python_numpy_and_their_licences(standalone, name):
    fmu = fmu_file(standalone, name)
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        library = archive.getinfo(f"{PREFIX}/lib/libpython{VERSION}.so.1.0")
        licences = {n.removeprefix(f"{PREFIX}/licenses/"): archive.read(n) for n in names
                    if n.startswith(f"{PREFIX}/licenses/")}
        env = archive.read("resources/python-env.txt").decode()
    assert {f"{PREFIX}/{STDLIB_ZIP}", f"{PREFIX}/{SITE}/numpy/__init__.py"} <= names
    assert any(n.startswith(f"{PREFIX}/{SITE}/numpy.libs/") for n in names)
    assert not any("/tests/" in n for n in names)
    assert library.file_size < libpython().resolve().stat().st_size or b"debug_info" not in libpython().read_bytes()
    assert b"PYTHON SOFTWARE FOUNDATION LICENSE" in licences["python-LICENSE.txt"]
    assert b"OpenBLAS" in licences["numpy/LICENSE.txt"] and b"GCC" in licences["numpy/LICENSE.txt"]
    assert len([k for k in licences if k.startswith("numpy/")]) > 1  # the vendored code's too
    assert f"standalone=python{VERSION}" in env.splitlines()
    assert fmpy.read_model_description(str(fmu)).coSimulation.needsExecutionTool is False


def hidden_check() -> None:
    """In the namespace the build interpreter and the system's Python are gone."""
    probe = f"test ! -e {sys.base_prefix}/lib/python{VERSION}/os.py && ! test -s {libpython()} && " \
            "! /usr/bin/python3 -c pass 2>/dev/null && ! python3 -c pass 2>/dev/null"
    done = subprocess.run(without_python(["sh", "-c", probe]), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def fmpy_record(fmu: Path) -> np.ndarray:
    """fmpy's record of `fmu`, simulated in a child process: a process that has loaded and
    unloaded hundreds of FMUs (this suite's) is no place to load a closed-loop container too."""
    out = fmu.parent / f"{fmu.stem}.fmpy.npy"
    script = ("import sys, fmpy, numpy; numpy.save(sys.argv[2], fmpy.simulate_fmu(sys.argv[1], "
              f"stop_time={STOP!r}, output_interval={STEP!r}, validate=False))")
    done = subprocess.run([sys.executable, "-c", script, str(fmu), str(out)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return np.load(out)


@pytest.mark.slow
@pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path")
@pytest.mark.skipif(not can_hide(), reason="needs a mount namespace (unshare -m as root)")
@pytest.mark.parametrize("name", NAMES)
def test_fmusim_runs_a_standalone_fmu_with_no_python_on_the_machine(standalone, name, tmp_path):
    fmu = fmu_file(standalone, name)
    hidden_check()
    out = tmp_path / "out.csv"
    command = [FMUSIM, "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", str(STEP),
               "--output-file", str(out), str(fmu)]
    done = subprocess.run(without_python(command), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    record, reference = read_fmusim(out), fmpy_record(fmu)
    assert len(record["time"]) == len(reference) > 100
    for column in reference.dtype.names[1:]:
        assert np.allclose(record[column], reference[column].astype(float), rtol=1e-12, atol=1e-12), column


@pytest.mark.slow
def test_a_python_host_keeps_its_own_interpreter_and_loads_no_bundled_one(standalone, plant_fmu):
    fmu = fmu_file(standalone, "HeartLanderPlant")
    script = f"""
import json, fmpy, numpy
r = fmpy.simulate_fmu({str(fmu)!r}, stop_time=0.5, output_interval=0.01, validate=False)
maps = {{line.split()[-1] for line in open("/proc/self/maps") if "libpython" in line}}
print(json.dumps({{"libpython": sorted(maps), "x": r["tracker.x"].tolist()}}))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["libpython"] == [str(libpython().resolve())]  # the host's, not the FMU's copy
    small = fmpy.simulate_fmu(str(plant_fmu), stop_time=0.5, output_interval=0.01, validate=False)
    assert out["x"] == small["tracker.x"].tolist()


@pytest.mark.slow
@pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path")
@pytest.mark.skipif(not can_hide(), reason="needs a mount namespace (unshare -m as root)")
def test_a_preloaded_libpython_of_the_same_minor_version_runs_a_standalone_fmu_with_its_numpy(standalone,
                                                                                             tmp_path):
    """A host that preloaded another build of Python 3.X (Debian's), with no numpy anywhere else:
    the shim keeps that libpython and takes the FMU's numpy."""
    others = [p for p in glob.glob(f"/usr/lib/*/libpython{VERSION}.so.1.0")
              if Path(p).resolve() != libpython().resolve()]
    if not others or not Path(f"/usr/lib/python{VERSION}/os.py").exists():
        pytest.skip(f"no other Python {VERSION} with its standard library in /usr")
    fmu = fmu_file(standalone, "HeartLanderPlant")
    # all but Debian's standard library: pyenv, the venvs, dist-packages (in /usr/lib/python3), /usr/local's
    folders = tuple(f for f in python_folders() if f != f"/usr/lib/python{VERSION}")
    out = tmp_path / "out.csv"
    command = [FMUSIM, "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", str(STEP),
               "--output-file", str(out), str(fmu)]
    env = {"PATH": "/usr/bin:/bin", "LD_PRELOAD": others[0]}
    done = subprocess.run(hidden(command, env, folders), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    record, reference = read_fmusim(out), fmpy_record(fmu)
    for column in reference.dtype.names[1:]:
        assert np.allclose(record[column], reference[column].astype(float), rtol=1e-12, atol=1e-12), column


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES[:2])
def test_fmpy_finds_a_standalone_fmu_valid(standalone, name):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu_file(standalone, name))) == []


@pytest.fixture(scope="module")
def standalone3(tmp_path_factory) -> Path:
    """`heartlander build --fmi 3 --standalone` in a child process."""
    shim_builds.require_shim(3, "a standalone FMU needs the shim: no C compiler")
    out = tmp_path_factory.mktemp("standalone3")
    done = shim_builds.cli_build(out, "--fmi", "3", "--standalone")
    assert done.returncode == 0, done.stderr
    return out / "fmi3"


@pytest.mark.slow
@pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path")
@pytest.mark.skipif(not can_hide(), reason="needs a mount namespace (unshare -m as root)")
@pytest.mark.parametrize("name", NAMES[:2])
def test_fmusim_runs_a_standalone_fmi3_fmu_with_no_python_on_the_machine(standalone3, name, tmp_path):
    fmu = standalone3 / f"{name}.fmu"
    assert fmu.stat().st_size <= MAX_SIZE
    assert fmpy.read_model_description(str(fmu)).coSimulation.needsExecutionTool is False
    out = tmp_path / "out.csv"
    command = [FMUSIM, "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", str(STEP),
               "--output-file", str(out), str(fmu)]
    done = subprocess.run(without_python(command), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    script = (f"import fmpy, numpy; r = fmpy.simulate_fmu({str(fmu)!r}, stop_time={STOP}, output_interval={STEP}, "
              f"validate=False); numpy.save({str(tmp_path / 'ref.npy')!r}, r)")
    reference_run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert reference_run.returncode == 0, reference_run.stderr[-2000:]
    record, reference = read_fmusim_arrays(out), np.load(tmp_path / "ref.npy")
    assert len(record["time"]) == len(reference) > 100
    for column in reference.dtype.names[1:]:
        expected = reference[column].astype(float).reshape(len(reference), -1)
        assert np.allclose(record[column], expected, rtol=1e-12, atol=1e-12), column


def read_fmusim_arrays(csv_file: Path) -> dict[str, np.ndarray]:
    """fmusim's CSV of an FMI 3.0 FMU: an array's elements are separated by spaces in its cell."""
    rows = [line.split(",") for line in csv_file.read_text().splitlines()]
    names = [n.strip().strip('"') for n in rows[0]]
    return {name: np.array([[float(x) for x in row[i].split()] for row in rows[1:]]) for i, name in enumerate(names)}
