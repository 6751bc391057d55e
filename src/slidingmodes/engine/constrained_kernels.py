"""Compiled kernels of the five-bar's constrained dynamics (:mod:`.constrained`).

What :meth:`slidingmodes.sim.constrained_world.ConstrainedWorld._evaluate` and ``integrate`` do
after Pinocchio (``crba`` and ``rnea(q, v, 0)``, or ``computeAllTerms``: the frame table says
which joint accelerations it reads) -- the two tips' and the handle's placement,
LOCAL_WORLD_ALIGNED Jacobian and classical acceleration at q'' = 0 (the engine's own frame block,
:func:`~.kinematics.eval_frames`, called by address on a frame table of :mod:`.layout`, reading
Pinocchio's Data in place), the friction, the handle force's J_P^T F (given, or the operator's
impedance), the multipliers of eq. (15) with the Baumgarte terms, q'' of eq. (16) and the RK4
stage bookkeeping. The arithmetic is the reference's, term for term (``np.linalg.inv`` of the
symmetrized M, the 2 x 2 inverse in closed form with the same singularity test); only the order of
the sums in the small products differs.

Two flat arrays carry everything else (few arguments: numba's dispatch costs per argument):

* ``pw`` (parameters, :func:`pw_offsets`): viscous friction (nv), Coulomb friction (nv),
  :data:`P_CVEL` (the tanh velocity), :data:`P_WB` (Baumgarte rate), :data:`P_CLOSED` (1: the
  loop closed), :data:`P_HROW` (the handle's frame row), the operator's parameters (two axes of
  ``OPERATOR_PARAMS``), the generalized force tau (nv);
* ``ws`` (state and outputs, :func:`ws_offsets`): y (2 nv), the stage point yt (2 nv), k_1..k_4
  (4 x 2 nv), q'' (nv), lambda (2), the handle velocity (2), the handle force F (2); then
  :func:`dynamics`' work arrays (:func:`scratch_size`: no allocation per evaluation).

:func:`stage_at` is :func:`stage` with these arrays (and Pinocchio's M and b + g) given by
address in an int64 table (``T_*``, :func:`~.memory.f64_at`): numba's dispatch unboxes every
array argument at every call (~45 ns each), an integer costs a few.

The frame table's rows (:mod:`.layout` ``FR_*``): 0 tip a, 1 tip b, then the handle's.

Sizes passed to a jitted callee are run-time integers (``two = np.int64(2)``,
``np.int64(T_SIZE)``): numba types a literal argument as ``Literal[int](...)`` and compiles the
callee once more for each literal (:func:`~.memory.f64_at_c` five times, :func:`~.memory.i64_at`
three in bilateral-xy's kernels, docs/performance.md); the values are the same, so is the
arithmetic. The small callees with one compiled caller (or a one-line body) are inlined by numba
(``inline="always"``: :func:`frame_out`, :func:`_cholesky`, :func:`rk4_stage`, :func:`stage`),
not compiled and optimized as libraries of their own.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..environment.operator import OPERATOR_PARAMS, operator_force
from ..plants.five_bar import SINGULAR_RCOND
from .jit_options import CALLEE
from .layout import FR_OUT, FR_W, H_NV, H_O_FRAMES
from .memory import F1, FF, I1, call_part, f64_at, f64_at_c, f64_at_f, i64_at

#: the argument types of this module's kernels called from Python, as their callers pass them
#: (:mod:`.constrained`: new C-contiguous arrays, Pinocchio's column-major M; the stage takes its
#: arrays by address, from a table): what the first run's helper compiles
#: (:mod:`.precompile`; tests/test_precompile_worlds.py checks that a run compiles no other)
SIGNATURES: dict[str, tuple[str, ...]] = {
    "frames": ("int64", I1, F1, F1),
    "dynamics": ("float64", "int64", FF, F1, I1, F1, F1, "int64", F1),
    "stage_at": ("int64", "float64", "float64", "int64"),
    "handle_state": ("float64", "int64", I1, F1, F1, "int64", F1),
}

#: the handle force: none, given (F read), the operator's (F written from ``hp``)
HF_NONE = 0
HF_GIVEN = 1
HF_OPERATOR = 2
#: ``par`` slots after the 2 nv friction coefficients
P_CVEL = 0
P_WB = 1
P_CLOSED = 2
P_HROW = 3  # the handle's frame row
P_SIZE = 4
#: frame rows of the two tips (the handle's: par[2 nv + P_HROW])
FA = 0
FB = 1
#: :func:`stage_at`'s table (int64): the addresses (and sizes) of :func:`stage`'s arrays and its
#: scalar arguments, bound once (:class:`~.constrained.CompiledConstrainedDynamics`)
T_M = 0  # M (nv x nv, column-major: Pinocchio's Data.M)
T_NLE = 1  # nle (nv)
T_NV = 2
T_FADDR = 3  # the frame block's address
T_IW = 4
T_NIW = 5
T_FW = 6
T_NFW = 7
T_PW = 8
T_NPW = 9
T_MODE = 10  # the handle force's mode (HF_*)
T_WS = 11
T_NWS = 12
T_SIZE = 13


@njit(cache=True, error_model="numpy", inline="always")
def frame_out(iwf, row):  # pragma: no cover - compiled
    """fw offset of frame ``row``'s outputs: p (3), R (9), J6 (6 x nv, row-major), a6 (6)."""
    return iwf[iwf[H_O_FRAMES] + row * FR_W + FR_OUT]


