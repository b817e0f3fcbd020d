"""Startup of ``qpkin serve``: SERVING means the tick path is warm (qpkin.service.warm).

Independent truths used here: the session's own watchdog (a reply is STALE_STATE when the gap
between two states exceeds ``state_timeout_s``), the gRPC health service as a client sees it,
numba's own compile events (counted by the server and logged), and the import system (a meta
path finder that refuses modules, installed before qpkin is imported).

- 10 fresh ``qpkin serve`` processes: the first session, opened the moment the server logs
  ``serving``, has 500 replies that are all OK or CONSTRAINED, no gap ≥ ``state_timeout_s``,
  and the server compiled no kernel after SERVING (no ``late_compile`` event).
- With an empty numba cache, health answers NOT_SERVING while the kernels compile (seconds),
  SERVING only after the ``tick_path_warm`` event, and the first session is still clean.
- A read-only seed of that cache, copied into an empty writable cache directory at start (as
  the Docker image does under ``--read-only``), gives a warm-up that compiles nothing.
- The server never imports the plotting stack (matplotlib, pillow, fontTools, qpkin.run.report,
  qpkin.run.runner) and serves without OpenGL and GLFW.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

from qpkin.errors import InvalidInput
from qpkin.service.probe import ProbeResult, probe
from qpkin.service.process import ServerProcess
from qpkin.service.warm import SEED_ENV, seed_numba_cache

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "qpkin" / "configs" / "panda_circle.yaml"
FRESH_STARTS = 10
PROBE_TICKS = 500


def qpkin_serve(*extra: str) -> list[str]:
    """The ``qpkin serve`` console command on free ports with the packaged panda config."""
    return ["qpkin", "serve", "--config", str(CONFIG), "--port", "0", "--metrics-port", "0", *extra]


def health_status(port: int) -> str:
    """The server's overall health as a client sees it ('UNAVAILABLE' when not reachable)."""
    with grpc.insecure_channel(f"127.0.0.1:{port}") as channel:
        try:
            resp = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(), timeout=1.0)
        except grpc.RpcError as exc:
            return str(exc.code().name)
    return str(health_pb2.HealthCheckResponse.ServingStatus.Name(resp.status))


def check_first_session(srv: ServerProcess) -> float:
    """Probe right after SERVING; assert it is clean; return the longest request gap (s)."""
    assert health_status(srv.port) == "SERVING"
    result = probe(srv.address, PROBE_TICKS)
    assert set(result.statuses) <= {"OK", "CONSTRAINED"}, result
    assert sum(result.statuses.values()) == PROBE_TICKS
    assert result.max_gap_s < result.state_timeout_s, result
    assert srv.events("late_compile") == [], srv.events("late_compile")
    [warm] = srv.events("tick_path_warm")
    assert warm["dry_status"] == "OK" and warm["dry_ticks"] >= 2
    return result.max_gap_s


def test_first_session_after_serving_is_clean_over_ten_fresh_starts() -> None:
    gaps, warm_s, compiled = [], [], []
    for _ in range(FRESH_STARTS):
        srv = ServerProcess(command=qpkin_serve())
        with srv:
            gaps.append(check_first_session(srv))
            [warm] = srv.events("tick_path_warm")
            warm_s.append(warm["seconds"])
            compiled.append(warm["compiled"])
            assert srv.terminate() == 0
    print(f"\n{FRESH_STARTS} fresh starts: longest request gap {max(gaps) * 1e3:.1f} ms "
          f"(state_timeout 100 ms); warm-up {min(warm_s):.2f}-{max(warm_s):.2f} s; "
          f"kernels compiled during warm-up {compiled}")


ColdStart = tuple[Path, list[tuple[float, str]], ServerProcess]


@pytest.fixture(scope="module")
def cold_start(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ColdStart]:
    """A server started on an empty numba cache, with its health polled from the moment it
    listens. Yields the cache directory it filled, the (time, status) samples and the server."""
    cache = tmp_path_factory.mktemp("numba-cold")
    srv = ServerProcess(command=qpkin_serve(), env={"NUMBA_CACHE_DIR": str(cache)}, startup_timeout=180)
    samples: list[tuple[float, str]] = []
    starter = threading.Thread(target=srv.start)
    starter.start()
    deadline = time.monotonic() + 180
    while not srv.events("listening") and time.monotonic() < deadline:
        time.sleep(0.02)
    [listening] = srv.events("listening")
    while starter.is_alive() or not samples or samples[-1][1] != "SERVING":
        status = health_status(int(listening["port"]))
        samples.append((time.time(), status))  # the time the answer came
        if samples[-1][1] == "SERVING" or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    starter.join()
    yield cache, samples, srv
    srv.terminate()


def test_health_is_not_serving_until_the_cold_kernels_are_compiled(
    cold_start: ColdStart,
) -> None:
    _cache, samples, srv = cold_start
    [warm] = srv.events("tick_path_warm")
    assert warm["jit"] and warm["compiled"] > 0, warm  # the cache was cold: the warm-up compiled
    seen = [s for _, s in samples]
    assert "NOT_SERVING" in seen and seen[-1] == "SERVING", seen
    assert seen.count("SERVING") == 1
    first_serving = next(t for t, s in samples if s == "SERVING")
    assert first_serving >= warm["ts"]  # never SERVING before the warm-up ended
    # before the warm-up ended: NOT_SERVING, or no answer within 1 s while numba compiles
    assert {s for t, s in samples if t < warm["ts"]} <= {"NOT_SERVING", "DEADLINE_EXCEEDED"}, samples
    check_first_session(srv)
    print(f"\ncold start: {warm['compiled']} kernels compiled in {warm['seconds']:.1f} s, "
          f"{seen.count('NOT_SERVING')} NOT_SERVING answers before SERVING")


