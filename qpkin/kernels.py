"""Compiled kernels of the control tick (numba ``@njit(cache=True)``), one per formula.

The tick's formulas live here, once, and both paths call them: the generic API
(:meth:`qpkin.tasks.Task.rows`, :func:`qpkin.hierarchy.top_level_qp`,
:func:`qpkin.hierarchy.unconstrained_if_feasible`, :func:`qpkin.limits.combine`, the limits'
``constraints``) and the controller's buffered tick (:meth:`qpkin.Controller.step`), which writes
the same kernels' output into arrays preallocated at bind time instead of building the value
types. Each kernel is written in the subset of Python that numba compiles, so it also runs as
plain Python (no numba installed, or ``NUMBA_DISABLE_JIT=1``) with the same results.

Compilation is lazy. ``import qpkin`` does not import numba or compile anything (constructing a
Controller does not either); the first call of any kernel imports numba (≈0.3–0.6 s) and turns
every kernel of this module into a dispatcher, and each dispatcher compiles, or loads from
numba's on-disk cache, on its own first call, i.e. during the first ``set_target``/``step``.
On the 2-core reference machine a cold cache costs ≈6–12 s of compilation (load-dependent),
spread over the first tick; a warm one ≈1 s (numba's import and one-time initialisation, then a
few ms per kernel). :func:`warmup` (``python -c "import qpkin.kernels as k; k.warmup()"``) does
it all up front: call it off the control loop (e.g. in a thread once a service answers its
health check), and at image build time so the cache ships warm.

Where numba keeps the cache: ``$NUMBA_CACHE_DIR`` when set (it takes precedence), else
``__pycache__`` next to this file when writable, else a user-wide directory
(``~/.cache/numba``). Set ``NUMBA_CACHE_DIR`` to a writable path in read-only installs (Docker
images, system site-packages) and warm it at build time; with no writable location at all the
kernels are compiled in memory in every process. ``QPKIN_NO_NUMBA=1`` runs the kernels as plain
Python (the same code, ≈20× slower), e.g. where numba is unavailable; ``NUMBA_DISABLE_JIT=1``
does the same through numba.

Floating point: no fast-math, so every loop sums in its written order and no multiply-add is
fused. Results agree with the numpy/LAPACK formulas they replace to round-off
(tests/test_kernels.py: rows, boxes, H, g ≤ 1e-13; θ̇ ≤ 1e-12 or, where the QP is worse
conditioned, within what one rounding of H moves its exact minimiser by); the SE(3) logarithm
is the closed form of :func:`qpkin.se3.log` (Shepperd quaternion, Taylor switch at θ² < 1/16),
re-expressed on scalars here because numba cannot compile ``se3``'s numpy-facing wrappers (nor
its 3-argument ``math.hypot``), and tested against it.

Conventions: twists (v, ω); Jacobians 6×n with rows (v, ω); poses 4×4 ``T_wf``; units m, rad, s.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

#: Taylor-series switch of the SE(3) coefficients (θ², rad²), as in qpkin.se3.
_TAYLOR_T = 0.0625

_KERNELS: dict[str, Callable[..., Any]] = {}
_state = {"jitted": False, "numba": False}
_lock = threading.Lock()


def _jit_all() -> None:
    """Replace every kernel of this module by its numba dispatcher (or the plain function)."""
    if _state["jitted"]:
        return
    with _lock:
        if not _state["jitted"]:
            _make_dispatchers()


def _make_dispatchers() -> None:
    use_numba = os.environ.get("QPKIN_NO_NUMBA", "") in ("", "0")
    njit: Any = None
    if use_numba:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            use_numba = False
        else:
            njit = numba.njit(cache=True)
            try:
                njit(_KERNELS["all_finite"])
            except RuntimeError:  # no writable cache location: compile in memory, every process
                njit = numba.njit(cache=False)
    # all at once: a kernel compiled by another thread meanwhile must find dispatchers only
    globals().update({name: njit(fn) if use_numba else fn for name, fn in _KERNELS.items()})
    _state["numba"] = use_numba
    _state["jitted"] = True


def kernel(fn: F) -> F:
    """Register ``fn`` as a kernel; it is compiled on first use (module docstring)."""
    name = fn.__name__
    _KERNELS[name] = fn

    def first_call(*args: Any) -> Any:
        _jit_all()
        return globals()[name](*args)

    first_call.__name__ = name
    first_call.__qualname__ = fn.__qualname__
    first_call.__doc__ = fn.__doc__
    return first_call  # type: ignore[return-value]


def compiled() -> bool:
    """True when the kernels run compiled by numba (after the first kernel call)."""
    _jit_all()
    return bool(_state["numba"])


# ============================================================================ linear algebra
@kernel
def cholesky(M: Any, L: Any) -> bool:
    """Lower Cholesky factor L of M (L Lᵀ = M, n×n, lower triangle written); False if M is not
    positive definite (a pivot ≤ 0 or NaN: the test of LAPACK ``dpotrf``)."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True


