"""The small build away from its venv: the shim finds a Python at run time (python_loader.c).

fmusim (HEARTLANDER_FMUSIM) runs the session's FMUs in a mount namespace where the venv they were
built in is hidden (as if deleted), bare and after `heartlander host-env` from a venv of another
interpreter (Debian's /usr/bin/python3.11, with the package's core install), and with
HEARTLANDER_PYTHON/VIRTUAL_ENV naming that venv; results agree with fmpy to 1e-12.
"""
from __future__ import annotations

import glob
import os
import shlex
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from hidden_python import BARE_PATH, can_hide, hidden, machine_pythons_with_numpy
from test_shim import read_fmusim

FMUSIM = os.environ.get("HEARTLANDER_FMUSIM")
ROOT = Path(__file__).resolve().parents[1]
OTHER = Path(f"/usr/bin/python{sys.version_info[0]}.{sys.version_info[1]}")  # Debian's, on these machines
MINOR = f"{sys.version_info[0]}.{sys.version_info[1]}"
STOP, STEP = 1.0, 0.01

pytestmark = [pytest.mark.skipif(not FMUSIM, reason="fmusim not installed: set HEARTLANDER_FMUSIM to its path"),
              pytest.mark.skipif(not can_hide(), reason="needs a mount namespace (unshare -m as root)")]


def build_venv_and_interpreter() -> tuple[str, ...]:
    """The folders to hide so that the FMUs' recorded Python is gone: the build venv and the build
    interpreter's own installation (with pyenv's other versions, which a search would find)."""
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv"))
    base = pyenv if Path(sys.base_prefix).is_relative_to(pyenv) else Path(sys.base_prefix)
    return tuple(str(p) for p in {Path(sys.prefix), base} if p.is_dir())


def fmusim(fmu: Path, tmp: Path, env: dict[str, str], folders: tuple[str, ...], prelude: str = ""):
    """fmusim on `fmu` in the namespace, after the shell `prelude`: (process, output file)."""
    out = tmp / "out.csv"
    command = [FMUSIM, "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", str(STEP),
               "--output-file", str(out), str(fmu)]
    script = f"{prelude} exec {shlex.join(command)}"
    done = subprocess.run(hidden(["sh", "-c", script], env, folders), capture_output=True, text=True,
                          timeout=600, cwd=tmp)
    return done, out


def assert_as_fmpy(fmu: Path, out: Path) -> None:
    record = read_fmusim(out)
    reference = fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP, validate=False)
    assert len(record["time"]) == len(reference) > 50
    for column in reference.dtype.names[1:]:
        assert np.allclose(record[column], reference[column].astype(float), rtol=1e-12, atol=1e-12), column


@pytest.mark.slow
@pytest.mark.parametrize("name", ["HeartLanderPlant", "HeartLanderEstimator"])
def test_without_its_venv_and_interpreter_the_fmu_says_what_it_tried_and_how_to_fix_it(plant_fmu, name, tmp_path):
    if machine_pythons_with_numpy():
        pytest.skip(f"{machine_pythons_with_numpy()} would serve: the search then succeeds")
    done, _ = fmusim(plant_fmu.parent / f"{name}.fmu", tmp_path, {"PATH": BARE_PATH}, build_venv_and_interpreter())
    assert 0 < done.returncode < 128, done.returncode
    lines = [line for line in (done.stdout + done.stderr).splitlines() if "fmi2Instantiate" in line]
    assert len(lines) == 1, done.stdout + done.stderr
    message = lines[0]
    for part in [f"no Python {MINOR} with numpy", "the Python this FMU was built with", "/usr:",
                 'eval "$(heartlander host-env)"', "HEARTLANDER_PYTHON=", "--standalone"]:
        assert part in message, message


