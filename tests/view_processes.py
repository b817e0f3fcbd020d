"""Helpers of the tests that start ``qpkin`` commands with a live view in a subprocess."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path


def qpkin_process(*args: str) -> subprocess.Popen[str]:
    """``python -m qpkin.cli ARGS``, stdout and stderr on one pipe, no stdin."""
    return subprocess.Popen(
        [sys.executable, "-m", "qpkin.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
    )


def read_url(proc: subprocess.Popen[str], timeout: float = 90.0) -> str:
    """The ``view: URL`` line a qpkin command prints (the rest of its output is drained)."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    lines: list[str] = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r"view: (http://\S+)", line)
        if m:
            threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep the pipe drained
            return m.group(1)
    raise AssertionError("no 'view: URL' line; output:\n" + "".join(lines))


def stop(proc: subprocess.Popen[str], sig: int = signal.SIGINT) -> None:
    """End the command with ``sig`` (Ctrl-C by default), killing it after 20 s."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def children(pid: int) -> list[int]:
    """The pids of the direct children of ``pid`` (Linux /proc)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"
