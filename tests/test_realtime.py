"""qpkin.realtime (SCHED_FIFO, the CPU wake-up latency request) and its wiring into ``qpkin serve``.

Every effect is checked against an independent view: the kernel's scheduling policy of each
thread (``os.sched_getscheduler(tid)``/``os.sched_getparam(tid)``), the bytes in the device
file, the process's open file descriptors (``/proc/self/fd``) and the JSON log events and
``/proc/<pid>/task`` of a real server process.

The tests that need SCHED_FIFO skip only when a probe ``sched_setscheduler`` is refused
(PermissionError); an autouse fixture puts every thread of the test process back under
SCHED_OTHER after each test, so a failing test cannot leave the suite running at FIFO priority.
"""

from __future__ import annotations

import errno
import os
import shutil
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from qpkin import InvalidInput, cli
from qpkin.realtime import (
    CPU_LATENCY_DEVICE,
    CpuLatencyRequest,
    RealtimeTuning,
    check_cpu_latency,
    check_cpus,
    check_priority,
    demote_current_thread,
    set_fifo,
    thread_ids,
)
from qpkin.service import commands
from qpkin.service.process import ServerProcess

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux scheduling APIs")

CLI = CliRunner()
#: The kernel's SCHED_FIFO priority range on Linux (sched(7)).
FIFO_MIN, FIFO_MAX = 1, 99
INT32_MAX = 2**31 - 1
SETTINGS = settings(derandomize=True, max_examples=200, deadline=None, database=None)


# ----------------------------------------------------------------------------- helpers


def policy(tid: int) -> tuple[int, int]:
    """(policy, priority) of thread ``tid`` as the kernel reports it."""
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


def live_tids(pid: int | str = "self") -> list[int]:
    return sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))


def fds_on(path: Path) -> int:
    """How many open descriptors of this process refer to ``path``."""
    n = 0
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}") == str(path):
                n += 1
        except OSError:  # the listing's own descriptor, closed meanwhile
            continue
    return n


def _restore_all_threads() -> None:
    for tid in live_tids():
        try:
            if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            continue


@pytest.fixture(autouse=True)
def _back_to_sched_other() -> Iterator[None]:
    yield
    _restore_all_threads()


