"""Round-trip latency of the qpkin service on every transport, next to the transport floor, in
one run against one ``qpkin serve`` (default mode: no root, no pinning, no real-time tuning).

    python benchmarks/service.py [--ticks 5000] [--warmup 250] [--json F] [--skip-cpp]
                                 [--flood-rate 20000] [--sessions 8] [--busy-poll-us 2000]
                                 [--render]

``--render`` rewrites the latency table of README.md and docs/service.md from the run.

Task stacks (panda, the tcp target moving on a circle r = 0.1 m at 0.30 m/s, sent with its
feedforward twist in *every* request, so every tick solves the QP):

- ``one_level``: benchmarks/tick.py's stack (FrameTask + PostureTask weight 1e-2 on one
  level, position and velocity limits), paced at **1 kHz**;
- ``panda_circle``: the packaged config as the Docker image serves it (two strict levels,
  position, velocity and acceleration limits), paced at its own 500 Hz.

Per stack, one client at a time, timed per tick on the client from the call to the unpacked
reply (packing, the transport both ways, the server's parse, session tick and pack):

1. **floor**: a bare echo of a 300-byte message over a blocking UDP socket and over a Unix
   datagram socket, a server thread in another process: the transport alone;
2. **python** ``Client.tick`` on ``grpc`` (the Control stream), ``udp`` and ``uds``;
3. **cpp**: ``clients/cpp``'s driver (built with CMake if needed; ``--skip-cpp`` leaves it
   out) on ``udp`` and ``uds``, the same target;
4. **in-process**: ``set_target`` + ``step`` on the same inputs (the QP's own cost).

Then: **sessions**: 8 driver processes (one session each, at 500 Hz, UDP; the ``one_level``
stack by default, ``--sessions-stack panda_circle`` for the served one, whose QP alone costs
8 × 500 × ≈ 170 µs ≈ 0.7 of a core, more than one tick thread can serve at a 1 ms p99), every
tick counted (a reply that does not come within 100 ms is unanswered), three times
(:data:`SESSION_RUNS`): Python drivers at seeded random phases of the 2 ms period (independent
robots), Python drivers all started at the same instant (the worst case: eight requests arrive
together), and clients/cpp drivers at random phases; and
**flood**: ``one_level`` at 1 kHz over UDP, quiet and then while another
process sends garbage datagrams (random bytes, some with the magic, some with a random
token) at ``--flood-rate`` per second to the same port.

Last, the **polling mode** (opt-in, no root and no pinning either; ``--busy-poll-us 0`` leaves
it out): a second server started with ``--busy-poll-us`` (2000 µs by default: one 500 Hz
period, so its tick thread never sleeps while drivers tick), and

- per stack, clients that poll for their replies (``Client(busy_poll_us=...)``, the C++
  driver's ``--busy-poll-us``, one tick period) and wait for the next period by spinning
  (:func:`pacer` ``spin``, the C++ driver's ``--spin-pace 1``): neither side sleeps;
- the 8 sessions (Python and C++ drivers at random phases) with the drivers as in the default
  mode (blocking, sleeping between ticks): only the server polls, since 8 spinning drivers on
  2 CPUs would take the CPU from the server.

Each polling side spins one CPU while it waits. Its targets are reported on their own, next to
the default mode's.

Targets (the issue's, on the 2-core machine): datagram one_level p99 ≤ 300 µs and p99.9 ≤
1 ms; datagram panda_circle p99 ≤ 400 µs; 8 sessions p99 ≤ 1 ms with nothing unanswered;
flood p99 ≤ 2× quiet. A benchmark, not a timed test: quote the numbers with the machine's load.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

if __package__ in (None, ""):  # run as a script from a checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from qpkin import config as qconfig
from qpkin.client import Client, TickTimeout
from qpkin.service.configs import load_session_config
from qpkin.service.convert import matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess

ROOT = Path(__file__).resolve().parents[1]
CPP_BUILD = ROOT / "build" / "cpp"
RADIUS, PERIOD = 0.1, 2.1
STACK_RATE_HZ = {"one_level": 1000.0, "panda_circle": 500.0}
TARGETS_US = {"datagram_one_level_p99": 300.0, "datagram_one_level_p99.9": 1000.0,
              "datagram_panda_circle_p99": 400.0, "sessions_p99": 1000.0}
SESSION_TIMEOUT_S = 0.1
ECHO_BYTES = 300


def one_level_yaml() -> str:
    """The packaged panda_circle with benchmarks/tick.py's task stack (one weighted level)."""
    text = qconfig.read_text(qconfig.packaged("panda_circle"))
    data = qconfig.loads(text, "panda_circle").model_dump(mode="json", exclude_none=True)
    for t in data["tasks"]:
        t["priority"] = 0
        if t["kind"] == "posture":
            t["weight"] = 1e-2
    data["limits"] = [lim for lim in data["limits"] if lim["kind"] != "joint_acceleration"]
    data["name"] = "one_level"
    return str(yaml.safe_dump(data, sort_keys=False))