@kernel
def cholesky_solve(L: Any, rhs: Any, x: Any) -> None:
    """x = (L Lᵀ)⁻¹ rhs for the lower factor L of :func:`cholesky` (forward, then back substitution)."""
    n = L.shape[0]
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@kernel
def normal_equations(Aw: Any, bw: Any, damping: float, H: Any, g: Any) -> None:
    """H = Awᵀ Aw + λ I and g = −Awᵀ bw (the level-0 QP of weighted rows Aw θ̇ ≈ bw).

    Accumulated row by row (each H[i, j] still sums over the rows in order, so the result is the
    same as the column-wise sum), reading Aw contiguously and skipping exact zeros: a posture
    task's rows hold one non-zero each, so they cost O(n), not O(n³).
    """
    m, n = Aw.shape
    for i in range(n):
        g[i] = 0.0
        for j in range(i + 1):
            H[i, j] = 0.0
    for r in range(m):
        b = bw[r]
        for i in range(n):
            a = Aw[r, i]
            if a == 0.0:
                continue
            for j in range(i + 1):
                H[i, j] += a * Aw[r, j]
            g[i] -= a * b
    for i in range(n):
        for j in range(i):
            H[j, i] = H[i, j]
        H[i, i] += damping


@kernel
def null_space_terms(
    Aw: Any, bw: Any, Z: Any, x: Any, lb: Any, ub: Any, G: Any, h: Any, damping: float,
    H: Any, g: Any, Gz: Any, hz: Any,
) -> int:
    """A lower level's QP in z for θ̇ = θ̇* + Z z (qpkin.hierarchy); returns the rows written.

    H = (Aw Z)ᵀ(Aw Z) + λI,  g = Zᵀ(Awᵀ(Aw θ̇* − bw) + λ θ̇*), and the inequality rows
    Z_i z ≤ ub_i − θ̇*_i (finite ub), −Z_i z ≤ θ̇*_i − lb_i (finite lb), G Z z ≤ h − G θ̇*,
    each right-hand side clipped at 0 (θ̇* is feasible: only round-off is removed).
    """
    m, n = Aw.shape
    k = Z.shape[1]
    AZ = np.zeros((m, k))
    for r in range(m):
        for j in range(k):
            s = 0.0
            for i in range(n):
                s += Aw[r, i] * Z[i, j]
            AZ[r, j] = s
    for a in range(k):
        for b in range(a + 1):
            s = 0.0
            for r in range(m):
                s += AZ[r, a] * AZ[r, b]
            H[a, b] = s
            H[b, a] = s
        H[a, a] += damping
    w = damping * x
    for r in range(m):
        res = -bw[r]
        for i in range(n):
            res += Aw[r, i] * x[i]
        for i in range(n):
            w[i] += Aw[r, i] * res
    for j in range(k):
        s = 0.0
        for i in range(n):
            s += Z[i, j] * w[i]
        g[j] = s
    rows = 0
    for i in range(n):
        if math.isfinite(ub[i]):
            for j in range(k):
                Gz[rows, j] = Z[i, j]
            hz[rows] = max(ub[i] - x[i], 0.0)
            rows += 1
    for i in range(n):
        if math.isfinite(lb[i]):
            for j in range(k):
                Gz[rows, j] = -Z[i, j]
            hz[rows] = max(x[i] - lb[i], 0.0)
            rows += 1
    for c in range(G.shape[0]):
        gx = 0.0
        for i in range(n):
            gx += G[c, i] * x[i]
        for j in range(k):
            s = 0.0
            for i in range(n):
                s += G[c, i] * Z[i, j]
            Gz[rows, j] = s
        hz[rows] = max(h[c] - gx, 0.0)
        rows += 1
    return rows