@pytest.fixture
def fifo_allowed() -> None:
    """Skip (with the reason) only when the kernel refuses SCHED_FIFO to this process."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_MIN))
    except PermissionError as exc:
        pytest.skip(f"SCHED_FIFO not permitted here (needs root or CAP_SYS_NICE): {exc}")
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    assert policy(0) == (os.SCHED_OTHER, 0)


class Parked:
    """A thread that records its kernel tid, then waits until released."""

    def __init__(self, body: Callable[[], None] | None = None) -> None:
        self.tid = 0
        self.ready = threading.Event()
        self.release = threading.Event()
        self.body = body
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        self.tid = threading.get_native_id()
        if self.body is not None:
            self.body()
        self.ready.set()
        self.release.wait(10.0)

    def __enter__(self) -> Parked:
        self.thread.start()
        assert self.ready.wait(5.0)
        return self

    def __exit__(self, *exc: object) -> None:
        self.release.set()
        self.thread.join(5.0)


# ----------------------------------------------------------------------------- validation


def test_the_fifo_range_is_the_kernels() -> None:
    assert (os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)) == (
        FIFO_MIN,
        FIFO_MAX,
    )


@seed(20261214)
@SETTINGS
@given(st.integers(FIFO_MIN, FIFO_MAX))
def test_check_priority_passes_valid_priorities_through(p: int) -> None:
    assert check_priority(p) == p


@seed(20261214)
@SETTINGS
@given(st.integers(max_value=FIFO_MIN - 1) | st.integers(min_value=FIFO_MAX + 1))
def test_check_priority_rejects_out_of_range(p: int) -> None:
    with pytest.raises(InvalidInput) as info:
        check_priority(p)
    assert info.value.field == "priority"


@seed(20261214)
@SETTINGS
@given(st.integers(0, INT32_MAX))
def test_check_cpu_latency_passes_valid_requests_through(us: int) -> None:
    assert check_cpu_latency(us) == us


@seed(20261214)
@SETTINGS
@given(st.integers(max_value=-1) | st.integers(min_value=INT32_MAX + 1))
def test_check_cpu_latency_rejects_out_of_range(us: int) -> None:
    with pytest.raises(InvalidInput) as info:
        check_cpu_latency(us)
    assert info.value.field == "cpu_latency_us"


@pytest.mark.parametrize("bad", [True, False, 50.0, 1.5, "50", None], ids=repr)
def test_check_priority_rejects_non_integers(bad: Any) -> None:
    with pytest.raises(InvalidInput) as info:
        check_priority(bad)
    assert info.value.field == "priority"


@pytest.mark.parametrize("bad", [True, False, 0.0, 10.5, "0", None], ids=repr)
def test_check_cpu_latency_rejects_non_integers(bad: Any) -> None:
    with pytest.raises(InvalidInput) as info:
        check_cpu_latency(bad)
    assert info.value.field == "cpu_latency_us"


def test_realtime_tuning_validates_on_construction() -> None:
    with pytest.raises(InvalidInput) as info:
        RealtimeTuning(priority=0, cpu_latency_us=None)
    assert info.value.field == "priority"
    with pytest.raises(InvalidInput) as info:
        RealtimeTuning(priority=None, cpu_latency_us=-1)
    assert info.value.field == "cpu_latency_us"


def test_thread_ids_are_the_kernels() -> None:
    with Parked() as t:
        ids = thread_ids()
        assert ids == live_tids()
        assert os.getpid() in ids and t.tid in ids


# ----------------------------------------------------------------------------- CPU latency request


@pytest.mark.parametrize("us", [0, 125, INT32_MAX])
def test_cpu_latency_request_writes_the_int32_and_holds_the_file(tmp_path: Path, us: int) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    req = CpuLatencyRequest(us, device=str(dev))
    try:
        assert dev.read_bytes() == struct.pack("i", us)
        assert req.held
        assert fds_on(dev) == 1
    finally:
        req.close()
    assert not req.held
    assert fds_on(dev) == 0
    req.close()  # twice: a no-op
    assert not req.held


def test_cpu_latency_request_on_a_missing_device_raises_oserror(tmp_path: Path) -> None:
    dev = tmp_path / "no_such_device"
    with pytest.raises(OSError):
        CpuLatencyRequest(0, device=str(dev))
    assert not dev.exists()


def test_cpu_latency_request_validates_before_opening(tmp_path: Path) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    with pytest.raises(InvalidInput):
        CpuLatencyRequest(-1, device=str(dev))
    assert fds_on(dev) == 0 and dev.read_bytes() == b""


def test_the_real_device_reports_our_request_while_held() -> None:
    """The kernel's PM QoS value (reading the device) is 0 while a 0 µs request is held."""
    try:
        req = CpuLatencyRequest(0)
    except OSError as exc:
        pytest.skip(f"{CPU_LATENCY_DEVICE} not writable here: {exc}")
    try:
        with open(CPU_LATENCY_DEVICE, "rb") as f:
            assert struct.unpack("i", f.read(4)) == (0,)
    finally:
        req.close()


def test_tuning_with_only_a_latency_request(tmp_path: Path) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    before = {tid: policy(tid) for tid in live_tids()}
    with RealtimeTuning(priority=None, cpu_latency_us=20, device=str(dev)) as rt:
        assert rt.applied == ["CPU latency request 20 µs"]
        assert rt.problems == []
        assert dev.read_bytes() == struct.pack("i", 20)
        assert fds_on(dev) == 1
        assert {tid: policy(tid) for tid in before} == before  # no scheduling change
    assert fds_on(dev) == 0


def test_tuning_with_a_missing_device_reports_a_problem(tmp_path: Path) -> None:
    dev = tmp_path / "missing"
    with RealtimeTuning(priority=None, cpu_latency_us=0, device=str(dev)) as rt:
        assert rt.applied == []
        assert len(rt.problems) == 1
        assert str(dev) in rt.problems[0]
    assert not dev.exists()


# ----------------------------------------------------------------------------- SCHED_FIFO


@pytest.mark.usefixtures("fifo_allowed")
def test_tuning_puts_every_thread_under_fifo_and_back() -> None:
    with Parked() as early:  # started before entering
        assert policy(early.tid) == (os.SCHED_OTHER, 0)
        with RealtimeTuning(priority=10, cpu_latency_us=None) as rt:
            inside = live_tids()
            assert early.tid in inside and os.getpid() in inside
            assert {tid: policy(tid) for tid in inside} == {tid: (os.SCHED_FIFO, 10) for tid in inside}
            assert rt.problems == []
            assert rt.applied == [f"SCHED_FIFO 10 on {len(inside)} threads"]
        after = [tid for tid in inside if tid in live_tids()]
        assert early.tid in after
        assert {tid: policy(tid) for tid in after} == {tid: (os.SCHED_OTHER, 0) for tid in after}


