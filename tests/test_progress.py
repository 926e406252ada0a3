"""Progress on stderr: a bar with n of N, rate and time left on a terminal; lines every few
seconds with the same when stderr is a pipe (a CI log); nothing when asked for none."""
from __future__ import annotations

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

from orchestration.progress import Progress, progress_bar

ROOT = Path(__file__).parent.parent
SCRIPT = ("import time\nfrom orchestration.progress import progress_bar\n"
          "with progress_bar('sweep demo', 8, 'run') as bar:\n"
          "    for _ in range(8):\n        time.sleep(0.15)\n        bar.update(1)\n")


def run_script(stderr, seconds: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HEARTLANDER_PROGRESS_SECONDS": seconds}
    return subprocess.Popen([sys.executable, "-c", SCRIPT], stderr=stderr, stdout=subprocess.DEVNULL, env=env)


def test_through_a_pipe_a_line_every_interval_with_n_of_n_rate_and_time_left():
    child = run_script(subprocess.PIPE, "0.3")
    _, err = child.communicate(timeout=60)
    lines = err.decode().strip().splitlines()
    assert child.returncode == 0 and "\r" not in err.decode()  # lines, not a bar redrawn
    assert 2 <= len(lines) <= 6, lines  # 1.2 s of work at one line per 0.3 s, and the last
    pattern = re.compile(r"^sweep demo: (\d) of 8 run \(\d+%\), [\d.]+ run/s, \d\d:\d\d left$")
    counts = [int(pattern.match(line).group(1)) for line in lines]
    assert counts == sorted(counts) and counts[-1] == 8 and lines[-1].endswith("00:00 left")


def test_a_task_shorter_than_the_interval_writes_no_line():
    child = run_script(subprocess.PIPE, "60")
    _, err = child.communicate(timeout=60)
    assert child.returncode == 0 and err == b""


def test_on_a_terminal_a_bar_with_n_of_n():
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a terminal 100 wide
    child = run_script(follower, "0.3")
    os.close(follower)
    seen = b""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    child.wait(timeout=60)
    os.close(leader)
    text = seen.decode(errors="replace")
    assert "sweep demo" in text and " of 8 run" in text and "run/s" in text and "left" in text, text
    assert "\r" in text  # redrawn in place


def test_the_line_and_nothing_when_not_shown(capsys):
    with progress_bar("x", 10, "s", show=False) as bar:
        bar.update(4)
        bar.to(7)
        assert bar.n == 7
    assert capsys.readouterr().err == ""
    progress = Progress("run stepping", 30, "s", mode="off")
    progress.to(12)
    assert progress.line().startswith("run stepping: 12 of 30 s (40%), ") and progress.line().endswith(" left")