@njit(cache=True, error_model="numpy")
def frames(faddr, iwf, fwf, y):  # pragma: no cover - compiled
    """The frame block on the Data Pinocchio just filled at y = [q, v] (:mod:`.constrained`)."""
    nv = y.size // 2
    return call_part(faddr, iwf, fwf, y[:nv], y[nv:], y[nv:], 0.0, nv, nv, nv, nv)


@njit(cache=True, error_model="numpy")
def pw_offsets(nv):  # pragma: no cover - compiled
    """Offsets in ``pw``: (scalars, operator parameters, tau, size)."""
    o_s = 2 * nv
    o_hp = o_s + P_SIZE
    o_tau = o_hp + 2 * OPERATOR_PARAMS
    return o_s, o_hp, o_tau, o_tau + nv


@njit(cache=True, error_model="numpy")
def ws_offsets(nv):  # pragma: no cover - compiled
    """Offsets in ``ws``: (y, yt, ks, qdd, lambda, handle velocity, F, size)."""
    o_y = 0
    o_yt = 2 * nv
    o_ks = 4 * nv
    o_qdd = o_ks + 8 * nv
    o_lam = o_qdd + nv
    o_pd = o_lam + 2
    o_f = o_pd + 2
    return o_y, o_yt, o_ks, o_qdd, o_lam, o_pd, o_f, o_f + 2


@njit(cache=True, error_model="numpy")
def scratch_size(nv):  # pragma: no cover - compiled
    """The float64 :func:`dynamics` works in after ``ws``'s :func:`ws_offsets` size (its
    Cholesky factor, vectors and 2 x 2 blocks: no allocation per evaluation)."""
    return nv * nv + 7 * nv + 14


@njit(cache=True, error_model="numpy", inline="always")
def _cholesky(M, nv, C):  # pragma: no cover - compiled
    """Lower Cholesky factor of the symmetric M (upper triangle read) into C; False: not SPD."""
    for j in range(nv):
        s = M[j, j]
        for k in range(j):
            s -= C[j, k] * C[j, k]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        C[j, j] = d
        for i in range(j + 1, nv):
            a = M[j, i]  # = M[i, j]: Pinocchio fills the upper triangle
            for k in range(j):
                a -= C[i, k] * C[j, k]
            C[i, j] = a / d
    return True


@njit(cache=True, error_model="numpy", **CALLEE)
def _solve(C, nv, b, x):  # pragma: no cover - compiled
    """x = M^-1 b with M = C C^T."""
    for i in range(nv):
        s = b[i]
        for k in range(i):
            s -= C[i, k] * x[k]
        x[i] = s / C[i, i]
    for i in range(nv - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, nv):
            s -= C[k, i] * x[k]
        x[i] = s / C[i, i]