@pytest.mark.usefixtures("fifo_allowed")
def test_threads_created_inside_inherit_fifo_and_demote_returns_to_other() -> None:
    own_view: dict[str, tuple[int, int]] = {}
    demote_now = threading.Event()
    demoted = threading.Event()

    def demote_self() -> None:
        own_view["start"] = policy(0)
        demote_current_thread()
        own_view["after_demote"] = policy(0)

    with RealtimeTuning(priority=12, cpu_latency_us=None) as rt:
        assert rt.problems == []
        with Parked(demote_self):  # ready is set only after the demotion
            pass
        assert own_view["start"] == (os.SCHED_FIFO, 12)
        assert own_view["after_demote"] == (os.SCHED_OTHER, 0)

        with Parked() as late:  # created inside the block: inherits FIFO 12
            assert policy(late.tid) == (os.SCHED_FIFO, 12)  # the kernel's view from outside

        tid: dict[str, int] = {}
        ready = threading.Event()

        def run() -> None:
            tid["tid"] = threading.get_native_id()
            ready.set()
            demote_now.wait(5.0)
            demote_current_thread()
            demoted.set()
            time.sleep(0.3)  # stay alive to be observed

        t = threading.Thread(target=run, daemon=True)
        t.start()
        assert ready.wait(5.0)
        assert policy(tid["tid"]) == (os.SCHED_FIFO, 12)
        demote_now.set()
        assert demoted.wait(5.0)
        assert policy(tid["tid"]) == (os.SCHED_OTHER, 0)
        assert policy(0) == (os.SCHED_FIFO, 12)  # only the calling thread was demoted
        t.join(5.0)


def test_demote_is_a_no_op_on_a_normal_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[object] = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a))
    assert policy(0)[0] == os.SCHED_OTHER
    demote_current_thread()
    assert calls == []


