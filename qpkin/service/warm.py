"""Warming the tick path before a server reports SERVING.

A fresh process pays for several things on its first ticks: numba loads (or compiles) each
kernel on its first call, the controller's first solves set up the solver, the service's own
conversions run for the first time, and the first full garbage collection traverses everything
the start-up imported. On a 2-core machine that is 0.5–2 s with a warm numba cache (≈10 s with a
cold one), far beyond a session's ``state_timeout_s`` (0.1 s by default), so a session opened
right after start would trip its watchdog (STALE_STATE). :class:`Warmup`, created before anything
touches a kernel, does all of it before the server marks its health SERVING
(:func:`warm_tick_path` runs steps 1–3 in one call):

1. :func:`seed_numba_cache`: copy a pre-compiled numba cache shipped read-only in an image
   (``$QPKIN_NUMBA_CACHE_SEED``) into the writable ``$NUMBA_CACHE_DIR`` (a tmpfs under
   ``--read-only``; numba only uses a cache directory it can write to);
2. the kernels' own warm-up (every kernel for the tick's argument types);
3. a dry session of the served config through the service's own path: a ControlRequest parsed by
   :func:`convert.parse_control`, :meth:`Session.tick` (first tick: hold; then controller steps)
   and :func:`convert.control_reply`, with no client and no network;
4. once warm, a full garbage collection and ``gc.freeze()`` (:meth:`Warmup.serving`): the
   collector never again traverses the objects of the start-up, whose full collection would
   otherwise stall a session for 0.2–0.4 s.

From the start, numba compilations are counted (:class:`CompileCounter`): ``compiled == 0`` in
the report means every kernel came from the on-disk cache, i.e. the shipped cache is valid for
this interpreter, numba version, source and CPU. After SERVING the counter stays installed, so a
kernel compiled on the tick path later is reported (the server logs ``late_compile``).

``python -m qpkin.service.warm [CONFIG]`` runs the same warm-up once and prints the report (the
Docker image builds its numba cache with it).
"""

from __future__ import annotations

import gc
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .configs import SessionConfig, load_session_config

#: Environment variable naming a read-only, pre-compiled numba cache to copy from.
SEED_ENV = "QPKIN_NUMBA_CACHE_SEED"
#: Control messages of the dry session: the first is a hold, the others step the controller.
DRY_TICKS = 4


@dataclass(frozen=True)
class WarmReport:
    """What a :class:`Warmup` did.

    ``seconds``: wall time from the seed copy to the end of the dry session (s).
    ``seeded_files``: cache files copied from the seed. ``jit``: the kernels run compiled by
    numba. ``compiled``: qpkin kernels numba compiled (0: all loaded from the cache), counted
    from the Warmup's creation. ``compiled_kernels``: their names. ``dry_ticks``: control
    messages of the dry session, ``dry_status``: its last status.
    """

    seconds: float
    seeded_files: int
    jit: bool
    compiled: int
    compiled_kernels: tuple[str, ...] = field(default_factory=tuple)
    dry_ticks: int = 0
    dry_status: str = ""

    def as_log(self) -> dict[str, Any]:
        """The fields as a JSON-able dict (for the ``tick_path_warm`` log event)."""
        return {
            "seconds": round(self.seconds, 3),
            "seeded_files": self.seeded_files,
            "jit": self.jit,
            "compiled": self.compiled,
            "compiled_kernels": list(self.compiled_kernels),
            "dry_ticks": self.dry_ticks,
            "dry_status": self.dry_status,
        }


class CompileCounter:
    """A numba event listener counting qpkin's kernels compiled (``numba:compile`` events of
    functions defined in qpkin; a load from the cache is not one).

    ``on_late(name)`` is called for every compilation after :meth:`mark_ready` (from the
    compiling thread), so a server can log kernels compiled while it serves.
    """

    def __init__(self) -> None:
        import numba.core.event

        ev: Any = numba.core.event  # numba's functions carry no type annotations

        class _Listener(ev.Listener):  # type: ignore[misc]  # a base class of type Any
            def on_start(inner, event: Any) -> None:  # noqa: N805 - closure over the counter
                self._started(event)

            def on_end(inner, event: Any) -> None:  # noqa: N805
                pass

        self._ev = ev
        self._listener = _Listener()
        self._lock = threading.Lock()
        self.names: list[str] = []
        self._ready = False
        self.on_late: Callable[[str], None] | None = None
        ev.register("numba:compile", self._listener)

    def _started(self, event: Any) -> None:
        data = event.data or {}
        py_func: Any = getattr(data.get("dispatcher"), "py_func", None)
        if not getattr(py_func, "__module__", "").startswith("qpkin"):
            return  # numba's own overloads, compiled inside a qpkin kernel's compilation
        name = str(py_func.__name__)
        with self._lock:
            if not self._ready:
                self.names.append(name)
                return
        if self.on_late is not None:
            self.on_late(name)

    def mark_ready(self) -> None:
        """From now on compilations are *late* (reported through ``on_late``)."""
        with self._lock:
            self._ready = True

    def close(self) -> None:
        """Stop listening."""
        self._ev.unregister("numba:compile", self._listener)


