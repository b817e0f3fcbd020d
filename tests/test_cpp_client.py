"""The C++ client (clients/cpp) against a real ``qpkin serve``, on UDP and on a Unix socket.

The session is opened here over gRPC (the Python client); the C++ driver ticks it with the
session token: 5,000 ticks at 500 Hz with a moving frame target, logged per tick. Every seq
must be answered, and every command must equal the in-process controller's, fed the same q and
targets, to 1e-9. The build (CMake, the system's libprotobuf) runs here when needed; a missing
toolchain fails the test: CI installs it (``.ci/run``).
"""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from qpkin import Status
from qpkin.client import Client
from qpkin.service.configs import load_session_config
from qpkin.service.convert import PB_TO_STATUS, matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "clients" / "cpp"
BUILD = ROOT / "build" / "cpp"
CONFIG = "panda_circle"
TICKS = 5000
N = 7


@pytest.fixture(scope="module")
def driver() -> Path:
    """The built qpkin_driver (cmake configure + build; incremental when already built)."""
    missing = [t for t in ("cmake", "g++", "protoc") if shutil.which(t) is None]
    if missing:
        pytest.fail(f"the C++ client needs {', '.join(missing)}: apt-get install g++ cmake "
                    "libprotobuf-dev protobuf-compiler (.ci/run does)")
    subprocess.run(["cmake", "-S", str(SOURCE), "-B", str(BUILD), "-DCMAKE_BUILD_TYPE=Release"],
                   check=True, capture_output=True, timeout=300)
    subprocess.run(["cmake", "--build", str(BUILD), "-j2"], check=True, capture_output=True, timeout=900)
    exe = BUILD / "qpkin_driver"
    assert exe.is_file()
    return exe


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with tempfile.TemporaryDirectory() as tmp, \
            ServerProcess(metrics_port=-1, udp=0, uds=Path(tmp) / "tick.sock") as srv:
        yield srv


def floats(values: object) -> str:
    """Comma-separated, exactly (repr of Python floats: 17 significant digits where needed)."""
    return ",".join(repr(float(v)) for v in np.asarray(values, dtype=float).ravel())