def test_without_the_privilege_nothing_is_applied_and_nothing_raised(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    calls: list[int] = []

    def refuse(tid: int, pol: int, param: object) -> None:
        calls.append(tid)
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    before = {tid: policy(tid) for tid in live_tids()}
    with RealtimeTuning(priority=10, cpu_latency_us=None) as rt:
        assert rt.applied == []
        assert len(rt.problems) == 1  # once, not once per thread
        assert "SCHED_FIFO 10" in rt.problems[0] and "Operation not permitted" in rt.problems[0]
        assert {tid: policy(tid) for tid in before} == before
    assert len(calls) == 1  # one refusal; no restore attempted on threads it never changed

    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    with RealtimeTuning(priority=10, cpu_latency_us=0, device=str(dev)) as rt:
        assert rt.applied == ["CPU latency request 0 µs"]  # the other half still applies
        assert len(rt.problems) == 1 and "SCHED_FIFO" in rt.problems[0]
    assert fds_on(dev) == 0


def test_set_fifo_without_the_privilege_reports_one_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(tid: int, pol: int, param: object) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    changed, problems = set_fifo(20)
    assert changed == []
    assert len(problems) == 1 and "SCHED_FIFO 20" in problems[0]


@pytest.mark.usefixtures("fifo_allowed")
def test_a_partial_failure_still_restores_the_threads_that_were_changed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """If one thread cannot be changed, leaving the block must still undo the others.

    The docstring: "Leaving the block restores SCHED_OTHER on the threads it changed".
    """
    real = os.sched_setscheduler
    with Parked() as stubborn:

        def fail_one(tid: int, pol: int, param: os.sched_param) -> None:
            if tid == stubborn.tid and pol == os.SCHED_FIFO:
                raise OSError(errno.EINVAL, "Invalid argument")
            real(tid, pol, param)

        monkeypatch.setattr(os, "sched_setscheduler", fail_one)
        with RealtimeTuning(priority=10, cpu_latency_us=None) as rt:
            assert len(rt.problems) == 1 and str(stubborn.tid) in rt.problems[0]
            assert policy(os.getpid()) == (os.SCHED_FIFO, 10)  # the main thread was changed
            assert policy(stubborn.tid) == (os.SCHED_OTHER, 0)
        assert policy(os.getpid()) == (os.SCHED_OTHER, 0)


# ----------------------------------------------------------------------------- wiring


def test_realtime_tuning_from_the_serve_options() -> None:
    assert commands.realtime_tuning(False, 50, 0) is None
    assert commands.realtime_tuning(False, 0, -7) is None  # not enabled: nothing checked
    rt = commands.realtime_tuning(True, 50, -1)
    assert rt is not None and rt.priority == 50 and rt.cpu_latency_us is None
    rt = commands.realtime_tuning(True, 50, 0)
    assert rt is not None and (rt.priority, rt.cpu_latency_us, rt.device) == (50, 0, CPU_LATENCY_DEVICE)
    assert rt.applied == [] and rt.problems == []  # nothing applied before entering
    with pytest.raises(InvalidInput) as info:
        commands.realtime_tuning(True, 0, 0)
    assert info.value.field == "priority"


@pytest.fixture
def no_serve(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    calls: list[tuple[Any, ...]] = []

    def fake_serve(*args: Any, **server_options: Any) -> int:  # options: --udp, --tls-*, ...
        calls.append(args)
        return 0

    monkeypatch.setattr(commands, "serve", fake_serve)
    return calls


@pytest.mark.parametrize("prio", ["0", "100"])
def test_cli_rejects_a_bad_priority_with_a_usage_error(no_serve: list[tuple[Any, ...]], prio: str) -> None:
    res = CLI.invoke(cli.app, ["serve", "--realtime", "--rt-priority", prio])
    assert res.exit_code == 2, res.output
    assert "--rt-priority" in res.output
    assert no_serve == []


def test_cli_passes_the_tuning_to_serve(no_serve: list[tuple[Any, ...]]) -> None:
    res = CLI.invoke(cli.app, ["serve", "--realtime", "--rt-priority", "7", "--cpu-latency-us", "-1",
                               "--port", "0", "--metrics-port", "0"])
    assert res.exit_code == 0, res.output
    (args,) = no_serve
    rt = args[-1]
    assert isinstance(rt, RealtimeTuning) and (rt.priority, rt.cpu_latency_us) == (7, None)
    no_serve.clear()
    res = CLI.invoke(cli.app, ["serve", "--port", "0", "--metrics-port", "0"])
    assert res.exit_code == 0, res.output
    assert no_serve[0][-1] is None


def test_cli_rejects_a_cpu_latency_beyond_int32_with_a_usage_error(no_serve: list[tuple[Any, ...]]) -> None:
    res = CLI.invoke(cli.app, ["serve", "--realtime", "--cpu-latency-us", str(INT32_MAX + 1)])
    assert res.exit_code == 2, (res.output, repr(res.exception))
    assert isinstance(res.exception, SystemExit)
    assert no_serve == []


def test_module_entry_point_rejects_a_bad_priority(no_serve: list[tuple[Any, ...]]) -> None:
    with pytest.raises(SystemExit) as info:
        commands.main(["serve", "--realtime", "--rt-priority", "0"])
    assert info.value.code == 2
    assert no_serve == []


# ----------------------------------------------------------------------------- a real server


def _wait_for_tuning_events(srv: ServerProcess, timeout: float = 10.0) -> None:
    """The realtime events follow ``serving`` (the tuning is applied once the server runs)."""
    deadline = time.monotonic() + timeout
    while not (srv.events("realtime") or srv.events("realtime_unavailable")):
        assert srv.alive(), "".join(srv.raw_stderr[-40:])
        assert time.monotonic() < deadline, "no realtime event:\n" + "".join(srv.raw_stderr[-40:])
        time.sleep(0.02)


def test_a_realtime_server_runs_its_threads_under_fifo() -> None:
    with ServerProcess(realtime=True) as srv:
        assert srv.proc is not None
        pid = srv.proc.pid
        _wait_for_tuning_events(srv)
        rt_events = srv.events("realtime")
        unavailable = srv.events("realtime_unavailable")
        assert rt_events or unavailable
        if os.geteuid() == 0:
            assert unavailable == [], unavailable
            (event,) = rt_events
            assert any(a.startswith("SCHED_FIFO 50 on ") for a in event["applied"]), event
            views: dict[int, tuple[int, int]] = {}
            for tid in live_tids(pid):
                try:
                    views[tid] = policy(tid)
                except ProcessLookupError:
                    continue
            assert views[pid] == (os.SCHED_FIFO, 50), views
            fifo = [tid for tid, v in views.items() if v == (os.SCHED_FIFO, 50)]
            assert len(fifo) >= 2, views
            # anything not FIFO 50 is the kernel warm-up thread, which demoted itself
            assert all(v == (os.SCHED_OTHER, 0) for tid, v in views.items() if tid not in fifo), views
        else:
            assert any("SCHED_FIFO" in p for e in unavailable for p in e["problems"]), unavailable
        assert commands.health("127.0.0.1", srv.port, 5.0) == 0
        assert srv.terminate() == 0
    assert srv.events("stopped")


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="needs util-linux setpriv")
def test_a_server_without_cap_sys_nice_warns_and_serves() -> None:
    """A real process that may not use SCHED_FIFO: a warning, no FIFO thread, still healthy."""
    cmd = ["setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--",
           sys.executable, "-m", "qpkin.service.commands", "serve", "--host", "127.0.0.1",
           "--port", "0", "--metrics-port", "0", "--realtime", "--cpu-latency-us", "-1"]
    with ServerProcess(command=cmd) as srv:
        assert srv.proc is not None
        _wait_for_tuning_events(srv)
        (warning,) = srv.events("realtime_unavailable")
        assert warning["level"] == "warning"
        assert len(warning["problems"]) == 1 and "SCHED_FIFO 50" in warning["problems"][0], warning
        assert srv.events("realtime") == []  # nothing applied: FIFO refused, no latency request
        # the exec'd server is the setpriv process itself (setpriv execs, it does not fork)
        assert all(policy(tid)[0] == os.SCHED_OTHER for tid in live_tids(srv.proc.pid))
        assert commands.health("127.0.0.1", srv.port, 5.0) == 0
        assert srv.terminate() == 0


# ----------------------------------------------------------------------------- CPU affinity

ALLOWED_CPUS = sorted(os.sched_getaffinity(0))


@SETTINGS
@given(st.lists(st.integers(min_value=-4, max_value=4096), max_size=4))
def test_check_cpus_accepts_exactly_the_nonempty_subsets_of_the_allowed_cpus(cpus: list[int]) -> None:
    ok = bool(cpus) and set(cpus) <= set(ALLOWED_CPUS)
    if ok:
        assert check_cpus(cpus) == frozenset(cpus)
    else:
        with pytest.raises(InvalidInput) as info:
            check_cpus(cpus)
        assert info.value.field == "cpus"


@pytest.mark.parametrize("text", ["x", "1,,a", "1.5"])
def test_parse_cpus_names_the_field(text: str) -> None:
    with pytest.raises(InvalidInput) as info:
        commands.parse_cpus(text)
    assert info.value.field == "cpus"


def test_tuning_pins_every_thread_and_restores_the_old_sets() -> None:
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait, daemon=True)
    worker.start()
    try:
        before = {tid: os.sched_getaffinity(tid) for tid in live_tids()}
        target = {ALLOWED_CPUS[0]}
        with RealtimeTuning(priority=None, cpu_latency_us=None, cpus=target) as rt:
            assert rt.problems == [] and rt.applied[0].startswith(f"CPUs {ALLOWED_CPUS[0]} for ")
            assert {tid: os.sched_getaffinity(tid) for tid in live_tids()} == {t: target for t in before}
        assert {tid: os.sched_getaffinity(tid) for tid in live_tids()} == before
    finally:
        stop.set()
        worker.join()


def test_cli_rejects_cpus_outside_the_allowed_set(no_serve: list[tuple[Any, ...]]) -> None:
    res = CLI.invoke(cli.app, ["serve", "--cpus", str(max(ALLOWED_CPUS) + 1)])
    assert res.exit_code == 2, res.output
    assert no_serve == []


def test_a_server_with_cpus_runs_every_thread_there() -> None:
    cpu = ALLOWED_CPUS[-1]
    with ServerProcess(cpus=str(cpu)) as srv:
        assert srv.proc is not None
        _wait_for_tuning_events(srv)
        (event,) = srv.events("realtime")
        assert event["applied"][0].startswith(f"CPUs {cpu} for ")
        sets = {}
        for tid in live_tids(srv.proc.pid):
            try:
                sets[tid] = os.sched_getaffinity(tid)
            except ProcessLookupError:
                continue
        assert sets and all(s == {cpu} for s in sets.values()), sets
        # --cpus alone changes no scheduling policy
        assert policy(srv.proc.pid) == (os.SCHED_OTHER, 0)
        assert commands.health("127.0.0.1", srv.port, 5.0) == 0
        assert srv.terminate() == 0
