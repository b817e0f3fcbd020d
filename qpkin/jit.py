"""The ``@kernel`` decorator: numba ``@njit(cache=True)``, imported and compiled lazily.

qpkin's compiled kernels live beside the formulas they compile (:mod:`qpkin.linalg`,
:mod:`qpkin.se3_kernels`, :mod:`qpkin.tasks.kernels`, :mod:`qpkin.limits.kernels`); this module
only turns them into numba dispatchers. Each kernel is written in the subset of Python that numba
compiles, so it also runs as plain Python (``QPKIN_NO_NUMBA=1``, or ``NUMBA_DISABLE_JIT=1``)
with the same results.

Compilation is lazy. ``import qpkin`` does not import numba or compile anything (constructing a
Controller does not either). The first call of any kernel imports numba (≈0.3–0.6 s) and turns
every registered kernel into a dispatcher (rebinding the name in every ``qpkin`` module that
holds it, so kernels calling kernels see dispatchers); each dispatcher then compiles, or loads
from numba's on-disk cache, on its own first call. Only the kernels a task stack uses are ever
compiled. :func:`qpkin.warmup.warmup` does it up front, off the control loop.

Where numba keeps the cache: ``$NUMBA_CACHE_DIR`` when set (it takes precedence), else
``__pycache__`` next to each module when writable, else a user-wide directory
(``~/.cache/numba``). With no writable location at all the kernels are compiled in memory in
every process.

Floating point: no fast-math, so every loop sums in its written order and no multiply-add is
fused.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

#: name → (plain function, the lazy first-call stand-in); names are ``module.function``.
_KERNELS: dict[str, tuple[Callable[..., Any], Callable[..., Any]]] = {}
#: name → what runs: the numba dispatcher, or the plain function without numba.
_DISPATCH: dict[str, Callable[..., Any]] = {}
_state: dict[str, Any] = {"jitted": False, "numba": False, "njit": None}
_lock = threading.RLock()


def _njit() -> Any:
    """numba's ``njit(cache=True)``, or ``njit(cache=False)`` when no cache is writable; None
    when numba is off (``QPKIN_NO_NUMBA=1``) or missing."""
    if os.environ.get("QPKIN_NO_NUMBA", "") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    njit = numba.njit(cache=True)

    def probe(x: float) -> float:
        return x

    try:
        njit(probe)
    except RuntimeError:  # no writable cache location: compile in memory, every process
        njit = numba.njit(cache=False)
    return njit


def _compile_one(key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    njit = _state["njit"]
    out = njit(fn) if njit is not None else fn
    _DISPATCH[key] = out
    return out


def _jit_all() -> None:
    """Replace every registered kernel by its dispatcher (module docstring)."""
    if _state["jitted"]:
        return
    with _lock:
        if _state["jitted"]:
            return
        _state["njit"] = _njit()
        _state["numba"] = _state["njit"] is not None
        stand_ins = {}
        for key, (fn, stand_in) in _KERNELS.items():
            stand_ins[id(stand_in)] = _compile_one(key, fn)
        # all at once, then flagged: a kernel compiled meanwhile must find dispatchers only
        for name, mod in list(sys.modules.items()):
            if name == "qpkin" or name.startswith("qpkin."):
                d = vars(mod)
                for attr, value in list(d.items()):
                    target = stand_ins.get(id(value))
                    if target is not None and callable(value):
                        d[attr] = target
        _state["jitted"] = True


def kernel(fn: F) -> F:
    """Register ``fn`` as a kernel; it is compiled on first use (module docstring)."""
    key = f"{fn.__module__}.{fn.__name__}"
    with _lock:
        if _state["jitted"]:  # a module imported after the first kernel call
            out = _compile_one(key, fn)
            _KERNELS[key] = (fn, out)
            return out  # type: ignore[return-value]

        def first_call(*args: Any) -> Any:
            _jit_all()
            return _DISPATCH[key](*args)

        first_call.__name__ = fn.__name__
        first_call.__qualname__ = fn.__qualname__
        first_call.__doc__ = fn.__doc__
        first_call.__module__ = fn.__module__
        _KERNELS[key] = (fn, first_call)
    return first_call  # type: ignore[return-value]


def plain(k: F) -> F:
    """The plain-Python function behind kernel ``k`` (never imports numba): for a path that must
    not load numba, e.g. the client's conversions. Only for kernels that call no other kernel."""
    py_func = getattr(k, "py_func", None)  # a numba dispatcher
    if py_func is not None:
        return py_func  # type: ignore[no-any-return]
    return _KERNELS[f"{k.__module__}.{k.__name__}"][0]  # type: ignore[return-value]


def compiled() -> bool:
    """True when the kernels run compiled by numba (after the first kernel call)."""
    _jit_all()
    return bool(_state["numba"])


def registered() -> tuple[str, ...]:
    """The names (``module.function``) of every kernel registered so far."""
    return tuple(_KERNELS)