def sources() -> dict[str, dict[str, str]]:
    """Stack name → the Client keyword that opens it."""
    return {"one_level": {"config_yaml": one_level_yaml()}, "panda_circle": {"config_name": "panda_circle"}}


def circle(T0: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi / PERIOD
    T = T0.copy()
    T[:3, 3] += RADIUS * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
    V = np.zeros(6)
    V[:3] = RADIUS * w * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    return T, V


def start_pose(source: dict[str, str]) -> tuple[Any, np.ndarray, np.ndarray]:
    """(a fresh reference controller, q0, the tcp pose at q0 as the wire rounds it)."""
    ref = load_session_config(yaml_text=source["config_yaml"]).build() if "config_yaml" in source \
        else load_session_config(name=source["config_name"]).build()
    q0 = ref.robot.q_home.copy()
    T0 = ref.robot.fk(q0, "tcp").copy()
    T0[:3, :3] = quat_to_matrix(matrix_to_quat(T0[:3, :3]))
    return ref, q0, T0


def pacer(rate: float, spin: bool = False) -> Callable[[], None]:
    """Waits to the next absolute deadline of a ``rate`` Hz loop: sleeping, or with ``spin``
    busy-waiting (the thread never sleeps)."""
    dt = 1.0 / rate
    state = {"deadline": time.perf_counter()}
    clock = time.perf_counter

    def wait() -> None:
        state["deadline"] += dt
        pause = state["deadline"] - clock()
        if pause <= 0:
            state["deadline"] = clock()
        elif spin:
            while clock() < state["deadline"]:
                pass
        else:
            time.sleep(pause)

    return wait


def percentiles(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    if a.size == 0:
        return {}
    return {"n": int(a.size), "p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "p99.9_us": float(np.percentile(a, 99.9)), "max_us": float(a.max())}


# ---------------------------------------------------------------------- the floor
ECHO_SERVER = """
import socket, sys, os
kind, where = sys.argv[1], sys.argv[2]
if kind == "udp":
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
    print(s.getsockname()[1], flush=True)
else:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM); s.bind(where)
    print(where, flush=True)
buf = bytearray(65536)
while True:
    n, addr = s.recvfrom_into(buf)
    s.sendto(bytes(buf[:n]), addr)
"""


def echo_floor(kind: str, rate: float, ticks: int, warmup: int) -> dict[str, float]:
    """A bare blocking-socket echo in another process (a thread doing recvfrom → sendto)."""
    tmp = tempfile.mkdtemp(prefix="qpkin-echo-")
    path = os.path.join(tmp, "echo.sock")
    proc = subprocess.Popen([sys.executable, "-c", ECHO_SERVER, kind, path], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout is not None
        where = proc.stdout.readline().strip()
        if kind == "udp":
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.connect(("127.0.0.1", int(where)))
        else:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            s.bind("")
            s.connect(where)
        s.settimeout(1.0)
        msg = os.urandom(ECHO_BYTES)
        wait, rtt = pacer(rate), []
        for _ in range(ticks):
            t0 = time.perf_counter()
            s.send(msg)
            s.recv(65536)
            rtt.append(time.perf_counter() - t0)
            wait()
        s.close()
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(tmp, ignore_errors=True)
    return percentiles(rtt[warmup:])


# ---------------------------------------------------------------------- one client
def python_client(srv: ServerProcess, transport: str, source: dict[str, str], rate: float, ticks: int,
                  warmup: int, polling: bool = False) -> tuple[dict[str, Any], list[np.ndarray]]:
    """``Client.tick`` with the circle target in every request; returns the stats and the qs.
    ``polling``: the client polls for each reply for up to a period and spins between ticks."""
    _, q, T0 = start_pose(source)
    rtt: list[float] = []
    solve: list[float] = []
    qs: list[np.ndarray] = []
    statuses: dict[str, int] = {}
    unanswered = 0
    poll_us = 1e6 / rate if polling else 0.0
    with Client(srv.address, name=f"bench-{transport}", transport=transport, tick_timeout=0.5,
                busy_poll_us=poll_us, **source) as c:
        wait = pacer(rate, spin=polling)
        for k in range(ticks):
            T_d, V_d = circle(T0, k / rate)
            qs.append(q)
            t0 = time.perf_counter()
            try:
                cmd = c.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
            except TickTimeout:
                unanswered += 1
                wait()
                continue
            rtt.append(time.perf_counter() - t0)
            solve.append(cmd.solve_time_s)
            statuses[cmd.status.value] = statuses.get(cmd.status.value, 0) + 1
            q = cmd.q_next
            wait()
    solved = [s for s in solve[warmup:] if s > 0]
    return {"round_trip": percentiles(rtt[warmup:]), "server_solve": percentiles(solved),
            "statuses": statuses, "unanswered": unanswered}, qs


def in_process(source: dict[str, str], qs: list[np.ndarray], rate: float, warmup: int) -> dict[str, float]:
    ref, _, T0 = start_pose(source)
    wait, local = pacer(rate), []
    for k, q in enumerate(qs):
        T_d, V_d = circle(T0, k / rate)
        t0 = time.perf_counter()
        ref.set_target("tcp", pose=T_d, twist=V_d, twist_frame="world")
        ref.step(q)
        local.append(time.perf_counter() - t0)
        wait()
    return percentiles(local[warmup:])


def cpp_driver(skip: bool) -> Path | None:
    """The built clients/cpp driver (configure + build when missing), or None."""
    if skip or shutil.which("cmake") is None:
        return None
    exe = CPP_BUILD / "qpkin_driver"
    cmd = [["cmake", "-S", str(ROOT / "clients" / "cpp"), "-B", str(CPP_BUILD), "-DCMAKE_BUILD_TYPE=Release"],
           ["cmake", "--build", str(CPP_BUILD), "-j2"]]
    for c in cmd:
        if subprocess.run(c, capture_output=True, check=False).returncode != 0:
            return None
    return exe if exe.is_file() else None


def driver_args(exe: Path, endpoint: str, token: bytes, q0: np.ndarray, center: list[float], ticks: int,
                rate: float, warmup: int, timeout_us: int) -> list[str]:
    """The command line of clients/cpp's driver: ``ticks`` at ``rate`` Hz on ``endpoint``, the
    circle target through ``center`` (x, y, z, qw, qx, qy, qz) in every request."""
    return [str(exe), "--endpoint", endpoint, "--token", token.hex(),
            "--q0", ",".join(repr(float(v)) for v in q0), "--ticks", str(ticks), "--rate", str(rate),
            "--warmup", str(warmup), "--circle", ",".join(repr(float(v)) for v in center),
            "--target-dt", repr(1.0 / rate), "--timeout-us", str(timeout_us)]


def cpp_client(exe: Path, srv: ServerProcess, transport: str, source: dict[str, str], rate: float,
               ticks: int, warmup: int, polling: bool = False) -> dict[str, Any]:
    """The C++ driver on one session; ``polling``: ``--busy-poll-us`` one period, ``--spin-pace``."""
    _, q0, T0 = start_pose(source)
    extra = ["--busy-poll-us", str(int(1e6 / rate)), "--spin-pace", "1"] if polling else []
    endpoint = f"udp://127.0.0.1:{srv.udp_port}" if transport == "udp" else f"uds://{srv.uds_path}"
    center = [*T0[:3, 3], *matrix_to_quat(T0[:3, :3])]
    with Client(srv.address, name="bench-cpp-session", **source) as opener:
        out = subprocess.run([*driver_args(exe, endpoint, opener.session_token, q0, center, ticks, rate,
                                           warmup, 500_000), *extra],
                             capture_output=True, text=True, timeout=600, check=True)
    r: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return {"round_trip": {k: r[k] for k in ("p50_us", "p99_us", "p99.9_us", "max_us")},
            "statuses": r["statuses"], "unanswered": r["timeouts"]}


# ---------------------------------------------------------------------- several sessions
def session_driver(address: str, transport: str, rate: float, ticks: int, out: str, stack: str,
                   phase_s: float = 0.0) -> int:
    """One of the sessions' driver processes (``--_session-driver``): opens its session, says
    ready, waits for "go" on stdin, waits ``phase_s``, ticks, writes its round trips (s) and
    unanswered count."""
    source = sources()[stack]
    _, q, T0 = start_pose(source)
    with Client(address, name="robot", transport=transport, tick_timeout=SESSION_TIMEOUT_S, **source) as c:
        for _ in range(50):  # the first tick (a hold) opens the stream; on a loaded machine it may
            try:             # take longer than the tick timeout: not counted, tried again
                c.tick(q)
                break
            except TickTimeout:
                continue
        gc.collect()
        gc.freeze()
        print("ready", flush=True)
        sys.stdin.readline()
        time.sleep(phase_s)
        rtt, unanswered, echoed = [], 0, 0
        wait = pacer(rate)
        for k in range(ticks):
            T_d, V_d = circle(T0, k / rate)
            t0 = time.perf_counter()
            try:
                cmd = c.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
                rtt.append(time.perf_counter() - t0)
                echoed += 1
                q = cmd.q_next
            except TickTimeout:
                unanswered += 1
            wait()
    Path(out).write_text(json.dumps({"rtt_s": rtt, "unanswered": unanswered, "echoed": echoed}))
    return 0


#: The several-sessions runs: (driver, phases). "aligned": every driver starts its 500 Hz loop at
#: the same instant (one "go" for all), so the requests of a period arrive together and the last
#: one waits for the other seven (the worst case); "random": each driver starts at its own phase
#: of the period, seeded (independent robots, each on its own clock). The C++ drivers are started
#: one after another, each after its own phase offset.
SESSION_RUNS = (("python", "random"), ("python", "aligned"), ("cpp", "random"))
SESSION_PHASE_SEED = 20261216


def session_phases(n: int, rate: float, phases: str) -> list[float]:
    """Each driver's delay (s) before its first tick: 0 for "aligned", else seeded uniform in
    one period."""
    if phases == "aligned":
        return [0.0] * n
    return [float(x) for x in np.random.default_rng(SESSION_PHASE_SEED).uniform(0.0, 1.0 / rate, n)]


def several_sessions(srv: ServerProcess, n: int, rate: float, ticks: int, warmup: int,
                     stack: str, phases: str = "random") -> dict[str, Any]:
    """``n`` Python driver processes, one session each, at ``rate`` Hz (:func:`session_phases`)."""
    tmp = Path(tempfile.mkdtemp(prefix="qpkin-sessions-"))
    delays = session_phases(n, rate, phases)
    procs = [subprocess.Popen([sys.executable, __file__, "--_session-driver", srv.address, "udp", str(rate),
                               str(ticks), str(tmp / f"{i}.json"), stack, repr(float(delays[i]))],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for i in range(n)]
    for p in procs:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    for p in procs:
        p.wait(timeout=600)
    results = [json.loads((tmp / f"{i}.json").read_text()) for i in range(n)]
    shutil.rmtree(tmp, ignore_errors=True)
    rtts = [r["rtt_s"][warmup:] for r in results]
    return _sessions_result(n, stack, rate, ticks, "python", phases, rtts,
                            sum(r["unanswered"] for r in results), sum(r["echoed"] for r in results))


def several_cpp_sessions(exe: Path, srv: ServerProcess, n: int, rate: float, ticks: int, warmup: int,
                         stack: str, phases: str = "random") -> dict[str, Any]:
    """``n`` clients/cpp driver processes, one session each (opened here over gRPC), on UDP."""
    import contextlib

    tmp = Path(tempfile.mkdtemp(prefix="qpkin-cpp-sessions-"))
    source = sources()[stack]
    _, q0, T0 = start_pose(source)
    center = [*T0[:3, 3], *matrix_to_quat(T0[:3, :3])]
    delays = session_phases(n, rate, phases)
    with contextlib.ExitStack() as stack_:
        openers = [stack_.enter_context(Client(srv.address, name=f"bench-cpp-{i}", **source))
                   for i in range(n)]
        procs = [subprocess.Popen(
            [*driver_args(exe, f"udp://127.0.0.1:{srv.udp_port}", o.session_token, q0, center, ticks, rate,
                          warmup, int(SESSION_TIMEOUT_S * 1e6)),
             "--samples", str(tmp / f"{i}.txt"), "--phase-us", str(int(delays[i] * 1e6))],
            stdout=subprocess.PIPE, text=True) for i, o in enumerate(openers)]
        outs = [json.loads(p.communicate(timeout=600)[0].strip().splitlines()[-1]) for p in procs]
    rtts = [list(np.loadtxt(tmp / f"{i}.txt", ndmin=1) * 1e-6) for i in range(n)]
    shutil.rmtree(tmp, ignore_errors=True)
    unanswered = sum(int(o["timeouts"]) for o in outs)
    return _sessions_result(n, stack, rate, ticks, "cpp", phases, rtts, unanswered,
                            sum(int(o["ticks"]) for o in outs) - unanswered)


def _sessions_result(n: int, stack: str, rate: float, ticks: int, client: str, phases: str,
                     rtts: list[list[float]], unanswered: int, answered: int) -> dict[str, Any]:
    pooled = [t for r in rtts for t in r]
    return {"sessions": n, "stack": stack, "rate_hz": rate, "ticks_each": ticks, "client": client,
            "phases": phases, "round_trip": percentiles(pooled), "unanswered": unanswered,
            "answered": answered, "per_session_p99_us": [percentiles(r)["p99_us"] for r in rtts]}


# ---------------------------------------------------------------------- the flood
FLOODER = """
import os, random, socket, sys, time
port, rate, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
rng = random.Random(20261216)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
junk = [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 600))) for _ in range(256)]
prefixes = [b"", b"QPK1", b"QPK1" + os.urandom(16)]
sent, t0 = 0, time.perf_counter()
while (now := time.perf_counter()) - t0 < seconds:
    due = int((now - t0) * rate)
    while sent < due:
        s.sendto(prefixes[sent % 3] + junk[sent % 256], ("127.0.0.1", port))
        sent += 1
    time.sleep(0.0005)
print(sent, flush=True)
"""


def flood(srv: ServerProcess, rate_per_s: float, ticks: int, warmup: int) -> dict[str, Any]:
    source = sources()["one_level"]
    rate = STACK_RATE_HZ["one_level"]
    quiet, _ = python_client(srv, "udp", source, rate, ticks, warmup)
    seconds = ticks / rate + 3.0
    flooder = subprocess.Popen(
        [sys.executable, "-c", FLOODER, str(srv.udp_port), str(rate_per_s), str(seconds)],
        stdout=subprocess.PIPE, text=True)
    time.sleep(0.5)
    noisy, _ = python_client(srv, "udp", source, rate, ticks, warmup)
    sent = int((flooder.communicate(timeout=120)[0] or "0").strip() or 0)
    q99, n99 = quiet["round_trip"]["p99_us"], noisy["round_trip"]["p99_us"]
    return {"flood_rate_per_s": rate_per_s, "garbage_sent": sent, "quiet": quiet, "flooded": noisy,
            "p99_ratio": n99 / q99, "within_2x": n99 <= 2 * q99}


# ---------------------------------------------------------------------- the run
def polling_mode(exe: Path | None, busy_poll_us: int, ticks: int, warmup: int, n_sessions: int,
                 sessions_stack: str, tmp: str) -> dict[str, Any]:
    """The polling mode (module docstring) against a ``--busy-poll-us`` server."""
    out: dict[str, Any] = {"busy_poll_us": busy_poll_us, "stacks": {}, "sessions": []}
    with ServerProcess(metrics_port=-1, udp=0, uds=Path(tmp) / "busy.sock",
                       args=["--allow-config-upload", "--busy-poll-us", str(busy_poll_us)]) as srv:
        for name, source in sources().items():
            rate = STACK_RATE_HZ[name]
            stack: dict[str, Any] = {"rate_hz": rate, "python": {}, "cpp": {}}
            for transport in ("udp", "uds"):
                stack["python"][transport], _ = python_client(srv, transport, source, rate, ticks, warmup,
                                                              polling=True)
                if exe is not None:
                    stack["cpp"][transport] = cpp_client(exe, srv, transport, source, rate, ticks, warmup,
                                                         polling=True)
            out["stacks"][name] = stack
        out["sessions"].append(several_sessions(srv, n_sessions, 500.0, ticks, warmup, sessions_stack))
        if exe is not None:
            out["sessions"].append(several_cpp_sessions(exe, srv, n_sessions, 500.0, ticks, warmup,
                                                        sessions_stack))
    return out


def run(ticks: int, warmup: int, skip_cpp: bool, flood_rate: float, n_sessions: int,
        sessions_stack: str, busy_poll_us: int = 0) -> dict[str, Any]:
    """The whole benchmark (module docstring); ``busy_poll_us`` 0 leaves out the polling mode."""
    tmp = tempfile.mkdtemp(prefix="qpkin-bench-")
    gc.collect()
    gc.freeze()  # as a driver would after its set-up (the server does the same, see docs)
    res: dict[str, Any] = {"ticks": ticks, "warmup": warmup, "floor": {}, "stacks": {}}
    for kind in ("udp", "uds"):
        res["floor"][kind] = echo_floor(kind, 1000.0, ticks, warmup)
    exe = cpp_driver(skip_cpp)
    res["cpp_built"] = exe is not None
    with ServerProcess(metrics_port=-1, udp=0, uds=Path(tmp) / "tick.sock",
                       args=["--allow-config-upload"]) as srv:  # serving: the tick path is warm
        for name, source in sources().items():
            rate = STACK_RATE_HZ[name]
            stack: dict[str, Any] = {"rate_hz": rate, "python": {}, "cpp": {}}
            qs: list[np.ndarray] = []
            for transport in ("grpc", "udp", "uds"):
                stack["python"][transport], qs_t = python_client(srv, transport, source, rate, ticks, warmup)
                qs = qs or qs_t
            if exe is not None:
                for transport in ("udp", "uds"):
                    stack["cpp"][transport] = cpp_client(exe, srv, transport, source, rate, ticks, warmup)
            stack["in_process"] = in_process(source, qs, rate, warmup)
            res["stacks"][name] = stack
        res["sessions"] = []
        for client, phases in SESSION_RUNS:
            if client == "python":
                res["sessions"].append(several_sessions(srv, n_sessions, 500.0, ticks, warmup,
                                                        sessions_stack, phases))
            elif exe is not None:
                res["sessions"].append(several_cpp_sessions(exe, srv, n_sessions, 500.0, ticks, warmup,
                                                            sessions_stack, phases))
        res["flood"] = flood(srv, flood_rate, ticks, warmup)
    if busy_poll_us > 0:
        res["polling"] = polling_mode(exe, busy_poll_us, ticks, warmup, n_sessions, sessions_stack, tmp)
    shutil.rmtree(tmp, ignore_errors=True)
    res["verdicts"] = verdicts(res)
    res["machine"] = {"platform": platform.platform(), "python": platform.python_version(),
                      "cpus": os.cpu_count(), "load_avg": os.getloadavg()}
    res["date"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    return res


def verdicts(res: dict[str, Any]) -> dict[str, bool]:
    """Each target of the issue, met or not, per client and transport: the default mode's, then
    (when run) the polling mode's, those prefixed "polling:"."""
    out = _mode_verdicts(res["stacks"], res["sessions"], "")
    out["garbage flood: p99 within 2x quiet"] = bool(res["flood"]["within_2x"])
    if "polling" in res:
        out.update(_mode_verdicts(res["polling"]["stacks"], res["polling"]["sessions"], "polling: "))
    return out


def _mode_verdicts(stacks: dict[str, Any], sessions: list[dict[str, Any]], prefix: str) -> dict[str, bool]:
    out: dict[str, bool] = {}
    for client in ("python", "cpp"):
        for transport in ("udp", "uds"):
            one = stacks["one_level"][client].get(transport)
            circle_ = stacks["panda_circle"][client].get(transport)
            if one is None or circle_ is None:
                continue
            tag = f"{prefix}{client}_{transport}"
            out[f"{tag}: one_level p99 <= 300 us"] = (one["round_trip"]["p99_us"]
                                                     <= TARGETS_US["datagram_one_level_p99"])
            out[f"{tag}: one_level p99.9 <= 1 ms"] = (one["round_trip"]["p99.9_us"]
                                                     <= TARGETS_US["datagram_one_level_p99.9"])
            out[f"{tag}: panda_circle p99 <= 400 us"] = (circle_["round_trip"]["p99_us"]
                                                        <= TARGETS_US["datagram_panda_circle_p99"])
    for s in sessions:
        tag = f"{prefix}{s['sessions']} sessions at 500 Hz ({s['client']} drivers, {s['phases']} phases)"
        out[f"{tag}: p99 <= 1 ms"] = s["round_trip"]["p99_us"] <= TARGETS_US["sessions_p99"]
        out[f"{tag}: nothing unanswered"] = s["unanswered"] == 0
    return out


def report(res: dict[str, Any]) -> str:
    """The results as a text table (µs)."""
    lines = [f"{res['ticks']} ticks per row (first {res['warmup']} excluded); load average "
             f"{res['machine']['load_avg']}",
             f"{'':44s} {'p50':>7s} {'p99':>7s} {'p99.9':>7s} {'max':>7s}  (µs)"]

    def row(label: str, p: dict[str, float], extra: str = "") -> None:
        if p:
            lines.append(f"  {label:42s} {p['p50_us']:7.0f} {p['p99_us']:7.0f} {p['p99.9_us']:7.0f} "
                         f"{p['max_us']:7.0f}  {extra}")

    lines.append("floor: bare echo, 300 B, blocking sockets, 1 kHz")
    for kind, p in res["floor"].items():
        row(kind, p)
    for name, st in res["stacks"].items():
        lines.append(f"{name} at {st['rate_hz']:.0f} Hz")
        for client in ("python", "cpp"):
            for transport, r in st[client].items():
                row(f"{client} {transport}", r["round_trip"], f"unanswered {r['unanswered']}")
        row("in-process set_target + step", st["in_process"])
        srv_solve = st["python"]["udp"]["server_solve"]
        row("server QP solve (udp run)", srv_solve)
    for s in res["sessions"]:
        lines.append(f"{s['sessions']} sessions, {s['stack']} at 500 Hz each, {s['client']} udp, "
                     f"one process each, {s['phases']} phases")
        row("pooled", s["round_trip"], f"unanswered {s['unanswered']} of {s['answered'] + s['unanswered']}")
    f = res["flood"]
    lines.append(f"garbage flood at {f['flood_rate_per_s']:.0f}/s ({f['garbage_sent']} sent), "
                 "one_level 1 kHz udp")
    row("quiet", f["quiet"]["round_trip"])
    row("flooded", f["flooded"]["round_trip"], f"p99 ratio {f['p99_ratio']:.2f}")
    pm = res.get("polling")
    if pm:
        lines.append(f"polling mode: server --busy-poll-us {pm['busy_poll_us']}; one-session clients poll "
                     "for replies and spin between ticks (opt-in)")
        for name, st in pm["stacks"].items():
            lines.append(f"{name} at {st['rate_hz']:.0f} Hz, polling")
            for client in ("python", "cpp"):
                for transport, r in st[client].items():
                    row(f"{client} {transport}", r["round_trip"], f"unanswered {r['unanswered']}")
        for s in pm["sessions"]:
            lines.append(f"{s['sessions']} sessions, {s['stack']} at 500 Hz each, {s['client']} udp "
                         f"(blocking drivers), {s['phases']} phases, polling server")
            total = s["answered"] + s["unanswered"]
            row("pooled", s["round_trip"], f"unanswered {s['unanswered']} of {total}")
    lines.append("targets:")
    for what, ok in res["verdicts"].items():
        lines.append(f"  {'meets ' if ok else 'MISSES'} {what}")
    return "\n".join(lines)


MARK_START, MARK_END = "<!-- service-latency:start -->", "<!-- service-latency:end -->"
DOCS = (ROOT / "README.md", ROOT / "docs" / "service.md")


def markdown(res: dict[str, Any]) -> str:
    """The run as the Markdown table of the README and docs/service.md (µs)."""
    m = res["machine"]
    load = ", ".join(f"{x:.1f}" for x in m["load_avg"])
    out = [f"`python benchmarks/service.py`, {res['date']}, {m['cpus']} CPUs, load average {load}; "
           f"{res['ticks']} ticks a row, round trip on the client in µs:", "",
           "| what | rate | p50 | p99 | p99.9 | unanswered |", "|---|---|---|---|---|---|"]

    def line(label: str, rate: str, p: dict[str, float], unanswered: Any = "") -> None:
        if p:
            out.append(f"| {label} | {rate} | {p['p50_us']:.0f} | {p['p99_us']:.0f} | {p['p99.9_us']:.0f} | "
                       f"{unanswered} |")

    for kind, p in res["floor"].items():
        line(f"floor: bare {kind} echo (300 B)", "1 kHz", p)
    for name, st in res["stacks"].items():
        rate = f"{st['rate_hz'] / 1000:g} kHz"
        for client in ("python", "cpp"):
            for transport, r in st[client].items():
                line(f"{name}, {client} {transport}", rate, r["round_trip"], r["unanswered"])
        line(f"{name}, in-process step", rate, st["in_process"])
    for s in res["sessions"]:
        line(f"{s['sessions']} sessions ({s['stack']}, {s['client']} udp, {s['phases']} phases, pooled)",
             "500 Hz each", s["round_trip"], f"{s['unanswered']} of {s['answered'] + s['unanswered']}")
    f = res["flood"]
    line("one_level, python udp, quiet", "1 kHz", f["quiet"]["round_trip"], f["quiet"]["unanswered"])
    line(f"… under a {f['flood_rate_per_s']:.0f}/s garbage flood", "1 kHz", f["flooded"]["round_trip"],
         f["flooded"]["unanswered"])
    pm = res.get("polling")
    if pm:
        poll = f"server `--busy-poll-us {pm['busy_poll_us']}`"
        for name, st in pm["stacks"].items():
            rate = f"{st['rate_hz'] / 1000:g} kHz"
            for client in ("python", "cpp"):
                for transport, r in st[client].items():
                    line(f"**polling:** {name}, {client} {transport} polling and spin-paced, {poll}", rate,
                         r["round_trip"], r["unanswered"])
        for s in pm["sessions"]:
            line(f"**polling:** {s['sessions']} sessions ({s['stack']}, {s['client']} udp, blocking drivers, "
                 f"{s['phases']} phases, pooled), {poll}", "500 Hz each", s["round_trip"],
                 f"{s['unanswered']} of {s['answered'] + s['unanswered']}")
    default = {w: ok for w, ok in res["verdicts"].items() if not w.startswith("polling: ")}
    polling = {w.removeprefix("polling: "): ok for w, ok in res["verdicts"].items()
               if w.startswith("polling: ")}
    for title, vs in (("Targets, default mode", default), ("Targets, polling mode", polling)):
        if vs:
            out += ["", f"{title}: " + "; ".join(f"{'met' if ok else '**missed**'}: {what}"
                                                 for what, ok in vs.items()) + "."]
    return "\n".join(out)


def render(res: dict[str, Any], files: tuple[Path, ...] = DOCS) -> None:
    """Replace the table between the markers in ``files`` with :func:`markdown`."""
    table = markdown(res)
    for path in files:
        text = path.read_text()
        a, b = text.find(MARK_START), text.find(MARK_END)
        if a < 0 or b < a:
            raise SystemExit(f"{path}: no {MARK_START} ... {MARK_END} block")
        path.write_text(text[: a + len(MARK_START)] + "\n" + table + "\n" + text[b:])


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--_session-driver":
        address, transport, rate, ticks, out, stack, phase = sys.argv[2:9]
        return session_driver(address, transport, float(rate), int(ticks), out, stack, float(phase))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=250)
    ap.add_argument("--skip-cpp", action="store_true", help="leave out the C++ client")
    ap.add_argument("--flood-rate", type=float, default=20000.0, help="garbage datagrams per second")
    ap.add_argument("--sessions", type=int, default=8)
    ap.add_argument("--sessions-stack", choices=tuple(STACK_RATE_HZ), default="one_level",
                    help="the task stack of the several-sessions run")
    ap.add_argument("--busy-poll-us", type=int, default=2000,
                    help="the polling mode's server --busy-poll-us (0: leave the polling mode out)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--render", action="store_true",
                    help="re-render the latency tables of README.md and docs/service.md")
    ap.add_argument("--render-only", type=Path, metavar="JSON",
                    help="re-render the tables from a results file, without running")
    args = ap.parse_args()
    if args.render_only is not None:
        render(json.loads(args.render_only.read_text()))
        return 0
    res = run(args.ticks, args.warmup, args.skip_cpp, args.flood_rate, args.sessions, args.sessions_stack,
              args.busy_poll_us)
    print(report(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    if args.render:
        render(res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