@pytest.mark.slow
def test_a_preloaded_libpython_of_another_minor_version_is_refused_by_name(plant_fmu, tmp_path):
    others = [p for p in glob.glob(str(Path(sys.base_prefix).parent / "3.*" / "lib" / "libpython3.*.so.1.0"))
              + glob.glob("/usr/lib/*/libpython3.*.so.1.0") if f"libpython{MINOR}." not in p]
    if not others:
        pytest.skip("no libpython of another minor version on this machine")
    done, _ = fmusim(plant_fmu, tmp_path, {"PATH": BARE_PATH, "LD_PRELOAD": others[0]}, ())
    assert 0 < done.returncode < 128
    assert f"that is not Python {MINOR}" in done.stdout + done.stderr and others[0] in done.stdout + done.stderr


@pytest.fixture(scope="module")
def other_venv(tmp_path_factory) -> Path:
    """A venv of another interpreter of this minor version (Debian's) with the package's core install."""
    if not OTHER.exists() or OTHER.resolve() == Path(sys.executable).resolve():
        pytest.skip(f"no other Python {MINOR} at {OTHER}")
    check = subprocess.run([str(OTHER), "-c", "import sysconfig; print(sysconfig.get_config_var('Py_ENABLE_SHARED'))"],
                           capture_output=True, text=True)
    if check.stdout.strip() != "1":
        pytest.skip(f"{OTHER} has no shared libpython")
    venv = tmp_path_factory.mktemp("other") / "venv"
    subprocess.run([str(OTHER), "-m", "venv", str(venv)], check=True, timeout=300)
    done = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "-e", str(ROOT)], capture_output=True, text=True,
                          timeout=1800)
    if done.returncode != 0:
        pytest.skip(f"could not install the package into a venv of {OTHER}: {done.stderr.strip().splitlines()[-1:]}")
    return venv


def other_site(venv: Path) -> str:
    return str(venv / "lib" / f"python{MINOR}" / "site-packages")


@pytest.mark.slow
def test_host_env_works_from_another_interpreters_venv_with_the_core_install(other_venv):
    done = subprocess.run([str(other_venv / "bin" / "heartlander"), "host-env"], capture_output=True, text=True,
                          env={"PATH": BARE_PATH}, timeout=300)
    assert done.returncode == 0, done.stderr
    exports = dict(line.removeprefix("export ").split("=", 1) for line in done.stdout.splitlines()
                   if line.startswith("export "))
    library = Path(exports["HEARTLANDER_PYTHON"])
    assert library.is_file() and library.resolve() != Path(sysconfig.get_config_var("LIBDIR"), library.name).resolve()
    assert exports["HEARTLANDER_SITE_PACKAGES"] == other_site(other_venv)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["HeartLanderPlant", "HeartLanderEstimator"])
@pytest.mark.parametrize("how", ["host-env", "HEARTLANDER_PYTHON=venv", "HEARTLANDER_PYTHON=prefix",
                                 "VIRTUAL_ENV"])
def test_without_its_venv_the_fmu_runs_with_another_interpreter(plant_fmu, other_venv, name, how, tmp_path):
    fmu = plant_fmu.parent / f"{name}.fmu"
    env, prelude = {"PATH": BARE_PATH}, ""
    if how == "host-env":
        prelude = f'eval "$({shlex.quote(str(other_venv / "bin" / "heartlander"))} host-env)" &&'
    elif how == "HEARTLANDER_PYTHON=venv":
        env["HEARTLANDER_PYTHON"] = str(other_venv)
    elif how == "HEARTLANDER_PYTHON=prefix":
        env.update(HEARTLANDER_PYTHON=str(OTHER.parent.parent), HEARTLANDER_SITE_PACKAGES=other_site(other_venv))
    else:
        env["VIRTUAL_ENV"] = str(other_venv)
    done, out = fmusim(fmu, tmp_path, env, build_venv_and_interpreter(), prelude)
    assert done.returncode == 0, done.stdout + done.stderr
    assert_as_fmpy(fmu, out)
