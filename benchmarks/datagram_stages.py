"""Where the time of a datagram tick goes: every stage of one round trip, client and server
clocks joined per seq (``time.perf_counter`` is CLOCK_MONOTONIC, one clock for every process
of the host), and A/B variants of the server in one run.

    python benchmarks/datagram_stages.py [--ticks 3000] [--warmup 250] [--json F]

The server is ``qpkin serve --udp 0`` in a child process whose datagram thread is timed by
wrappers around its steps (this script's ``--_server`` mode; each wrapper adds ≈ 0.3 µs). The
client is ``Client`` on UDP, the ``one_level`` stack of benchmarks/service.py at 1 kHz, its own
steps timed the same way. Stages, in µs:

- ``c_pack``: the client builds and serialises the request (targets packed by qpkin.wire);
- ``out``: from the client's send to the server thread running Python after ``recvfrom``
  (the kernel, the thread's wake-up and the GIL);
- ``pre``: framing, token, the service lock and the stream lookup;
- ``parse``: ``ControlRequest`` parse and validation (convert.parse_control);
- ``tick``: ``Session.tick`` (targets, watchdog, ``Controller.step``; ``solve`` is its QP);
- ``reply``: packing the ``ControlReply``;
- ``send``: the ``sendto`` call (on loopback it delivers the datagram and wakes the client);
- ``back``: from the server's send call to the client's ``recv`` returning;
- ``c_unpack``: the client's ``RemoteCommand.from_proto``;
- ``rtt``: the client's send to its recv (what benchmarks/service.py reports, minus pack and
  unpack).

Variants (one server each, one after the other): ``default`` (as shipped: GIL switch interval
100 µs); ``switch_5ms`` (Python's default interval); ``default+opens`` and ``switch_5ms+opens``
(another process opens and closes a session every 0.2 s meanwhile, so the server builds
controllers in a worker thread while this session ticks: the GIL contention of several robots
on one server); ``busy_poll`` (``--busy-poll-us 1000``). The count of ticks that overlapped the
server's periodic sweep (event loop) is reported too.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script from a checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STAGES = ("c_pack", "out", "pre", "parse", "tick", "solve", "reply", "send", "back", "c_unpack", "rtt")
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "switch_5ms": {"switch_s": 5e-3},
    "default+opens": {"opens": True},
    "switch_5ms+opens": {"switch_s": 5e-3, "opens": True},
    "busy_poll": {"args": ["--busy-poll-us", "1000"]},
}


# ---------------------------------------------------------------------- the timed server
def timed_server(out: str, switch_s: float | None, serve_args: list[str]) -> int:
    """``qpkin serve`` with its datagram thread's steps timed; the records go to ``out`` at exit."""
    from qpkin.service import commands, convert, datagram, server
    from qpkin.service import session as sessions

    clock = time.perf_counter
    records: list[dict[str, float]] = []
    sweeps: list[tuple[float, float]] = []
    cur: dict[str, float] = {}
    endpoint = datagram.DatagramEndpoint

    def wrap_handle(f: Any) -> Any:
        def handle(self: Any, view: Any, n: int, addr: Any, t0: float) -> None:
            cur.clear()
            cur["t0"] = t0
            f(self, view, n, addr, t0)
            if "seq" in cur:
                records.append(dict(cur))
        return handle

    def wrap_parse(f: Any) -> Any:
        def parse(payload: Any, session: Any, binding: Any) -> Any:
            cur["parse0"] = clock()
            r = f(payload, session, binding)
            cur["parse1"], cur["seq"] = clock(), r.seq
            return r
        return staticmethod(parse)

    def wrap_tick(f: Any) -> Any:
        def tick(self: Any, stream: Any, inp: Any, now: float) -> Any:
            t = clock()
            r = f(self, stream, inp, now)
            cur["tick"], cur["solve"] = clock() - t, r.solve_time_s
            return r
        return tick

    def wrap_reply(f: Any) -> Any:
        def reply(r: Any) -> Any:
            t = clock()
            out_ = f(r)
            cur["reply"] = clock() - t
            return out_
        return reply

    def wrap_send(f: Any) -> Any:
        def send(self: Any, reply: Any, addr: Any) -> None:
            cur["send0"] = clock()
            f(self, reply, addr)
            cur["send1"] = clock()
        return send

    def wrap_sweep(f: Any) -> Any:
        def sweep(self: Any, now: float) -> None:
            t = clock()
            f(self, now)
            sweeps.append((t, clock()))
        return sweep

    endpoint._handle = wrap_handle(endpoint._handle)  # type: ignore[method-assign]
    endpoint._parse = wrap_parse(endpoint._parse)  # type: ignore[method-assign]
    endpoint._send = wrap_send(endpoint._send)  # type: ignore[method-assign]
    sessions.Session.tick = wrap_tick(sessions.Session.tick)  # type: ignore[method-assign]
    convert.control_reply = wrap_reply(convert.control_reply)
    server.ControllerService.sweep = wrap_sweep(server.ControllerService.sweep)  # type: ignore[method-assign]
    if switch_s is not None:
        commands.GIL_SWITCH_INTERVAL_S = switch_s
    atexit.register(lambda: Path(out).write_text(json.dumps({"ticks": records, "sweeps": sweeps})))
    return commands.main(["serve", *serve_args])


