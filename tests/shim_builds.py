"""What the shim tests build: the bare C host (tests/native_host.c), and FMUs built by
`heartlander build` in a child process. Each skips the test when this machine cannot build it."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fmu_common.shim import HEADERS, compiler

HERE = Path(__file__).resolve().parent


def require_shim(fmi: int, without_compiler: str) -> None:
    """Skip unless the shim can be built for FMI `fmi` (3: pythonfmu3 too): `without_compiler` says why."""
    if fmi == 3:
        pytest.importorskip("pythonfmu3")
    if compiler() is None:
        pytest.skip(without_compiler)


def native_host(folder: Path) -> Path:
    """tests/native_host.c compiled into `folder`: an FMI 2.0 host with no Python of its own."""
    require_shim(2, "no C compiler")
    out = folder / "native_host"
    subprocess.run([compiler(), "-O1", f"-I{HEADERS}", str(HERE / "native_host.c"), "-o", str(out), "-ldl"],
                   check=True)
    return out


def cli_build(out: Path, *arguments: str) -> subprocess.CompletedProcess:
    """`heartlander build <arguments> --out <out>` in a child process: an FMU that fmpy ran in this
    process leaves its own copy of the model packages in sys.modules, which a build here would find."""
    command = ["build", *arguments, "--out", str(out)]
    return subprocess.run([sys.executable, "-c", "import sys; from orchestration.cli import main; "
                           f"sys.exit(main({command!r}))"], capture_output=True, text=True, timeout=1800)