def seed_numba_cache(seed: str | Path | None = None, cache_dir: str | Path | None = None) -> int:
    """Copy the cache files of ``seed`` that ``cache_dir`` lacks; returns how many were copied.

    Defaults: ``$QPKIN_NUMBA_CACHE_SEED`` and ``$NUMBA_CACHE_DIR``; nothing happens (0) when
    either is unset, the seed does not exist, or both name the same directory. Files already
    in ``cache_dir`` are kept (they are newer or the same). Modification times are copied too.
    """
    seed = seed if seed is not None else os.environ.get(SEED_ENV)
    cache_dir = cache_dir if cache_dir is not None else os.environ.get("NUMBA_CACHE_DIR")
    if not seed or not cache_dir:
        return 0
    src, dst = Path(seed), Path(cache_dir)
    if not src.is_dir() or (dst.exists() and src.resolve() == dst.resolve()):
        return 0
    copied = 0
    for path in src.rglob("*"):
        if not path.is_file():
            continue
        target = dst / path.relative_to(src)
        if target.exists():
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
        copied += 1
    return copied


def dry_session(cfg: SessionConfig, ticks: int = DRY_TICKS) -> str:
    """Run ``ticks`` Control messages of ``cfg`` through the service path; the last status.

    The robot starts at its home configuration and stays there: the tasks hold the measured
    state (their targets are initialised from it), so the controller solves its real problem
    with zero error. Nothing leaves the process.
    """
    from ..proto.qpkin.v1 import controller_pb2 as pb
    from . import convert
    from .session import Role, Session

    ctrl = cfg.build()
    now = time.monotonic()
    session = Session("warm-up", cfg, ctrl, now)
    client = session.attach("warm-up", Role.WRITER, now)
    stream = session.open_stream(client.client_id, now)
    q = ctrl.robot.q_home.tolist()
    status = ""
    for seq in range(1, ticks + 1):
        now += ctrl.dt
        inp = convert.parse_control(pb.ControlRequest(seq=seq, q=q), ctrl)
        result = session.tick(stream, inp, now)
        convert.control_reply(result)
        status = result.status.name
    session.close_stream(stream)
    return status


class Warmup:
    """The warm-up of one server process, begun before anything touches a kernel.

    Creating it seeds the numba cache and, when the kernels run under numba, installs the
    :class:`CompileCounter` (so compilations caused by validating the config count too);
    :meth:`run` warms the kernels and runs the dry session; :meth:`serving` freezes the heap and
    turns later compilations into ``on_late`` calls; :meth:`close` stops listening.
    """

    def __init__(self) -> None:
        from .. import jit

        self._t0 = time.perf_counter()
        self.seeded = seed_numba_cache()
        self.jit = jit.compiled()  # creates the dispatchers (imports numba); compiles nothing
        self.counter = CompileCounter() if self.jit else None

    def run(self, cfg: SessionConfig | None) -> WarmReport:
        """Warm the kernels and run a dry session of ``cfg`` (None: the kernels only).

        Raises what the kernels or the config raise: a server that cannot tick must not report
        SERVING.
        """
        from ..warmup import warmup

        warmup()
        status, ticks = "", 0
        if cfg is not None:
            status, ticks = dry_session(cfg), DRY_TICKS
        names = tuple(self.counter.names) if self.counter is not None else ()
        seconds = time.perf_counter() - self._t0
        return WarmReport(seconds, self.seeded, self.jit, len(names), names, ticks, status)

    def serving(self, on_late: Callable[[str], None] | None = None) -> None:
        """The server is about to report SERVING: collect, then freeze the heap, and report
        compilations from now on through ``on_late(kernel_name)``.

        ``gc.freeze()`` moves every object alive now (the imported libraries, the warm kernels:
        ≈180 000 objects) into the permanent generation, so the collector never traverses them
        again: a full collection of that heap takes 0.2–0.4 s on a 2-core machine, and one
        during a session would stall its ticks past ``state_timeout_s``.
        """
        gc.collect()
        gc.freeze()
        if self.counter is not None:
            self.counter.on_late = on_late
            self.counter.mark_ready()

    def close(self) -> None:
        """Stop counting compilations."""
        if self.counter is not None:
            self.counter.close()


def warm_tick_path(cfg: SessionConfig | None) -> WarmReport:
    """Seed, warm and dry-run in one call (:class:`Warmup`), then stop counting; the report."""
    warmup = Warmup()
    try:
        return warmup.run(cfg)
    finally:
        warmup.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m qpkin.service.warm [CONFIG]``: warm once and print the report (exit 0)."""
    import json

    args = sys.argv[1:] if argv is None else argv
    cfg = load_session_config(path=args[0]) if args else None
    print(json.dumps(warm_tick_path(cfg).as_log()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
