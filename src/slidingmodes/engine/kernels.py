"""The controller step of the compiled engine: one numba kernel for eq. (8) over a strict
hierarchy of levels, used by every compiled loop (the rigid-body step of :mod:`.step` after
Pinocchio's ``crba`` and ``rnea``, and the 1-DOF closed loop of :mod:`.loop_kernels`).

:func:`step_body` does, for a controller that :mod:`.program` encoded into an integer program
``iw`` and a float workspace ``fw``, exactly what :meth:`SlidingModeController.step
<slidingmodes.control.controller.SlidingModeController.step>` does, in the same order:

1. fault check of the measured signals (fault 1: return, nothing touched), the effective
   dt = max(t - t_prev, T);
2. the model: M from the upper triangle of ``data.M``, P = M^-1 (Cholesky), n = b + g, g or 0
   (a RigidBodyModel), or a ConstantInertiaModel's M, M^-1 and n = K q + B v;
3. frame kinematics and every manifold of every level (tracking, interaction, force-limited,
   their per-run state, their channels), the stacked sigma, J, drift and the sigma_{k-1} override
   of a mode switch;
4. JP = J P, J P n, the estimator (exact model, none; the equivalent-control estimate eq. (8) /
   physics notes A.6 and the joint-level disturbance observer eq. (7) / A.7 are blocks of their
   own, :mod:`.estimators`), targets -d - Psi(sigma) with the reaching law of each level;
5. the strict hierarchy of :func:`~slidingmodes.control.hierarchy.solve_hierarchy` (eqs. (23),
   (29), (36)) with its rank-loss rule (a LimitedController: its limits and torque box,
   :func:`~.limited.limited_c`);
6. the actuation map and its bound (eq. (6) or a clip), fault 2 on a non-finite command (the
   estimates are not committed), the rank report, the channels, and the commit.

Two numerical shortcuts give the same torques as the reference to rounding (see
``docs/performance.md``): a level is recognized as full rank when A - rank_tol*scale*I has a
Cholesky factor (all eigenvalues above the threshold), and the lowest level, when it loses rank,
counts its lost directions with a Sturm sequence and takes the damped solution in the form
(A^2 + mu^2 I)^-1 A r (the same as the reference's U diag(s / (s^2 + mu^2)) U^T r). Rank-deficient
levels above the lowest use the eigen-decomposition (:func:`~.linalg.jacobi_eigh`) as the
reference does.

Return value: 0 (ok, possibly with ``RANK_CHANGED`` added), ``FAULT_MEASUREMENT``,
``FAULT_COMMAND``, or ``TASK_ERROR`` + the task status (details in the header slots).
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np
from numba import carray, cfunc, njit

from .hierarchy import solve_hierarchy
from .jit_options import CALLEE
from .laws import commit_law
from .layout import (
    EST_COMMIT,
    EST_DOB,
    EST_EQUIVALENT,
    F_DT,
    F_T,
    F_T_PREV,
    FAULT_COMMAND,
    FAULT_MEASUREMENT,
    FF_FULL,
    FF_GRAVITY,
    H_ADDR_EST,
    H_ADDR_FRAMES,
    H_ADDR_G,
    H_ADDR_LIMITS,
    H_ADDR_M,
    H_ADDR_MANIFOLD,
    H_ADDR_MODEL,
    H_ADDR_NLE,
    H_CH_CMD,
    H_CH_FAULT,
    H_CH_SAT,
    H_CH_TAU,
    H_COMMIT_ONLY,
    H_EST,
    H_F_CH,
    H_F_L,
    H_F_M,
    H_F_MODEL,
    H_F_N,
    H_F_P,
    H_F_TAU,
    H_F_TAU_APP,
    H_F_TAU_PREV,
    H_F_U,
    H_F_U_PREV,
    H_F_UREQ,
    H_F_V,
    H_F_W,
    H_FF,
    H_FIRST,
    H_FORCE_USED,
    H_HAS_TPREV,
    H_KNOWN,
    H_LIMITS,
    H_MODEL,
    H_NFRAMES,
    H_NLEV,
    H_NQ,
    H_NU,
    H_NV,
    H_O_LEVELS,
    H_O_MANS,
    H_SATURATED,
    LV_CH_RANK,
    LV_CH_SIGMA,
    LV_DIM,
    LV_F_EST,
    LV_F_J,
    LV_F_JP,
    LV_F_OVR,
    LV_F_SIGMA,
    LV_F_SPREV,
    LV_HAS_SPREV,
    LV_I_SEL,
    LV_KNOWN,
    LV_LOST,
    LV_MAN0,
    LV_NMAN,
    LV_RANK,
    LV_SEL,
    LV_W,
    MN_DIM,
    MN_OVR_VALID,
    MN_ROW,
    MN_W,
    MODEL_CONSTANT,
    OK,
    RANK_CHANGED,
    TASK_ERROR,
    TASK_OK,
)
from .linalg import cholesky, cholesky_inverse, row_times
from .memory import call_part, call_step_at, ld, peek, st
from .step_parts import actuate, estimate_targets


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def _commit(iw, fw, t):  # pragma: no cover - compiled
    """Command channels and the commit of a successful step (estimates, holds, sigma_{k-1})."""
    nv = ld(iw, H_NV)
    nu = ld(iw, H_NU)
    nlev = ld(iw, H_NLEV)
    est = ld(iw, H_EST)
    ch = ld(iw, H_F_CH)
    ou = ld(iw, H_F_U)
    oureq = ld(iw, H_F_UREQ)
    otapp = ld(iw, H_F_TAU_APP)
    ocmd = ld(iw, H_CH_CMD)
    for i in range(ld(iw, ocmd)):
        st(fw, ch + ld(iw, ocmd + 1 + 2 * i), ld(fw, ou + i))
        st(fw, ch + ld(iw, ocmd + 2 + 2 * i), ld(fw, oureq + i))
    otau = ld(iw, H_CH_TAU)
    for i in range(ld(iw, otau)):
        st(fw, ch + ld(iw, otau + 1 + i), ld(fw, otapp + i))
    st(fw, ch + ld(iw, H_CH_SAT), 1.0 if ld(iw, H_SATURATED) == 1 else 0.0)
    st(fw, ch + ld(iw, H_CH_FAULT), 0.0)
    if est == EST_DOB or est == EST_EQUIVALENT:  # its block (estimators): the new state kept
        call_part(ld(iw, H_ADDR_EST), iw, fw, fw, fw, fw, 0.0, EST_COMMIT, 0, 0, 0)
    for li in range(nlev):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        osg = ld(iw, lrow + LV_F_SIGMA)
        osp = ld(iw, lrow + LV_F_SPREV)
        for i in range(k):
            st(fw, osp + i, ld(fw, osg + i))
        st(iw, lrow + LV_HAS_SPREV, 1)
        commit_law(iw, fw, lrow, k)
    otp = ld(iw, H_F_TAU_PREV)
    for i in range(nv):
        st(fw, otp + i, ld(fw, otapp + i))
    oup = ld(iw, H_F_U_PREV)
    for i in range(nu):
        st(fw, oup + i, ld(fw, ou + i))
    st(fw, F_T_PREV, t)
    st(iw, H_HAS_TPREV, 1)
    st(iw, H_FIRST, 0)


def commit_kernel(t: float, iw: Any, fw: Any) -> None:
    """The commit of a step that returned ``RANK_CHANGED`` (after the Python rank report):
    the step kernel's own C function (:func:`step_address`) with ``H_COMMIT_ONLY`` set, called
    through ctypes, so nothing is compiled for it (a jitted entry linked ``_commit`` again).
    ``iw`` int64 and ``fw`` float64, contiguous."""
    step_address()
    f64p = ctypes.POINTER(ctypes.c_double)
    iw[H_COMMIT_ONLY] = 1
    p = fw.ctypes.data_as(f64p)  # q, v and F are not read
    _compiled[0].ctypes(float(t), p, p, p, 0, iw.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
                        iw.size, p, fw.size)


@njit(cache=True, error_model="numpy", inline="always")
def _constant_model(iw, fw, q, v, nv):  # pragma: no cover - compiled
    """ConstantInertiaModel: M and P = M^-1 as the model stores them, n = K q + B v (or 0)."""
    om = ld(iw, H_F_MODEL)
    oM = ld(iw, H_F_M)
    oP = ld(iw, H_F_P)
    on = ld(iw, H_F_N)
    for i in range(nv * nv):
        st(fw, oM + i, ld(fw, om + i))
        st(fw, oP + i, ld(fw, om + nv * nv + i))
    known = ld(iw, H_KNOWN) == 1
    oK = om + 2 * nv * nv
    oB = om + 3 * nv * nv
    for i in range(nv):
        if known:
            kq = 0.0
            bv = 0.0
            for c in range(nv):
                kq += ld(fw, oK + i * nv + c) * ld(q, c)
            for c in range(nv):
                bv += ld(fw, oB + i * nv + c) * ld(v, c)
            st(fw, on + i, kq + bv)
        else:
            st(fw, on + i, 0.0)


def model_terms(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """M (symmetric, from the upper triangle of data.M), P = M^-1 (Cholesky), n; or the
    constant model's (:func:`_constant_model`): the C block ``model`` (:func:`~.memory.call_part`).

    Compiled only as its C block (:mod:`.parts`): a jitted body under a C wrapper went through
    LLVM twice (its own library, then linked into the wrapper's).
    """
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = iw[H_NV]
    q = carray(qp, iw[H_NQ])
    v = carray(vp, nv)
    if ld(iw, H_MODEL) == MODEL_CONSTANT:
        _constant_model(iw, fw, q, v, nv)
        return 0
    oM = ld(iw, H_F_M)
    oP = ld(iw, H_F_P)
    aM = ld(iw, H_ADDR_M)  # column-major: M[i, j] at i + nv j
    for j in range(nv):
        for i in range(j + 1):
            x = peek(aM, i + nv * j)
            st(fw, oM + i * nv + j, x)
            st(fw, oM + j * nv + i, x)
    if cholesky(fw, oM, nv, 0.0, ld(iw, H_F_L)):
        cholesky_inverse(fw, ld(iw, H_F_L), nv, ld(iw, H_F_W), oP)
    else:
        for i in range(nv * nv):
            st(fw, oP + i, math.nan)
    on = ld(iw, H_F_N)
    ff = ld(iw, H_FF)
    for i in range(nv):
        if ff == FF_FULL:
            st(fw, on + i, peek(ld(iw, H_ADDR_NLE), i))
        elif ff == FF_GRAVITY:
            st(fw, on + i, peek(ld(iw, H_ADDR_G), i))
        else:
            st(fw, on + i, 0.0)
    return 0


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def _levels(iw, fw, t, q, v, F, nv):  # pragma: no cover - compiled
    """Every manifold, the stacked sigma / J / drift and sigma_{k-1} of every level, J P and
    J P n, the sigma channels. Returns TASK_OK or a task status."""
    oP = ld(iw, H_F_P)
    on = ld(iw, H_F_N)
    ch = ld(iw, H_F_CH)
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        osig = ld(iw, lrow + LV_F_SIGMA)
        oJl = ld(iw, lrow + LV_F_J)
        oovr = ld(iw, lrow + LV_F_OVR)
        m0 = ld(iw, lrow + LV_MAN0)
        nm = ld(iw, lrow + LV_NMAN)
        any_ovr = False
        for mi in range(m0, m0 + nm):
            mrow = ld(iw, H_O_MANS) + mi * MN_W
            status = call_part(ld(iw, H_ADDR_MANIFOLD), iw, fw, q, v, F, t, mrow, lrow, 0, 0)
            if status != TASK_OK:
                return status
            if ld(iw, mrow + MN_OVR_VALID) == 1:
                any_ovr = True
        # sigma_{k-1} under the current definition (controller._evaluate_levels)
        osp = ld(iw, lrow + LV_F_SPREV)
        has_stored = ld(iw, lrow + LV_HAS_SPREV) == 1
        known = has_stored
        if any_ovr:
            known = True
            if nm > 1:
                for mi in range(m0, m0 + nm):
                    mrow = ld(iw, H_O_MANS) + mi * MN_W
                    if ld(iw, mrow + MN_OVR_VALID) == 1:
                        continue
                    r0 = ld(iw, mrow + MN_ROW)
                    for i in range(r0, r0 + ld(iw, mrow + MN_DIM)):
                        st(fw, oovr + i, ld(fw, osp + i) if has_stored else ld(fw, osig + i))
        elif has_stored:
            for i in range(k):
                st(fw, oovr + i, ld(fw, osp + i))
        st(iw, lrow + LV_KNOWN, 1 if known else 0)
        cs = ld(iw, lrow + LV_CH_SIGMA)
        for i in range(k):
            st(fw, ch + ld(iw, cs + i), ld(fw, osig + i))
        # J P and J P n
        oJP = ld(iw, lrow + LV_F_JP)
        ojpn = ld(iw, lrow + LV_F_EST) + 4 * k
        sel = ld(iw, lrow + LV_SEL) == 1
        osel = ld(iw, lrow + LV_I_SEL)
        for i in range(k):
            ri = oJP + i * nv
            if sel:
                rp = oP + ld(iw, osel + i) * nv
                for c in range(nv):
                    st(fw, ri + c, ld(fw, rp + c))
            else:  # J P, row by row
                row_times(fw, oJl + i * nv, oP, nv, ri)
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, ri + c) * ld(fw, on + c)
            st(fw, ojpn + i, acc)
    return TASK_OK


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def _control(t, qp, vp, Fp, nF, iw, fw):  # pragma: no cover - compiled
    """Steps 1-6 of the module docstring up to the commit: OK when the step is to be committed,
    else the code :func:`step_body` returns (a fault, a task error, a rank report)."""
    q = carray(qp, iw[H_NQ])
    v = carray(vp, iw[H_NV])
    F = carray(Fp, nF)
    nv = ld(iw, H_NV)
    for i in range(ld(iw, H_NQ)):
        if not math.isfinite(ld(q, i)):
            return FAULT_MEASUREMENT
    for i in range(nv):
        if not math.isfinite(ld(v, i)):
            return FAULT_MEASUREMENT
    if ld(iw, H_FORCE_USED) == 1:
        for i in range(F.size):
            if not math.isfinite(ld(F, i)):
                return FAULT_MEASUREMENT
    T = ld(fw, F_T)
    dt = T if ld(iw, H_HAS_TPREV) == 0 else max(t - ld(fw, F_T_PREV), T)
    st(fw, F_DT, dt)
    ovel = ld(iw, H_F_V)
    for i in range(nv):
        st(fw, ovel + i, ld(v, i))
    if ld(iw, H_MODEL) == MODEL_CONSTANT:
        _constant_model(iw, fw, q, v, nv)
    else:  # model_terms, compiled on its own (parts)
        call_part(ld(iw, H_ADDR_MODEL), iw, fw, q, v, F, t, nv, nv, nv, nv)
    if ld(iw, H_NFRAMES) > 0:  # kinematics.eval_frames, compiled on its own (parts)
        call_part(ld(iw, H_ADDR_FRAMES), iw, fw, q, v, F, t, nv, nv, nv, nv)
    status = _levels(iw, fw, t, q, v, F, nv)
    if status != TASK_OK:
        return TASK_ERROR + status
    estimate_targets(iw, fw)
    if ld(iw, H_LIMITS) == 0:
        solve_hierarchy(iw, fw, t, q, v, F, nv, ld(iw, H_F_P), ld(iw, H_F_TAU))
    else:  # a LimitedController: limits on top, the torque box inside (its block, .limited)
        status = call_part(ld(iw, H_ADDR_LIMITS), iw, fw, q, v, F, t, nv, 0, 0, 0)
        if status != TASK_OK:
            return TASK_ERROR + status
    if not actuate(iw, fw, nv):
        return FAULT_COMMAND
    # rank report (a change to a loss goes through Python for the warning), then commit
    ch = ld(iw, H_F_CH)
    report = False
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        lost = ld(iw, lrow + LV_LOST)
        st(fw, ch + ld(iw, lrow + LV_CH_RANK), float(lost))
        if lost != ld(iw, lrow + LV_RANK) and lost > 0:
            report = True
    if report:
        return RANK_CHANGED
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        st(iw, lrow + LV_RANK, ld(iw, lrow + LV_LOST))
    return OK


def step_body(t, qp, vp, Fp, nF, iwp, niw, fwp, nfw):  # pragma: no cover - compiled
    """One discrete step (module docstring) on (pointer, size) pairs: q (H_NQ), the velocity
    estimate v of this sample (H_NV), F (nF), the program iw (niw) and the workspace fw (nfw).

    Compiled only as the C function of :func:`step_address` (the compiled loops call it by
    address, Python through :func:`step_entry`; with ``H_COMMIT_ONLY`` set it only commits:
    :func:`commit_kernel`): a jitted function of its own, wrapped by a C
    function, had its code go through LLVM twice (its library, then linked into the wrapper's).
    Its parts are LLVM-inlined into it (``forceinline``: each is called once here, so its code
    is not duplicated, and no call passes the arrays' fields and checks a status per part).
    """
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    if ld(iw, H_COMMIT_ONLY) == 1:  # commit_kernel: the commit after a rank report
        st(iw, H_COMMIT_ONLY, 0)
    else:
        code = _control(t, qp, vp, Fp, nF, iw, fw)
        if code != OK:
            return code
    _commit(iw, fw, t)
    return OK


#: the C signature of the step kernel (what :func:`~.memory.call_step` calls)
STEP_C_SIGNATURE = ("int64(float64, CPointer(float64), CPointer(float64), CPointer(float64), int64,"
                    " CPointer(int64), int64, CPointer(float64), int64)")
_compiled: list[Any] = []


def step_address() -> int:
    """The address of the step kernel compiled once as a C function (or loaded from numba's
    cache). Every loop calls it there (:func:`~.memory.call_step`): numba links a callee's code
    into each caller and optimizes and compiles it again, which for this kernel -- every
    manifold, law, estimator and the hierarchy -- was most of the first run's compile time."""
    if not _compiled:
        _compiled.append(cfunc(STEP_C_SIGNATURE, cache=True, error_model="numpy")(step_body))
    return int(_compiled[0].address)


#: the signature of :func:`step_entry` (typed: other arrays raise a TypeError, never compile)
STEP_ENTRY_SIGNATURE = ("int64(float64, f8[::1], f8[::1], f8[::1], int64, int64, int64, int64,"
                        " int64)")
_entry: list[Any] = []


def _step_entry(t, q_, v_, F_, aiw, niw, afw, nfw, addr):  # pragma: no cover - compiled
    return call_step_at(addr, t, q_, v_, F_, aiw, niw, afw, nfw)


def step_entry() -> Any:
    """The rigid-body step's entry from Python: ``step_entry()(t, q, v, F, *array_args(iw, fw),
    addr)`` is :func:`step_body` on the contiguous float64 q, v, F and the program ``iw`` (int64)
    and workspace ``fw`` (float64) by address (:func:`array_args`: the caller keeps both alive and
    in place), ``addr`` = :func:`step_address`. Compiled (or loaded from numba's cache) on the
    first call of a process, so that a run without a rigid-body step (the 1-DOF loop) never
    compiles it."""
    if not _entry:
        _entry.append(njit(STEP_ENTRY_SIGNATURE, cache=True, error_model="numpy")(_step_entry))
    return _entry[0]


def array_args(iw: Any, fw: Any) -> tuple[int, int, int, int]:
    """(address, size) of the program ``iw`` (contiguous int64) and of the workspace ``fw``
    (contiguous float64): :func:`step_entry`'s arguments for them."""
    if iw.dtype != np.int64 or fw.dtype != np.float64 or not (
            iw.flags.c_contiguous and fw.flags.c_contiguous and iw.ndim == fw.ndim == 1):
        raise TypeError("the program must be contiguous int64 and the workspace float64")
    return (int(iw.__array_interface__["data"][0]), int(iw.size),
            int(fw.__array_interface__["data"][0]), int(fw.size))