@kernel
def feasible(x: Any, lb: Any, ub: Any, G: Any, h: Any) -> bool:
    """lb ≤ x ≤ ub and G x ≤ h, and x finite (G may have zero rows)."""
    n = x.shape[0]
    ss = 0.0
    for i in range(n):
        if x[i] < lb[i] or x[i] > ub[i]:
            return False
        ss += x[i] * x[i]
    for r in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[r, j] * x[j]
        if s > h[r]:
            return False
    return math.isfinite(ss)


@kernel
def unconstrained(H: Any, g: Any, lb: Any, ub: Any, G: Any, h: Any, L: Any, x: Any) -> bool:
    """x = −H⁻¹ g (Cholesky, scratch L) and whether it is feasible: then it is the QP optimum.

    False when H is not positive definite or x violates a bound, a row of G x ≤ h, or is not
    finite; x is then undefined.
    """
    if not cholesky(H, L):
        return False
    n = g.shape[0]
    for i in range(n):
        x[i] = -g[i]
    cholesky_solve(L, x, x)
    return feasible(x, lb, ub, G, h)


@kernel
def solve_top(
    Aw: Any, bw: Any, damping: float, lb: Any, ub: Any, G: Any, h: Any,
    H: Any, g: Any, L: Any, x: Any,
) -> bool:  # fmt: skip
    """:func:`normal_equations` into H, g, then :func:`unconstrained` into x (True: x is optimal)."""
    normal_equations(Aw, bw, damping, H, g)
    return unconstrained(H, g, lb, ub, G, h, L, x)


@kernel
def not_positive_definite_shifted(A: Any, s2: float) -> bool:
    """True when A Aᵀ − s² I (m ≤ n; else Aᵀ A − s² I) is not positive definite, i.e. when the
    smallest singular value of A is below s (the controller's near-singularity test)."""
    m, n = A.shape
    wide = m <= n
    k = m if wide else n
    M = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            if wide:
                for c in range(n):
                    s += A[i, c] * A[j, c]
            else:
                for r in range(m):
                    s += A[r, i] * A[r, j]
            M[i, j] = s
            M[j, i] = s
        M[i, i] -= s2
    L = np.empty((k, k))
    return not cholesky(M, L)


# ============================================================================ SE(3)
@kernel
def _coeff_d_taylor(t: float) -> float:
    """D = (1 − (θ/2) cot(θ/2))/θ² for t = θ² < 1/16 (as qpkin.se3)."""
    return (1.0 / 12.0) + t * (
        (1.0 / 720.0) + t * ((1.0 / 30240.0) + t * ((1.0 / 1209600.0) + t / 47900160.0))
    )