@njit(cache=True, error_model="numpy")
def dynamics(t, o_y, Mu, nle, iwf, fwf, pw, hmode, ws):  # pragma: no cover - compiled
    """q'' and lambda at the state ws[o_y:o_y + 2 nv] from M (its upper triangle, Pinocchio's
    crba), nle = b + g and the frames (eqs. (15)-(16) with the Baumgarte terms); the handle
    velocity and, with ``hmode`` HF_OPERATOR, the operator's force into ``ws``. False when q'' is
    not finite (M not positive definite included)."""
    nv = nle.size
    o_s, o_hp, o_tau, _ = pw_offsets(nv)
    _, _, _, o_qdd, o_lam, o_pd, o_f, _ = ws_offsets(nv)
    oa = frame_out(iwf, FA)
    ob = frame_out(iwf, FB)
    oh = frame_out(iwf, int(pw[o_s + P_HROW]))
    # the work arrays: views of ws after its layout (scratch_size), not allocated per call
    n_ws = ws_offsets(nv)[7]
    if ws.size < n_ws + scratch_size(nv):
        raise ValueError("ws holds no room for dynamics' work arrays (scratch_size)")
    wk = np.int64(ws.ctypes.data) + 8 * n_ws
    C = f64_at_c(wk, nv, nv)
    f = f64_at(wk + 8 * nv * nv, nv)
    x = f64_at(wk + 8 * (nv * nv + nv), nv)
    wk += 8 * (nv * nv + 2 * nv)
    if not _cholesky(Mu, nv, C):
        for i in range(nv):
            ws[o_qdd + i] = math.nan
        return False
    cvel = pw[o_s + P_CVEL]
    for i in range(nv):
        vi = ws[o_y + nv + i]
        f[i] = pw[o_tau + i] - nle[i] - (pw[i] * vi + pw[nv + i] * math.tanh(vi / cvel))
    jh = oh + 12
    for r in range(2):
        s = 0.0
        for i in range(nv):
            s += fwf[jh + r * nv + i] * ws[o_y + nv + i]
        ws[o_pd + r] = s
    if hmode == HF_OPERATOR:
        for r in range(2):
            ws[o_f + r] = operator_force(t, fwf[oh + r], ws[o_pd + r], pw, o_hp + r * OPERATOR_PARAMS)
    if hmode != HF_NONE:
        for i in range(nv):
            f[i] = f[i] + (fwf[jh + i] * ws[o_f] + fwf[jh + nv + i] * ws[o_f + 1])
    _solve(C, nv, f, x)  # M^-1 f
    if pw[o_s + P_CLOSED] != 0.0:
        two = np.int64(2)  # a run-time size: one f64_at / f64_at_c for every size (module docstring)
        ja = oa + 12
        jb = ob + 12
        J = f64_at_c(wk, two, nv)
        MiJt = f64_at_c(wk + 16 * nv, nv, two)
        col = f64_at(wk + 32 * nv, nv)
        wk += 40 * nv
        for r in range(2):
            for i in range(nv):
                J[r, i] = fwf[ja + r * nv + i] - fwf[jb + r * nv + i]
                col[i] = J[r, i]
            _solve(C, nv, col, f)  # f reused: M^-1 J_r^T
            for i in range(nv):
                MiJt[i, r] = f[i]
        A = f64_at_c(wk, two, two)
        Jv = f64_at(wk + 32, two)
        JMf = f64_at(wk + 48, two)
        A[:] = 0.0
        Jv[:] = 0.0
        JMf[:] = 0.0
        for r in range(2):
            for i in range(nv):
                A[r, 0] += J[r, i] * MiJt[i, 0]
                A[r, 1] += J[r, i] * MiJt[i, 1]
                Jv[r] += J[r, i] * ws[o_y + nv + i]
                JMf[r] += J[r, i] * x[i]
        a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        det = a * d - b * c
        L = f64_at_c(wk + 64, two, two)
        if not (abs(det) > SINGULAR_RCOND * (a + d) ** 2) or not math.isfinite(det):
            L[:] = math.nan
        else:
            L[0, 0] = d / det
            L[0, 1] = -b / det
            L[1, 0] = -c / det
            L[1, 1] = a / det
        w = pw[o_s + P_WB]
        aa = ja + 6 * nv  # the classical accelerations' linear part
        ab = jb + 6 * nv
        rhs = f64_at(wk + 96, two)
        for r in range(2):
            gamma = ((fwf[aa + r] - fwf[ab + r]) + 2.0 * w * Jv[r]
                     + w * w * (fwf[oa + r] - fwf[ob + r]))
            rhs[r] = JMf[r] + gamma
        for r in range(2):
            ws[o_lam + r] = -(L[r, 0] * rhs[0] + L[r, 1] * rhs[1])
        for i in range(nv):  # q'' = M^-1 (f + J^T lambda)
            x[i] = x[i] + (MiJt[i, 0] * ws[o_lam] + MiJt[i, 1] * ws[o_lam + 1])
    else:
        ws[o_lam] = 0.0
        ws[o_lam + 1] = 0.0
    ok = True
    for i in range(nv):
        ws[o_qdd + i] = x[i]
        if not math.isfinite(x[i]):
            ok = False
    return ok


