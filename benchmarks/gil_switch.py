"""What the GIL switch interval does to a tick thread that shares its process with a busy
Python thread: a two-process echo, nothing of qpkin in it.

    python benchmarks/gil_switch.py [--ticks 3000] [--intervals 5000 1000 500 100]

The server process has one thread that blocks in ``recvfrom`` on a Unix datagram socket, runs
≈ 2000 loop iterations of Python per request (a stand-in for a tick) and answers; with
``hog``, a second thread of that process runs Python without blocking (a stand-in for a
session being built, or a gRPC tick on the event loop). The client, in this process, sends one
request per millisecond and times the round trip. A thread woken by its datagram while the
hog holds the GIL waits until the hog is asked to drop it, i.e. about one switch interval
(``sys.setswitchinterval``); ``qpkin serve`` sets 100 µs (qpkin.service.commands).
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import threading
import time

import numpy as np

SERVER = """
import socket, sys, threading
sys.setswitchinterval(float(sys.argv[2]))
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.bind(sys.argv[1])
if sys.argv[3] == "hog":
    def hog():
        while True:
            sum(range(1000))
    threading.Thread(target=hog, daemon=True).start()
print("ready", flush=True)
buf = bytearray(64)
while True:
    n, addr = s.recvfrom_into(buf)
    if n == 1:
        break
    x = 0
    for i in range(2000):
        x += i
    s.sendto(b"r", addr)
"""


def run(interval_s: float, hog: bool, ticks: int, warmup: int) -> dict[str, float]:
    import subprocess

    tmp = tempfile.mkdtemp(prefix="qpkin-gil-")
    path = os.path.join(tmp, "s.sock")
    proc = subprocess.Popen([sys.executable, "-c", SERVER, path, repr(interval_s), "hog" if hog else "alone"],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    c = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    c.bind(os.path.join(tmp, "c.sock"))
    c.connect(path)
    c.settimeout(5.0)
    rtt = []
    deadline = time.perf_counter()
    for _ in range(ticks):
        t0 = time.perf_counter()
        c.send(b"xx")
        c.recv(64)
        rtt.append(time.perf_counter() - t0)
        deadline += 1e-3
        time.sleep(max(0.0, deadline - time.perf_counter()))
    c.send(b"x")
    proc.wait(10)
    c.close()
    a = np.asarray(rtt[warmup:]) * 1e6
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "p99.9_us": float(np.percentile(a, 99.9))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--intervals", type=float, nargs="*", default=[5000, 1000, 500, 100],
                    help="switch intervals to try, µs")
    args = ap.parse_args()
    assert threading.active_count() == 1  # the client has no other thread
    print(f"load average {os.getloadavg()[0]:.1f}; round trip µs p50 / p99 / p99.9")
    for us in args.intervals:
        for hog in (False, True):
            r = run(us * 1e-6, hog, args.ticks, args.warmup)
            what = "with a busy Python thread" if hog else "alone"
            p50, p99, p999 = r["p50_us"], r["p99_us"], r["p99.9_us"]
            print(f"switch {us:6.0f} µs, {what:25s}: {p50:7.0f} {p99:8.0f} {p999:8.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