def run_driver(exe: Path, endpoint: str, token: bytes, q0: np.ndarray, T0: np.ndarray, dt: float,
               log: Path, ticks: int = TICKS, rate: float = 500.0,
               extra: tuple[str, ...] = ()) -> dict[str, object]:
    center = [*T0[:3, 3], *matrix_to_quat(T0[:3, :3])]
    out = subprocess.run(
        [str(exe), "--endpoint", endpoint, "--token", token.hex(), "--q0", floats(q0),
         "--ticks", str(ticks), "--rate", str(rate), "--circle", floats(center),
         "--target-dt", repr(dt), "--timeout-us", "1000000", "--log", str(log), *extra],
        capture_output=True, text=True, timeout=300, check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


#: The driver's polling options: the reply polled for (DatagramClient::set_busy_poll) and the
#: period waited out by spinning.
POLLING = ("--busy-poll-us", "2000", "--spin-pace", "1")


@pytest.mark.parametrize(("transport", "extra", "ticks"),
                         [("udp", (), TICKS), ("uds", (), TICKS), ("uds", POLLING, 1000)],
                         ids=["udp", "uds", "uds-polling"])
def test_the_cpp_driver_matches_the_in_process_controller(
    driver: Path, server: ServerProcess, transport: str, extra: tuple[str, ...], ticks: int,
    tmp_path: Path,
) -> None:
    ref = load_session_config(name=CONFIG).build()
    robot, dt = ref.robot, ref.dt
    q0 = robot.q_home.copy()
    T0 = robot.fk(q0, "tcp").copy()
    T0[:3, :3] = quat_to_matrix(matrix_to_quat(T0[:3, :3]))
    endpoint = f"udp://127.0.0.1:{server.udp_port}" if transport == "udp" else f"uds://{server.uds_path}"
    log = tmp_path / "ticks.csv"
    with Client(server.address, config_name=CONFIG, name="cpp-session") as opener:
        summary = run_driver(driver, endpoint, opener.session_token, q0, T0, dt, log, ticks=ticks,
                             extra=extra)
        assert opener.status().tick == ticks
    assert summary["ticks"] == ticks and summary["timeouts"] == 0, summary
    rows = np.loadtxt(log, delimiter=",", ndmin=2)
    assert rows.shape == (ticks, 3 + N + 13 + 2 * N)
    np.testing.assert_array_equal(rows[:, 0], np.arange(1, ticks + 1))  # every seq echoed
    holds = 0
    worst = 0.0
    for k, row in enumerate(rows):
        status = PB_TO_STATUS[int(row[1])]
        q = row[3:3 + N]
        pos, quat, twist = row[3 + N:6 + N], row[6 + N:10 + N], row[10 + N:16 + N]
        qdot, q_next = row[16 + N:16 + 2 * N], row[16 + 2 * N:]
        T_d = np.eye(4)
        T_d[:3, :3], T_d[:3, 3] = quat_to_matrix(quat), pos
        ref.set_target("tcp", pose=T_d, twist=twist, twist_frame="world")
        if k == 0:
            assert status is Status.OK
            np.testing.assert_array_equal(q_next, q0)
            continue
        if status is Status.STALE_STATE:  # a stall longer than state_timeout on the shared machine
            holds += 1
            ref.qdot_prev = np.zeros(N)
            ref.q_ref = np.clip(q, robot.q_min, robot.q_max)
            continue
        mine = ref.step(q)
        assert status is mine.status, k
        worst = max(worst, float(np.max(np.abs(qdot - mine.qdot))),
                    float(np.max(np.abs(q_next - mine.q_next))))
    assert worst <= 1e-9, worst
    assert holds <= ticks // 100, (holds, [e.get("detail") for e in server.events("stale_state")])
    print(f"\nC++ {transport} {' '.join(extra)}: {ticks} ticks, |Δ| ≤ {worst:.1e}, {holds} holds, round trip "
          f"p50 {summary['p50_us']} µs, p99 {summary['p99_us']} µs")


def test_the_cpp_driver_reports_a_wrong_token_as_timeouts(driver: Path, server: ServerProcess,
                                                         tmp_path: Path) -> None:
    q0 = load_session_config(name=CONFIG).build().robot.q_home
    out = subprocess.run(
        [str(driver), "--endpoint", f"udp://127.0.0.1:{server.udp_port}", "--token", "00" * 16,
         "--q0", floats(q0), "--ticks", "5", "--rate", "100", "--timeout-us", "20000"],
        capture_output=True, text=True, timeout=60, check=True,
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["timeouts"] == 5 and summary["statuses"] == {"-1": 5}
    bad = subprocess.run([str(driver), "--endpoint", "tcp://x", "--token", "00", "--q0", "0"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert bad.returncode != 0


@pytest.mark.parametrize("busy_poll_us", [5_000, 50_000])  # within and beyond the timeout
def test_a_polling_cpp_driver_still_times_out_on_time(driver: Path, server: ServerProcess,
                                                      busy_poll_us: int) -> None:
    """No reply (a wrong token): each tick polls for min(window, timeout), then blocks for the
    rest of the 20 ms timeout; either way a timeout per tick, and no tick waits much longer.
    The polling is seen in the driver's CPU time: it spins through each window."""
    q0 = load_session_config(name=CONFIG).build().robot.q_home
    ticks, timeout_us = 5, 20_000
    cpu0 = _children_cpu_s()
    out = subprocess.run(
        [str(driver), "--endpoint", f"udp://127.0.0.1:{server.udp_port}", "--token", "00" * 16,
         "--q0", floats(q0), "--ticks", str(ticks), "--rate", "100", "--warmup", "0",
         "--timeout-us", str(timeout_us), "--busy-poll-us", str(busy_poll_us)],
        capture_output=True, text=True, timeout=60, check=True,
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["timeouts"] == ticks and summary["statuses"] == {"-1": ticks}
    assert timeout_us <= summary["p50_us"] <= timeout_us + 5_000, summary  # µs
    spun_s = ticks * min(busy_poll_us, timeout_us) * 1e-6
    assert _children_cpu_s() - cpu0 >= 0.6 * spun_s


def _children_cpu_s() -> float:
    """User + system CPU time of this process's finished children (s)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def test_the_cpp_driver_writes_its_round_trips_and_waits_its_phase(driver: Path, server: ServerProcess,
                                                                    tmp_path: Path) -> None:
    """--samples: one round trip per tick after the warm-up, the same numbers the JSON summary
    reports; --phase-us: the loop starts that much later (wall time of the whole run)."""
    q0 = load_session_config(name=CONFIG).build().robot.q_home
    samples = tmp_path / "rtt.txt"
    ticks, warmup, rate, phase_us = 60, 10, 200.0, 300_000
    with Client(server.address, config_name=CONFIG, name="cpp-samples") as opener:
        t0 = time.perf_counter()
        out = subprocess.run(
            [str(driver), "--endpoint", f"udp://127.0.0.1:{server.udp_port}", "--token",
             opener.session_token.hex(), "--q0", floats(q0), "--ticks", str(ticks), "--rate", str(rate),
             "--warmup", str(warmup), "--timeout-us", "1000000", "--samples", str(samples),
             "--phase-us", str(phase_us)],
            capture_output=True, text=True, timeout=60, check=True,
        )
        wall = time.perf_counter() - t0
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["ticks"] == ticks and summary["timeouts"] == 0, summary
    rtt = np.loadtxt(samples, ndmin=1)
    assert rtt.shape == (ticks - warmup,)
    assert np.all(rtt > 0.0)
    # the file has 0.1 µs resolution, the summary the same percentiles of the unrounded values
    assert abs(float(np.percentile(rtt, 50)) - summary["p50_us"]) <= 0.1
    assert abs(float(rtt.max()) - summary["max_us"]) <= 0.1
    assert wall >= phase_us * 1e-6 + (ticks - 1) / rate
