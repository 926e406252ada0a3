"""The `heartlander` command line run in the test's own process, as a user's shell would see it.

`heartlander(capfd, *args, cwd=...)` calls `orchestration.cli.main(args)` in `cwd` and gives
its exit status with what it wrote to the file descriptors 1 and 2 (the FMUs' native messages
included), as `subprocess.run` would, without starting an interpreter. A call that has not
returned after `timeout` seconds (a read that hangs on a FIFO, a file that grows for ever) is
stopped and fails the test. An exception that leaves `main` fails the test as well, where a
process would have printed a traceback. `tests/test_scenarios.py` keeps tests of the console
script and of `python -m orchestration.cli` in a process of their own.
"""
from __future__ import annotations

import logging
import os
import signal
from dataclasses import dataclass
from pathlib import Path

from orchestration import cli


@dataclass
class Done:
    """What `subprocess.run(..., capture_output=True, text=True)` gives, for `main`."""

    returncode: int
    stdout: str
    stderr: str


class Hung(BaseException):
    """The call ran past its timeout (a BaseException: `main` turns none of it into a status)."""


def _hung(signum, frame) -> None:
    raise Hung("the command line did not return within its timeout")


def heartlander(capfd, *args: str, cwd: Path | None = None, timeout: float = 60) -> Done:
    """`heartlander ARGS` in `cwd`: its exit status, stdout and stderr."""
    capfd.readouterr()  # what the test wrote before is not the command's
    logger = logging.getLogger("heartlander")
    handlers, level = list(logger.handlers), logger.level
    # main adds its handler of the current stderr unless one is there: one bound to an earlier
    # test's captured stream (a direct call of main) would take this call's messages
    logger.handlers[:] = [h for h in handlers if not getattr(h, "heartlander_cli", False)]
    here = os.getcwd()
    previous = signal.signal(signal.SIGALRM, _hung)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        if cwd is not None:
            os.chdir(cwd)
        status = cli.main(list(args))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(here)
        logger.handlers[:], logger.level = handlers, level  # this call's handler goes with it
    out, err = capfd.readouterr()
    return Done(status, out, err)


def one_line(done: Done, *words: str) -> str:
    """The single line a refused command writes on stderr, exit status 1, holding `words`."""
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert all(word in lines[0] for word in words), lines[0]
    return lines[0]