def test_a_read_only_seed_cache_gives_a_warm_up_without_compiling(
    cold_start: ColdStart, tmp_path: Path
) -> None:
    seed, _, _ = cold_start
    os.chmod(seed, 0o555)  # read-only, as in the image (root ignores it; the copy is what counts)
    try:
        cache = tmp_path / "numba"
        env = {"NUMBA_CACHE_DIR": str(cache), SEED_ENV: str(seed)}
        with ServerProcess(command=qpkin_serve(), env=env) as srv:
            [warm] = srv.events("tick_path_warm")
            files = sum(1 for p in seed.rglob("*") if p.is_file())
            assert warm["seeded_files"] == files > 0
            assert warm["jit"] and warm["compiled"] == 0, warm
            check_first_session(srv)
            assert srv.terminate() == 0
    finally:
        os.chmod(seed, 0o755)


def test_seed_copies_only_missing_files_and_keeps_times(tmp_path: Path) -> None:
    seed, cache = tmp_path / "seed", tmp_path / "cache"
    (seed / "a").mkdir(parents=True)
    (seed / "a" / "k.nbi").write_text("seed index")
    (seed / "a" / "k.nbc").write_text("seed code")
    os.utime(seed / "a" / "k.nbc", (1_000_000, 1_000_000))
    (cache / "a").mkdir(parents=True)
    (cache / "a" / "k.nbi").write_text("newer index")
    assert seed_numba_cache(seed, cache) == 1
    assert (cache / "a" / "k.nbi").read_text() == "newer index"
    assert (cache / "a" / "k.nbc").read_text() == "seed code"
    assert (cache / "a" / "k.nbc").stat().st_mtime == 1_000_000
    assert seed_numba_cache(seed, cache) == 0  # nothing left to copy
    assert seed_numba_cache(seed, seed) == 0  # the same directory
    assert seed_numba_cache(tmp_path / "missing", cache) == 0


# ---------------------------------------------------------------------- what the service imports
#: Imported by nothing the service runs: refused, and every attempt is reported.
NEVER = ("matplotlib", "PIL", "fontTools", "qpkin.run.report", "qpkin.run.runner")
#: Not installed in the image: refused as if absent (an importer may try and cope).
ABSENT = ("OpenGL", "glfw")

_BLOCKER = """
import importlib.abc, sys
NEVER, ABSENT = {never!r}, {absent!r}
class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        for mod in NEVER + ABSENT:
            if name == mod or name.startswith(mod + "."):
                if mod in NEVER:
                    print("refused import of " + name, file=sys.stderr, flush=True)
                raise ModuleNotFoundError("No module named " + repr(name), name=name)
        return None
sys.meta_path.insert(0, Refuse())
from qpkin.service.commands import main
sys.exit(main(sys.argv[1:]))
"""


def test_the_service_never_imports_the_plotting_stack_and_needs_no_opengl() -> None:
    code = _BLOCKER.format(never=NEVER, absent=ABSENT)
    cmd = [sys.executable, "-c", code, "serve", "--config", str(CONFIG), "--port", "0",
           "--metrics-port", "0"]
    with ServerProcess(command=cmd) as srv:
        result = probe(srv.address, 200)
        assert result.passed, result
        code_ = srv.terminate()
    refused = [line for line in srv.raw_stderr if line.startswith("refused import")]
    assert refused == [] and code_ == 0, refused


def test_qpkin_run_without_matplotlib_names_the_report_extra(tmp_path: Path) -> None:
    code = _BLOCKER.format(never=("matplotlib",), absent=()).replace(
        "from qpkin.service.commands import main\nsys.exit(main(sys.argv[1:]))",
        "from qpkin.cli import main\nmain()",
    )
    out = subprocess.run(
        [sys.executable, "-c", code, "run", "--duration", "0.01", "--out", str(tmp_path / "o"), "-q"],
        capture_output=True, text=True, timeout=120, check=False, env=dict(os.environ, COLUMNS="200"),
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert "qpkin[report]" in out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()  # failed before running, nothing half-written


def test_serving_event_payload_is_json_with_the_bound_ports() -> None:
    with ServerProcess(command=qpkin_serve()) as srv:
        [listening] = srv.events("listening")
        [serving] = srv.events("serving")
        assert listening["port"] == serving["port"] == srv.port > 0
        assert listening["ts"] <= srv.events("tick_path_warm")[0]["ts"] <= serving["ts"]
        json.dumps(srv.logs)
        with pytest.raises(InvalidInput, match="robot"):  # the served config drives a panda
            probe(srv.address, 10, robot="ur5e")
        assert srv.terminate() == 0


@pytest.mark.parametrize(
    ("statuses", "gap", "passed"),
    [
        ({"OK": 9, "CONSTRAINED": 1}, 0.05, True),
        ({"OK": 10}, 0.1, False),  # a gap of state_timeout_s is already stale
        ({"OK": 9, "STALE_STATE": 1}, 0.01, False),
        ({"OK": 9, "FALLBACK": 1}, 0.01, False),
    ],
)
def test_probe_passes_only_on_ok_or_constrained_below_the_timeout(
    statuses: dict[str, int], gap: float, passed: bool
) -> None:
    assert ProbeResult(statuses, 10, gap, 0.1).passed is passed
