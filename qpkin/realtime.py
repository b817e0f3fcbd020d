"""Real-time tuning of a control process on Linux: SCHED_FIFO and a CPU wake-up latency request.

A 500 Hz loop spends most of each period asleep, and every message of a round trip wakes a
sleeping thread. Two standard Linux knobs shorten those wake-ups:

- **SCHED_FIFO** (``priority`` 1–99, ``sched_setscheduler(2)``): a runnable FIFO thread preempts
  every normal (SCHED_OTHER) thread at once instead of waiting for its fair share.
- **A PM QoS CPU latency request** (``/dev/cpu_dma_latency``, in µs): while the file stays open
  with the value written, the cpuidle governor picks no idle state whose exit latency exceeds
  it. ``0`` keeps idle CPUs polling instead of halting, which matters most in a virtual
  machine, where a halted vCPU is descheduled by the host and a wake-up costs tens of µs. It
  costs power (the CPUs never sleep) and is released when the request is closed.

- **CPU affinity** (``cpus``, ``sched_setaffinity(2)``): keeping the controller and the driver
  on different CPUs spares each wake-up a migration and a cold cache. Needs no privilege.

The first two need privileges: root or ``CAP_SYS_NICE`` for FIFO, and write access to
``/dev/cpu_dma_latency`` (in a container: ``--cap-add SYS_NICE --device /dev/cpu_dma_latency``).
:class:`RealtimeTuning` applies what it can and reports the rest in ``problems`` rather than
failing, so a service without the privileges still serves, only with longer wake-ups.

The scheduling policy is per thread on Linux and is inherited by threads created later.
:meth:`RealtimeTuning.__enter__` sets it on *every existing* thread of the process, so call it
after the gRPC server or channel exists (its threads are then included). A thread that must
not run at FIFO priority (a long compile, say) calls :func:`demote_current_thread`.

This module is an adapter around the operating system; nothing in the control math uses it.
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from types import TracebackType

from .errors import InvalidInput

#: The PM QoS device of the CPU wake-up latency request.
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
#: Default FIFO priority: mid-range, the usual choice for a control loop (ros2_control uses 50).
DEFAULT_PRIORITY = 50
#: Default CPU wake-up latency request, µs: never halt.
DEFAULT_CPU_LATENCY_US = 0


def _fifo_range() -> tuple[int, int]:
    if not hasattr(os, "SCHED_FIFO"):
        return (1, 99)
    return (os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO))


def check_priority(priority: int) -> int:
    """``priority`` as a valid SCHED_FIFO priority, or :class:`InvalidInput` naming the range."""
    lo, hi = _fifo_range()
    if isinstance(priority, bool) or not isinstance(priority, int) or not lo <= priority <= hi:
        raise InvalidInput("priority", f"must be an integer in [{lo}, {hi}], got {priority!r}")
    return priority


def check_cpu_latency(us: int) -> int:
    """``us`` as a valid PM QoS latency request (an int32 ≥ 0, µs)."""
    if isinstance(us, bool) or not isinstance(us, int) or not 0 <= us <= 2**31 - 1:
        raise InvalidInput("cpu_latency_us", f"must be an integer ≥ 0 (µs), got {us!r}")
    return us


def thread_ids() -> list[int]:
    """Kernel thread ids of this process (``/proc/self/task``)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]  # 0: the calling thread


def set_fifo(priority: int, tids: list[int] | None = None) -> tuple[list[int], list[str]]:
    """Put the threads ``tids`` (default: all of this process) under SCHED_FIFO at ``priority``.

    Returns the threads changed and one problem string per thread that could not be changed.
    """
    check_priority(priority)
    if not hasattr(os, "sched_setscheduler"):
        return [], ["SCHED_FIFO: not supported on this platform"]
    changed: list[int] = []
    problems: list[str] = []
    for tid in thread_ids() if tids is None else tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as exc:
            problems.append(f"SCHED_FIFO {priority} on thread {tid}: {exc.strerror or exc}")
            if isinstance(exc, PermissionError):
                break  # the same for every other thread
        else:
            changed.append(tid)
    return changed, problems


