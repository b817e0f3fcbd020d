"""A live view never outlives the command that started it.

``qpkin run --view`` draws in a child process (qpkin.view.publisher). Truths: the process table
(/proc) and the view's web port, which accepts connections exactly while the drawing process
serves. SIGTERM must end the run like Ctrl-C (outputs written, exit 130) *and* the view; a
SIGKILL of the run, which runs none of its clean-up, must still end the view within a few
seconds (the child watches its parent).
"""

from __future__ import annotations

import json
import signal
import socket
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest
from view_processes import children, qpkin_process, read_url, running, stop

pytest.importorskip("rerun")

from qpkin import cli


def _serves(url: str) -> bool:
    u = urlparse(url)
    try:
        with socket.create_connection((u.hostname or "127.0.0.1", u.port or 80), timeout=1.0):
            return True
    except OSError:
        return False


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(running(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def test_sigterm_ends_the_run_and_its_view(tmp_path: Path) -> None:
    proc = qpkin_process("run", "--view", "--view-port", "0", "--duration", "300", "--out", str(tmp_path),
                         "-q")
    try:
        url = read_url(proc)
        time.sleep(1.0)  # a few hundred ticks
        kids = children(proc.pid)
        assert kids and _serves(url)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == cli.EXIT_INTERRUPTED
    finally:
        stop(proc)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["run"]["interrupted"] is True and metrics["run"]["ticks"] > 0
    assert _gone_within(kids, 10.0), [p for p in kids if running(p)]
    assert not _serves(url)


def test_a_killed_run_does_not_leave_its_view_behind(tmp_path: Path) -> None:
    proc = qpkin_process("run", "--view", "--view-port", "0", "--duration", "300", "--out", str(tmp_path),
                         "-q")
    try:
        url = read_url(proc)
        kids = children(proc.pid)
        assert kids and _serves(url)
        proc.kill()
        proc.wait(10)
    finally:
        stop(proc)
    assert _gone_within(kids, 10.0), [p for p in kids if running(p)]
    assert not _serves(url)
