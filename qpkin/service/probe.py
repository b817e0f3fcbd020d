"""A session that checks a running server end to end: ``python -m qpkin.service.probe``.

It opens a session on the server's default config, streams ``ticks`` Control messages back to
back with a frame target moving along world y (``y = y₀ + amplitude · sin(k · 0.01)``, k the
tick, m), integrates the replies' ``q_next`` as an ideal robot would, and counts the reply
statuses. It also records the longest time between two consecutive requests (client clock,
s): the server holds with STALE_STATE when that exceeds the session's ``state_timeout_s``.

The probe passes when every reply is OK or CONSTRAINED (no STALE_STATE, FALLBACK, ...) and no
gap reached ``state_timeout_s``. The first reply of a stream is a hold with status OK.

Used by ``scripts/image-check.sh`` (inside the image) and by the fresh-start tests.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

#: Statuses a healthy session may answer with.
PASSING = frozenset({"OK", "CONSTRAINED"})


@dataclass(frozen=True)
class ProbeResult:
    """Status counts, the longest request gap (s) and the session's ``state_timeout_s`` (s).

    ``slow``: (tick, gap s) of every gap of at least half ``state_timeout_s``; ``not_passing``:
    (tick, status) of every reply that is not OK or CONSTRAINED (at most 20 of each).
    """

    statuses: dict[str, int]
    ticks: int
    max_gap_s: float
    state_timeout_s: float
    slow: tuple[tuple[int, float], ...] = ()
    not_passing: tuple[tuple[int, str], ...] = ()

    @property
    def passed(self) -> bool:
        """Every reply OK or CONSTRAINED, and every gap below ``state_timeout_s``."""
        return set(self.statuses) <= PASSING and self.max_gap_s < self.state_timeout_s


def probe(
    address: str,
    ticks: int = 600,
    robot: str = "panda",
    task: str = "tcp",
    frame: str = "tcp",
    amplitude: float = 0.03,
) -> ProbeResult:
    """Run one probe session against ``address`` (``host:port``); see the module docstring.

    The server's default config must drive the builtin ``robot`` (``qpkin robots``) and have a
    frame task called ``task`` on frame ``frame`` (the packaged panda_circle does). The model is
    loaded before the session opens, so the stream starts at once (no lease expiry meanwhile).
    Raises :class:`qpkin.InvalidInput` (field ``robot``) when the session's robot differs.
    """
    from ..client import Client
    from ..errors import InvalidInput
    from ..robot import Robot

    model = Robot.builtin(robot)
    q = model.q_home.copy()
    T0 = model.fk(q, frame)
    statuses: dict[str, int] = {}
    max_gap = 0.0
    gaps: list[tuple[int, float]] = []
    bad: list[tuple[int, str]] = []
    with Client(address, name="qpkin-probe") as client:
        info = client.info
        if info.robot != model.name:
            raise InvalidInput("robot", f"the session drives {info.robot!r}, not {model.name!r}")
        previous: float | None = None
        for k in range(ticks):
            T = T0.copy()
            T[1, 3] += amplitude * np.sin(k * 0.01)
            now = time.perf_counter()
            if previous is not None:
                max_gap = max(max_gap, now - previous)
                if now - previous >= 0.5 * info.state_timeout_s and len(gaps) < 20:
                    gaps.append((k, round(now - previous, 4)))
            previous = now
            cmd = client.tick(q, targets={task: {"pose": T}})
            name = cmd.status.name
            statuses[name] = statuses.get(name, 0) + 1
            if name not in PASSING and len(bad) < 20:
                bad.append((k, name))
            if len(cmd.q_next):
                q = np.asarray(cmd.q_next)
        timeout = info.state_timeout_s
    return ProbeResult(statuses, ticks, max_gap, timeout, tuple(gaps), tuple(bad))


def main(argv: list[str] | None = None) -> int:
    """Print the result as one JSON line; exit 0 when it passed, 1 otherwise."""
    parser = argparse.ArgumentParser(prog="python -m qpkin.service.probe", description=__doc__.split("\n")[0])
    parser.add_argument("--address", default="127.0.0.1:50051", help="host:port of the server")
    parser.add_argument("--ticks", type=int, default=600, help="Control messages to send")
    parser.add_argument("--robot", default="panda", help="builtin robot of the server's config")
    parser.add_argument("--task", default="tcp", help="frame task to move")
    parser.add_argument("--frame", default="tcp", help="its frame (for the starting pose)")
    args = parser.parse_args(argv)
    result = probe(args.address, args.ticks, robot=args.robot, task=args.task, frame=args.frame)
    print(json.dumps({**asdict(result), "max_gap_s": round(result.max_gap_s, 4), "passed": result.passed}))
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