@kernel
def _log_rot(
    r00: float, r01: float, r02: float,
    r10: float, r11: float, r12: float,
    r20: float, r21: float, r22: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """(ωx, ωy, ωz, D) of log R, D = (1 − (θ/2) cot(θ/2))/θ²: Shepperd quaternion (qpkin.se3)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        qw, qx, qy, qz = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        qw, qx, qy, qz = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        qw, qx, qy, qz = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        qw, qx, qy, qz = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if qw < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    n = math.sqrt(qx * qx + qy * qy + qz * qz)  # sin(θ/2), up to the quaternion's norm
    if n == 0.0:
        return 0.0, 0.0, 0.0, 1.0 / 12.0
    half = math.atan2(n, qw)
    f = 2.0 * half / n
    t = 4.0 * half * half
    d = _coeff_d_taylor(t) if t < _TAYLOR_T else (1.0 - half * qw / n) / t
    return f * qx, f * qy, f * qz, d


@kernel
def _log_se3(
    r00: float, r01: float, r02: float,
    r10: float, r11: float, r12: float,
    r20: float, r21: float, r22: float,
    px: float, py: float, pz: float,
    out: Any,
) -> None:  # fmt: skip
    """out = log(T)^∨ = (J_l(ω)⁻¹ p, ω) for T = [R p; 0 1] (as qpkin.se3.log)."""
    wx, wy, wz, d = _log_rot(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    # v = p − ½ ω×p + D ω×(ω×p)
    cx = wy * pz - wz * py
    cy = wz * px - wx * pz
    cz = wx * py - wy * px
    out[0] = px - 0.5 * cx + d * (wy * cz - wz * cy)
    out[1] = py - 0.5 * cy + d * (wz * cx - wx * cz)
    out[2] = pz - 0.5 * cz + d * (wx * cy - wy * cx)
    out[3] = wx
    out[4] = wy
    out[5] = wz


@kernel
def se3_log(T: Any, out: Any) -> None:
    """out (6,) = log(T)^∨ = (v, ω) of a 4×4 rigid transform (m, rad)."""
    _log_se3(
        T[0, 0], T[0, 1], T[0, 2], T[1, 0], T[1, 1], T[1, 2], T[2, 0], T[2, 1], T[2, 2],
        T[0, 3], T[1, 3], T[2, 3], out,
    )  # fmt: skip


@kernel
def spatial_twist(Td: Any, V: Any, body: bool, out: Any) -> None:
    """out = V_d^s, the desired frame's spatial twist (Ṫ_d T_d⁻¹), from its twist V.

    body: V is the body twist V_d and V_d^s = Ad_{T_d} V_d = (R v + p × (R ω), R ω);
    world-aligned: V = (ṗ_d, ω_d) and V_d^s = (ṗ_d − ω_d × p_d, ω_d).
    """
    px, py, pz = Td[0, 3], Td[1, 3], Td[2, 3]
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    if body:
        ax = Td[0, 0] * wx + Td[0, 1] * wy + Td[0, 2] * wz
        ay = Td[1, 0] * wx + Td[1, 1] * wy + Td[1, 2] * wz
        az = Td[2, 0] * wx + Td[2, 1] * wy + Td[2, 2] * wz
        out[0] = Td[0, 0] * vx + Td[0, 1] * vy + Td[0, 2] * vz + py * az - pz * ay
        out[1] = Td[1, 0] * vx + Td[1, 1] * vy + Td[1, 2] * vz + pz * ax - px * az
        out[2] = Td[2, 0] * vx + Td[2, 1] * vy + Td[2, 2] * vz + px * ay - py * ax
        out[3] = ax
        out[4] = ay
        out[5] = az
    else:
        out[0] = vx - (wy * pz - wz * py)
        out[1] = vy - (wz * px - wx * pz)
        out[2] = vz - (wx * py - wy * px)
        out[3] = wx
        out[4] = wy
        out[5] = wz


# ============================================================================ tasks
@kernel
def task_law(
    e: Any, J: Any, ff: Any, gain: Any, weight: Any, idx: Any,
    A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """The task law on the axes ``idx``: b = ẋ_ff + K e, A = J, and the weighted rows w A, w b.

    Row k of the outputs is axis i = idx[k]: b_k = ff_i + K_i e_i, A_k = J_i, (Aw_k, bw_k) =
    w_i (A_k, b_k). The cost of the rows is ½ Σ_k (Aw_k θ̇ − bw_k)².
    """
    n = J.shape[1]
    for k in range(idx.shape[0]):
        i = idx[k]
        w = weight[i]
        bk = ff[i] + gain[i] * e[i]
        b[k] = bk
        bw[k] = w * bk
        for j in range(n):
            a = J[i, j]
            A[k, j] = a
            Aw[k, j] = w * a
    return


@kernel
def frame_error_jacobian_ff(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any,
    Td: Any, V: Any, twist_body: bool, error_body: bool,
    e: Any, J: Any, ff: Any,
) -> None:  # fmt: skip
    """The frame task's (e, J, ẋ_ff) at the current kinematics (qpkin.tasks.frame).

    T = [R p] is frame ``f`` (row f of MuJoCo's ``xpos`` (·, 3) and ``xmat`` (·, 9)); ``jac`` is
    its world-aligned Jacobian on the model's dofs, of which the columns ``dofs`` are taken.
    With e_b = log(T⁻¹ T_d)^∨ and V_d^s = :func:`spatial_twist` (ẋ_ff = 0 when V = 0):

        body:   e = e_b,            J = [Rᵀ J_p; Rᵀ J_ω],        ẋ_ff = Ad_{T⁻¹} V_d^s
        space:  e = Ad_T e_b,       J = [J_p + [p]× J_ω; J_ω],   ẋ_ff = V_d^s
    """
    r00, r01, r02 = xmat[f, 0], xmat[f, 1], xmat[f, 2]
    r10, r11, r12 = xmat[f, 3], xmat[f, 4], xmat[f, 5]
    r20, r21, r22 = xmat[f, 6], xmat[f, 7], xmat[f, 8]
    px, py, pz = xpos[f, 0], xpos[f, 1], xpos[f, 2]
    # T_bd = T⁻¹ T_d = [Rᵀ R_d, Rᵀ (p_d − p)]
    d00, d01, d02 = Td[0, 0], Td[0, 1], Td[0, 2]
    d10, d11, d12 = Td[1, 0], Td[1, 1], Td[1, 2]
    d20, d21, d22 = Td[2, 0], Td[2, 1], Td[2, 2]
    ex, ey, ez = Td[0, 3] - px, Td[1, 3] - py, Td[2, 3] - pz
    eb = np.empty(6)
    _log_se3(
        r00 * d00 + r10 * d10 + r20 * d20, r00 * d01 + r10 * d11 + r20 * d21,
        r00 * d02 + r10 * d12 + r20 * d22,
        r01 * d00 + r11 * d10 + r21 * d20, r01 * d01 + r11 * d11 + r21 * d21,
        r01 * d02 + r11 * d12 + r21 * d22,
        r02 * d00 + r12 * d10 + r22 * d20, r02 * d01 + r12 * d11 + r22 * d21,
        r02 * d02 + r12 * d12 + r22 * d22,
        r00 * ex + r10 * ey + r20 * ez, r01 * ex + r11 * ey + r21 * ez,
        r02 * ex + r12 * ey + r22 * ez,
        eb,
    )  # fmt: skip
    moving = False
    for i in range(6):
        if V[i] != 0.0:
            moving = True
    vs = np.zeros(6)
    if moving:
        spatial_twist(Td, V, twist_body, vs)
    n = dofs.shape[0]
    if error_body:
        for i in range(6):
            e[i] = eb[i]
        # Ad_{T⁻¹} V_s = (Rᵀ v_s − Rᵀ p × Rᵀ ω_s, Rᵀ ω_s) = (Rᵀ (v_s − p × ω_s), Rᵀ ω_s)
        vx = vs[0] - (py * vs[5] - pz * vs[4])
        vy = vs[1] - (pz * vs[3] - px * vs[5])
        vz = vs[2] - (px * vs[4] - py * vs[3])
        ff[0] = r00 * vx + r10 * vy + r20 * vz
        ff[1] = r01 * vx + r11 * vy + r21 * vz
        ff[2] = r02 * vx + r12 * vy + r22 * vz
        ff[3] = r00 * vs[3] + r10 * vs[4] + r20 * vs[5]
        ff[4] = r01 * vs[3] + r11 * vs[4] + r21 * vs[5]
        ff[5] = r02 * vs[3] + r12 * vs[4] + r22 * vs[5]
        for k in range(n):
            c = dofs[k]
            a0, a1, a2 = jac[0, c], jac[1, c], jac[2, c]
            b0, b1, b2 = jac[3, c], jac[4, c], jac[5, c]
            J[0, k] = r00 * a0 + r10 * a1 + r20 * a2
            J[1, k] = r01 * a0 + r11 * a1 + r21 * a2
            J[2, k] = r02 * a0 + r12 * a1 + r22 * a2
            J[3, k] = r00 * b0 + r10 * b1 + r20 * b2
            J[4, k] = r01 * b0 + r11 * b1 + r21 * b2
            J[5, k] = r02 * b0 + r12 * b1 + r22 * b2
    else:
        # Ad_T e_b = (R v + p × (R ω), R ω)
        ax = r00 * eb[3] + r01 * eb[4] + r02 * eb[5]
        ay = r10 * eb[3] + r11 * eb[4] + r12 * eb[5]
        az = r20 * eb[3] + r21 * eb[4] + r22 * eb[5]
        e[0] = r00 * eb[0] + r01 * eb[1] + r02 * eb[2] + py * az - pz * ay
        e[1] = r10 * eb[0] + r11 * eb[1] + r12 * eb[2] + pz * ax - px * az
        e[2] = r20 * eb[0] + r21 * eb[1] + r22 * eb[2] + px * ay - py * ax
        e[3] = ax
        e[4] = ay
        e[5] = az
        for i in range(6):
            ff[i] = vs[i]
        for k in range(n):
            c = dofs[k]
            b0, b1, b2 = jac[3, c], jac[4, c], jac[5, c]
            # J_p + [p]× J_ω
            J[0, k] = jac[0, c] + (py * b2 - pz * b1)
            J[1, k] = jac[1, c] + (pz * b0 - px * b2)
            J[2, k] = jac[2, c] + (px * b1 - py * b0)
            J[3, k] = b0
            J[4, k] = b1
            J[5, k] = b2


@kernel
def frame_task_rows(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any,
    Td: Any, V: Any, twist_body: bool, error_body: bool,
    gain: Any, weight: Any, idx: Any,
    e: Any, A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """:func:`frame_error_jacobian_ff` then :func:`task_law`: the frame task's rows in one call."""
    J = np.empty((6, dofs.shape[0]))
    ff = np.empty(6)
    frame_error_jacobian_ff(xpos, xmat, f, jac, dofs, Td, V, twist_body, error_body, e, J, ff)
    task_law(e, J, ff, gain, weight, idx, A, b, Aw, bw)


@kernel
def joint_error(target: Any, q: Any, joints: Any, e: Any) -> None:
    """e_k = θ_d,k − θ_joints[k] (rad): the error of a joint-space task."""
    for k in range(joints.shape[0]):
        e[k] = target[k] - q[joints[k]]


@kernel
def joint_task_rows(
    target: Any, q: Any, joints: Any, S: Any, ff: Any, gain: Any, weight: Any, idx: Any,
    e: Any, A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """:func:`joint_error` then :func:`task_law` with J = S (rows of I): a posture task's rows."""
    joint_error(target, q, joints, e)
    task_law(e, S, ff, gain, weight, idx, A, b, Aw, bw)


# ============================================================================ limits
@kernel
def braking(distance: float, a_max: float, dt: float) -> float:
    """−θ̈ Δt + √((θ̈ Δt)² + 2 θ̈ max(d, 0)): the largest θ̇ ≥ 0 (rad/s) from which the joint
    can still stop within the distance d (rad) at deceleration θ̈ (rad/s²) after a tick Δt (s)."""
    adt = a_max * dt
    return -adt + math.sqrt(adt * adt + 2.0 * a_max * max(distance, 0.0))


@kernel
def braking_speed(distance: Any, a_max: Any, dt: float, out: Any) -> None:
    """out_i = :func:`braking` (d_i, θ̈_i, Δt) for 1-D arrays."""
    for i in range(distance.shape[0]):
        out[i] = braking(distance[i], a_max[i], dt)


@kernel
def position_boxes(
    q_base: Any, hi_lo: Any, brake: Any, dt: float, gain: float, margin: float, out: Any
) -> None:
    """The joint position limit's two boxes on θ̇ (qpkin.limits.position).

    With d = (θ_max − θ, θ − θ_min) (``hi_lo`` = (θ_max, −θ_min)): hard = d/Δt, capped by the
    braking speed when ``brake`` (= (θ̈_max, θ̈_max)) is not empty; damper = γ (d − m)/Δt.
    out[0] = (lb, ub) of the hard box, out[1] of the damper, each with ub ≥ lb.
    """
    n = q_base.shape[0]
    brakes = brake.shape[0] > 0
    k = gain / dt
    for i in range(n):
        d_hi = hi_lo[i] - q_base[i]
        d_lo = hi_lo[n + i] + q_base[i]
        h_hi = d_hi / dt
        h_lo = d_lo / dt
        if brakes:
            h_hi = min(h_hi, braking(d_hi, brake[i], dt))
            h_lo = min(h_lo, braking(d_lo, brake[n + i], dt))
        lb = -h_lo
        out[0, 0, i] = lb
        out[0, 1, i] = max(h_hi, lb)
        lb = -(k * (d_lo - margin))
        out[1, 0, i] = lb
        out[1, 1, i] = max(k * (d_hi - margin), lb)


@kernel
def velocity_box(v_max: Any, out: Any) -> None:
    """out[0] = (lb, ub) = (−θ̇_max, θ̇_max) (rad/s); out is (k, 2, n)."""
    for i in range(v_max.shape[0]):
        out[0, 0, i] = -v_max[i]
        out[0, 1, i] = v_max[i]


@kernel
def acceleration_box(qdot_prev: Any, a_max: Any, dt: float, out: Any) -> None:
    """out[0] = (lb, ub) = (θ̇_prev − θ̈_max Δt, θ̇_prev + θ̈_max Δt) (rad/s); out is (k, 2, n)."""
    for i in range(qdot_prev.shape[0]):
        s = a_max[i] * dt
        out[0, 0, i] = qdot_prev[i] - s
        out[0, 1, i] = qdot_prev[i] + s


@kernel
def combine_boxes(boxes: Any, order: Any, lb: Any, ub: Any) -> None:
    """Intersect the boxes (k, 2, n) in the given rank order; a later box that contradicts the
    earlier ones is clipped into them, so the earlier (higher-ranked) box wins."""
    n = lb.shape[0]
    first = order[0]
    for i in range(n):
        lo = boxes[first, 0, i]
        hi = boxes[first, 1, i]
        for r in range(1, order.shape[0]):
            b = order[r]
            new_lo = min(max(boxes[b, 0, i], lo), hi)
            hi = min(max(boxes[b, 1, i], lo), hi)
            lo = new_lo
        lb[i] = lo
        ub[i] = hi


@kernel
def box_provenance(boxes: Any, order: Any, lb_src: Any, ub_src: Any, relaxed: Any) -> None:
    """Which box set each side of the combined box, and which boxes were relaxed.

    Replays :func:`combine_boxes` from the unbounded box: lb_src[i] (ub_src[i]) is the index of
    the last box in ``order`` that raised joint i's lower (lowered its upper) bound, −1 if none;
    relaxed[j] is True when box j contradicted the boxes ranked above it (some lb_j > ub or
    ub_j < lb), so that it was clipped into them.
    """
    n = lb_src.shape[0]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for i in range(n):
        lb_src[i] = -1
        ub_src[i] = -1
    for r in range(order.shape[0]):
        b = order[r]
        relaxed[b] = False
        for i in range(n):
            bl, bu = boxes[b, 0, i], boxes[b, 1, i]
            if bl > hi[i] or bu < lo[i]:
                relaxed[b] = True
            new_lo = min(max(bl, lo[i]), hi[i])
            new_hi = min(max(bu, lo[i]), hi[i])
            if new_lo > lo[i]:
                lb_src[i] = b
            if new_hi < hi[i]:
                ub_src[i] = b
            lo[i] = new_lo
            hi[i] = new_hi


@kernel
def primal_residual(x: Any, lb: Any, ub: Any, G: Any, h: Any, C: Any, d: Any) -> float:
    """Largest violation of lb ≤ x ≤ ub, G x ≤ h, C x = d at x (0 if feasible; inf if x is not
    finite). G/h and C/d may have zero rows."""
    n = x.shape[0]
    ss = 0.0
    for i in range(n):
        ss += x[i] * x[i]
    if not math.isfinite(ss):
        return math.inf
    r = 0.0
    for i in range(n):
        r = max(r, lb[i] - x[i], x[i] - ub[i])
    for k in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[k, j] * x[j]
        r = max(r, s - h[k])
    for k in range(d.shape[0]):
        s = 0.0
        for j in range(n):
            s += C[k, j] * x[j]
        r = max(r, abs(s - d[k]))
    return r


# ============================================================================ the command
@kernel
def finish(
    x: Any, lb: Any, ub: Any, q_base: Any, dt: float, q_min: Any, q_max: Any, tol: float,
    qdot: Any, q_next: Any,
) -> bool:  # fmt: skip
    """qdot = clip(x, lb, ub), q_next = clip(q_base + qdot Δt, θ_min, θ_max); True when some
    bound of the box holds within ``tol`` (is active)."""
    active = False
    for i in range(x.shape[0]):
        v = min(max(x[i], lb[i]), ub[i])
        qdot[i] = v
        q_next[i] = min(max(q_base[i] + v * dt, q_min[i]), q_max[i])
        if v - lb[i] <= tol or ub[i] - v <= tol:
            active = True
    return active


@kernel
def all_finite(a: Any) -> bool:
    """True when every entry of the 1-D array a is finite."""
    for i in range(a.shape[0]):  # noqa: SIM110 - a loop numba compiles, no generator
        if not math.isfinite(a[i]):
            return False
    return True


@kernel
def pose_defect(T: Any, n_rows: int, tol: float) -> int:
    """Check a 4×4 pose (n_rows = 4) or a 3×3 rotation (n_rows = 3) read as rows of T.

    Returns 0 if valid, 1 if an entry is not finite, 2 if the rotation is not orthonormal with
    det +1 (‖RᵀR − I‖_max or |det R − 1| above ``tol``), 3 if a pose's last row is not (0, 0, 0, 1).
    """
    for i in range(n_rows):
        for j in range(n_rows):
            if not math.isfinite(T[i, j]):
                return 1
    a, b, c = T[0, 0], T[0, 1], T[0, 2]
    d, e, f = T[1, 0], T[1, 1], T[1, 2]
    g, h, i = T[2, 0], T[2, 1], T[2, 2]
    off = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
        abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) - 1.0),
    )
    if off > tol:
        return 2
    if n_rows == 4 and not (T[3, 0] == 0.0 and T[3, 1] == 0.0 and T[3, 2] == 0.0 and T[3, 3] == 1.0):
        return 3
    return 0


