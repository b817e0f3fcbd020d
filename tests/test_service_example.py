"""examples/service_sim.py runs: a MuJoCo panda through a local server, a 20 Hz commander, then
the watchdog bringing the arm to rest when the commander stops."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_service_sim_example_runs() -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "service_sim.py"),
         "--duration", "2.0", "--commander-stops-after", "1.2"],
        capture_output=True, text=True, timeout=180, check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    m = re.search(r"(\d+) ticks at 500 Hz; statuses (\{.*\})", out.stdout)
    assert m, out.stdout
    assert int(m.group(1)) == 1000
    assert "stale_target" in m.group(2)  # the commander stopped: the watchdog decelerated
    assert "round trip p50" in out.stdout