@njit(cache=True, error_model="numpy", inline="always")
def rk4_stage(s, h, ws, nv):  # pragma: no cover - compiled
    """Stage ``s`` (0..3) of the reference's RK4 step from y given q'' at yt: k_s = [v(yt),
    q''], then the next stage's point into yt, or (s = 3) the step's result into y and yt. Same
    element-wise arithmetic as ``ConstrainedWorld.integrate``."""
    o_y, o_yt, o_ks, o_qdd, _, _, _, _ = ws_offsets(nv)
    n = 2 * nv
    k = o_ks + s * n
    for i in range(nv):
        ws[k + i] = ws[o_yt + nv + i]
        ws[k + nv + i] = ws[o_qdd + i]
    if s == 0 or s == 1:
        for i in range(n):
            ws[o_yt + i] = ws[o_y + i] + 0.5 * h * ws[k + i]
    elif s == 2:
        for i in range(n):
            ws[o_yt + i] = ws[o_y + i] + h * ws[k + i]
    else:
        c = h / 6.0
        for i in range(n):
            ws[o_y + i] = ws[o_y + i] + c * (ws[o_ks + i] + 2.0 * ws[o_ks + n + i]
                                             + 2.0 * ws[o_ks + 2 * n + i] + ws[o_ks + 3 * n + i])
            ws[o_yt + i] = ws[o_y + i]


@njit(cache=True, error_model="numpy", inline="always")
def stage(s, t, h, Mu, nle, faddr, iwf, fwf, pw, hmode, ws):  # pragma: no cover - compiled
    """One evaluation of an RK4 step at yt (Pinocchio's Data at yt: its calls just ran
    there) and its stage ``s``; with ``hmode`` HF_GIVEN the frames and F are already there.
    False: q'' is not finite (nothing advanced). Inlined into :func:`stage_at`, its one
    compiled caller (a library of its own, with :func:`dynamics` linked in, was optimized and
    turned into machine code once alone and again in stage_at's: 6 119 LLVM IR instructions);
    called from Python it compiles alone."""
    nv = nle.size
    o_yt = 2 * nv
    if hmode != HF_GIVEN:
        call_part(faddr, iwf, fwf, ws[o_yt:o_yt + nv], ws[o_yt + nv:o_yt + 2 * nv],
                  ws[o_yt + nv:o_yt + 2 * nv], 0.0, nv, nv, nv, nv)
    if not dynamics(t, o_yt, Mu, nle, iwf, fwf, pw, hmode, ws):
        return False
    rk4_stage(s, h, ws, nv)
    return True


@njit(cache=True, error_model="numpy")
def stage_at(s, t, h, tab):  # pragma: no cover - compiled
    """:func:`stage` with its arrays and scalars read from the int64 table at the address
    ``tab`` (``T_*``): four scalar arguments to dispatch instead of eleven."""
    tb = i64_at(tab, np.int64(T_SIZE))
    nv = tb[T_NV]
    return stage(s, t, h, f64_at_f(tb[T_M], nv, nv), f64_at(tb[T_NLE], nv), tb[T_FADDR],
                 i64_at(tb[T_IW], tb[T_NIW]), f64_at(tb[T_FW], tb[T_NFW]),
                 f64_at(tb[T_PW], tb[T_NPW]), tb[T_MODE], f64_at(tb[T_WS], tb[T_NWS]))


@njit(cache=True, error_model="numpy")
def handle_state(t, faddr, iwf, fwf, pw, hmode, ws):  # pragma: no cover - compiled
    """The handle at yt (Pinocchio's Data there): its velocity J_P v and, with ``hmode``
    HF_OPERATOR, the operator's force into ``ws``; returns the frame outputs' fw offset (p)."""
    nv = iwf[H_NV]
    o_s, o_hp, _, _ = pw_offsets(nv)
    _, o_yt, _, _, _, o_pd, o_f, _ = ws_offsets(nv)
    call_part(faddr, iwf, fwf, ws[o_yt:o_yt + nv], ws[o_yt + nv:o_yt + 2 * nv],
              ws[o_yt + nv:o_yt + 2 * nv], 0.0, nv, nv, nv, nv)
    oh = frame_out(iwf, int(pw[o_s + P_HROW]))
    jh = oh + 12
    for r in range(2):
        s = 0.0
        for i in range(nv):
            s += fwf[jh + r * nv + i] * ws[o_yt + nv + i]
        ws[o_pd + r] = s
    if hmode == HF_OPERATOR:
        for r in range(2):
            ws[o_f + r] = operator_force(t, fwf[oh + r], ws[o_pd + r], pw, o_hp + r * OPERATOR_PARAMS)
    return oh