def warmup() -> float:
    """Compile (or load from the cache) every kernel for the tick's argument types; seconds taken.

    Call it off the control loop (e.g. in a background thread after a service has started) so
    that the first tick does not pay for compilation.
    """
    import time

    t0 = time.perf_counter()
    _jit_all()
    import qpkin

    robot = qpkin.Robot.builtin("panda")
    for error in ("body", "space"):
        ctrl = qpkin.Controller(
            robot,
            tasks=[
                qpkin.tasks.FrameTask("tcp", frame="tcp", gain=1.0, error=error),
                qpkin.tasks.PostureTask("posture", weight=1e-2),
            ],
            limits=[
                qpkin.limits.JointPositionLimit(),
                qpkin.limits.JointVelocityLimit(),
                qpkin.limits.JointAccelerationLimit(20.0),
            ],
        )
        T = robot.fk(robot.q_home, "tcp")
        ctrl.set_target("tcp", pose=T, twist=np.ones(6) * 1e-3)
        ctrl.step(robot.q_home)
        ctrl.set_target("tcp", pose=T, twist=np.zeros(6), twist_frame="body")
        ctrl.step(robot.q_home)
    out = np.empty(6)
    se3_log(np.eye(4), out)
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - `python -m qpkin.kernels` warms the cache
    import qpkin.kernels as _package_module  # the module the tick uses, not this __main__ copy

    print(f"qpkin kernels ready in {_package_module.warmup():.2f} s "
          f"(compiled: {_package_module.compiled()})")