def check_cpus(cpus: Iterable[int]) -> frozenset[int]:
    """``cpus`` as a non-empty set of CPUs this process may run on, or :class:`InvalidInput`."""
    try:
        chosen = frozenset(int(c) for c in cpus)
    except (TypeError, ValueError):
        raise InvalidInput("cpus", f"must be CPU numbers, got {cpus!r}") from None
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else frozenset(chosen)
    if not chosen or not chosen <= allowed:
        raise InvalidInput(
            "cpus",
            f"must be a non-empty subset of the CPUs allowed here {sorted(allowed)}, got {sorted(chosen)}",
        )
    return chosen


def pin_threads(cpus: frozenset[int]) -> dict[int, set[int]]:
    """Restrict every thread of this process to ``cpus``; returns each changed thread's old set."""
    old: dict[int, set[int]] = {}
    for tid in thread_ids():
        try:
            before = os.sched_getaffinity(tid)
            os.sched_setaffinity(tid, cpus)
        except OSError:  # the thread ended meanwhile
            continue
        old[tid] = before
    return old


def demote_current_thread() -> None:
    """Run the calling thread under the normal policy (SCHED_OTHER) again; no-op if it is."""
    if hasattr(os, "sched_setscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


class CpuLatencyRequest:
    """A PM QoS CPU wake-up latency request, held while this object is open.

    Raises :class:`OSError` when the device is missing or not writable.
    """

    def __init__(self, max_us: int, device: str = CPU_LATENCY_DEVICE) -> None:
        self.max_us = check_cpu_latency(max_us)
        self.device = device
        self._fd: int | None = os.open(device, os.O_WRONLY)
        try:
            os.write(self._fd, struct.pack("i", self.max_us))
        except BaseException:
            self.close()
            raise

    @property
    def held(self) -> bool:
        return self._fd is not None

    def close(self) -> None:
        """Release the request (the kernel drops it when the file is closed)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


@dataclass
class RealtimeTuning:
    """SCHED_FIFO and a CPU set on every thread of the process, and a CPU latency request.

    >>> with RealtimeTuning(priority=50, cpu_latency_us=0, cpus=(1,)) as rt:  # doctest: +SKIP
    ...     print(rt.applied, rt.problems)

    ``priority=None``, ``cpu_latency_us=None`` or ``cpus=None`` (the default) skips that part.
    ``applied`` names what took effect, ``problems`` what did not and why. Leaving the block
    restores SCHED_OTHER and the old CPU sets on the threads it changed and releases the
    latency request.
    """

    priority: int | None = DEFAULT_PRIORITY
    cpu_latency_us: int | None = DEFAULT_CPU_LATENCY_US
    device: str = CPU_LATENCY_DEVICE
    cpus: Iterable[int] | None = None
    applied: list[str] = field(default_factory=list, init=False)
    problems: list[str] = field(default_factory=list, init=False)
    _request: CpuLatencyRequest | None = field(default=None, init=False, repr=False)
    _fifo_tids: list[int] = field(default_factory=list, init=False, repr=False)
    _old_affinity: dict[int, set[int]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.cpus is not None:
            self.cpus = check_cpus(self.cpus)
        if self.priority is not None:
            check_priority(self.priority)
        if self.cpu_latency_us is not None:
            check_cpu_latency(self.cpu_latency_us)

    def __enter__(self) -> RealtimeTuning:
        if self.cpus is not None:
            cpus = frozenset(self.cpus)
            self._old_affinity = pin_threads(cpus)
            listed = ",".join(map(str, sorted(cpus)))
            self.applied.append(f"CPUs {listed} for {len(self._old_affinity)} threads")
        if self.priority is not None:
            self._fifo_tids, problems = set_fifo(self.priority)
            self.problems += problems
            if self._fifo_tids:
                self.applied.append(f"SCHED_FIFO {self.priority} on {len(self._fifo_tids)} threads")
        if self.cpu_latency_us is not None:
            try:
                self._request = CpuLatencyRequest(self.cpu_latency_us, self.device)
                self.applied.append(f"CPU latency request {self.cpu_latency_us} µs")
            except OSError as exc:
                self.problems.append(f"CPU latency request via {self.device}: {exc.strerror or exc}")
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Undo what :meth:`__enter__` applied."""
        if self._request is not None:
            self._request.close()
            self._request = None
        for tid in self._fifo_tids:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        self._fifo_tids = []
        for tid, old in self._old_affinity.items():
            with contextlib.suppress(OSError):
                os.sched_setaffinity(tid, old)
        self._old_affinity = {}