# ---------------------------------------------------------------------- the client
OPENER = """
import sys, time
from qpkin.client import Client
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    with Client(sys.argv[1], config_name="panda_circle", name="opener", role="observer"):
        pass
    time.sleep(0.2)
"""


def run_variant(name: str, spec: dict[str, Any], ticks: int, warmup: int) -> dict[str, Any]:
    import service as bench  # benchmarks/service.py: the stack, the circle, the pacer

    from qpkin.client import Client, RemoteCommand
    from qpkin.proto.qpkin.v1 import controller_pb2 as pb
    from qpkin.service.process import ServerProcess

    source, rate = bench.sources()["one_level"], bench.STACK_RATE_HZ["one_level"]
    tmp = tempfile.mkdtemp(prefix="qpkin-stages-")
    out = os.path.join(tmp, "server.json")
    switch = spec.get("switch_s")
    cmd = [sys.executable, __file__, "--_server", out, repr(switch),
           "--host", "127.0.0.1", "--port", "0", "--metrics-port", "-1", "--udp", "0",
           "--allow-config-upload", *spec.get("args", [])]
    client_rows: list[tuple[int, float, float, float, float]] = []
    with ServerProcess(command=cmd) as srv:
        opener = None
        if spec.get("opens"):
            opener = subprocess.Popen([sys.executable, "-c", OPENER, srv.address, str(ticks / rate + 5)])
            time.sleep(1.0)
        _, q, T0 = bench.start_pose(source)
        with Client(srv.address, name="stages", transport="udp", tick_timeout=0.5, **source) as c:
            transport = c.datagram
            assert transport is not None
            wait = bench.pacer(rate)
            for k in range(ticks):
                T_d, V_d = bench.circle(T0, k / rate)
                a = time.perf_counter()
                req = pb.ControlRequest(seq=k + 1, timestamp_s=time.monotonic(), q=q.tolist())
                target = {"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}}
                req.targets.extend(c.pack_targets(target))
                payload = req.SerializeToString()
                b = time.perf_counter()
                reply = transport.exchange(req.seq, payload)
                d = time.perf_counter()
                if reply is not None:
                    q = RemoteCommand.from_proto(reply).q_next
                    client_rows.append((req.seq, a, b, d, time.perf_counter()))
                wait()
        if opener is not None:
            opener.kill()
            opener.wait()
    data = json.loads(Path(out).read_text())
    server_rows = {int(r["seq"]): r for r in data["ticks"]}
    starts = np.array([s for s, _ in data["sweeps"]])
    ends = np.array([e for _, e in data["sweeps"]])
    rows, overlapped = [], 0
    for seq, a, b, d, e in client_rows[warmup:]:
        r = server_rows.get(seq)
        if r is None:
            continue
        rows.append({"c_pack": b - a, "out": r["t0"] - b, "pre": r["parse0"] - r["t0"],
                     "parse": r["parse1"] - r["parse0"], "tick": r["tick"], "solve": r["solve"],
                     "reply": r["reply"], "send": r["send1"] - r["send0"], "back": d - r["send1"],
                     "c_unpack": e - d, "rtt": d - b})
        overlapped += bool(np.any((starts < d) & (ends > b)))
    stats = {k: percentiles([row[k] for row in rows]) for k in STAGES}
    return {"variant": name, "spec": spec, "ticks": len(rows), "stages": stats,
            "sweeps": len(starts), "ticks_overlapping_a_sweep": overlapped,
            "load_avg": os.getloadavg()}


def percentiles(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "p99.9_us": float(np.percentile(a, 99.9)), "mean_us": float(a.mean())}


def report(results: list[dict[str, Any]]) -> str:
    lines = ["µs, p50 / p99 / p99.9 (one_level, Python client, UDP, 1 kHz)"]
    head = f"{'stage':10s}" + "".join(f"{r['variant']:>24s}" for r in results)
    lines.append(head)
    for k in STAGES:
        cells = "".join(
            f"{r['stages'][k]['p50_us']:8.0f}{r['stages'][k]['p99_us']:8.0f}{r['stages'][k]['p99.9_us']:8.0f}"
            for r in results)
        lines.append(f"{k:10s}{cells}")
    lines.append("ticks overlapping a sweep: " + ", ".join(
        f"{r['variant']} {r['ticks_overlapping_a_sweep']} of {r['ticks']}" for r in results))
    lines.append("load average after each: " + ", ".join(f"{r['load_avg'][0]:.1f}" for r in results))
    return "\n".join(lines)


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--_server":
        switch = None if sys.argv[3] == "None" else float(sys.argv[3])
        return timed_server(sys.argv[2], switch, sys.argv[4:])
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=250)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    results = [run_variant(v, VARIANTS[v], args.ticks, args.warmup) for v in args.variants]
    print(report(results))
    if args.json:
        args.json.write_text(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                                         "cpus": os.cpu_count(), "results": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
