"""The torque box of the compiled limits' step (:mod:`.limited`): the box of a sample, the
hierarchy solved inside it for the increment (control.limited.solve_bounded, _solve_reduced,
_scaled) over the virtual level table, and the buffers they use after the limit block's floats.

The bounded solve (:func:`box_c`, the ``limited_box`` block) has four callers in :mod:`.limited`;
they call it by address (:func:`in_box`), so that its code is compiled once, in its own block,
and not again, linked, under each of them.

Counters and flags that reach a jitted callee start as ``np.int64(0)`` / ``np.bool_(...)``,
run-time values: with a literal ``0`` numba types the callee's first call with
``Literal[int](0)`` (before the loop's increments are typed) and compiles a second
specialization of it and its callees, which is never called (``_solve_reduced``,
``_solve_virtual`` -- three, with its literal flags --, ``cholesky``, ``cholesky_inverse``,
``hierarchy`` here; ``_push_of``, ``_gather``, ``point_rows`` in :mod:`.limited`;
docs/performance.md, branch ``coldlim``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from ..manifolds.limits import PRIORITY_GROUPS
from . import layout as K
from .hierarchy import hierarchy
from .jit_options import CALLEE
from .layout import (
    F_DAMPING,
    F_DT,
    F_RANK_TOL,
    H_F_L,
    H_F_M,
    H_F_P,
    H_F_TAU_PREV,
    H_F_W,
    H_LIMITS,
    H_NLEV,
    H_O_LEVELS,
)
from .linalg import cholesky, cholesky_inverse
from .memory import call_part, ld, st

#: the limit levels of the virtual table (one per priority group), before the levels
NG = len(PRIORITY_GROUPS)


@njit(cache=True, error_model="numpy", **CALLEE)
def box_offsets(iw, n, nv):  # pragma: no cover - compiled
    """fw offsets of the box buffers (nv each; P_f, P_f^-1: nv x nv) after :func:`_offsets`."""
    o = ld(iw, ld(iw, H_LIMITS) + K.LM_F) + 4 * n * nv + 10 * n
    return (o, o + nv, o + 2 * nv, o + 3 * nv, o + 4 * nv, o + 5 * nv, o + 6 * nv, o + 7 * nv,
            o + 8 * nv, o + 9 * nv, o + 10 * nv, o + 11 * nv, o + 12 * nv + nv * nv)


@njit(cache=True, error_model="numpy", **CALLEE)
def save_offset(iw, n, nv):  # pragma: no cover - compiled
    """fw offset of the nv floats after :func:`box_offsets`' buffers: the increment levels
    1..k-1 accepted (:func:`box_c`)."""
    return ld(iw, ld(iw, H_LIMITS) + K.LM_F) + 4 * n * nv + 10 * n + 12 * nv + 2 * nv * nv


@njit(cache=True, error_model="numpy", **CALLEE)
def _solve_virtual(iw, fw, nvs, first, count, oP, oM, reduced, otau):  # pragma: no cover
    """The engine's hierarchy over the virtual rows first..first + count - 1 (their buffers
    already pointed at), for ``nvs`` joints with inverse inertia at oP and its inverse at oM;
    ``reduced``: the thresholds of a reduced solve (at least REDUCED_RANK_TOL)."""
    blk = ld(iw, H_LIMITS)
    s_lev = ld(iw, H_O_LEVELS)
    s_n = ld(iw, H_NLEV)
    s_m = ld(iw, H_F_M)
    s_tol = ld(fw, F_RANK_TOL)
    s_damp = ld(fw, F_DAMPING)
    st(iw, H_O_LEVELS, ld(iw, blk + K.LM_O_VLEV) + first * K.LV_W)
    st(iw, H_NLEV, count)
    st(iw, H_F_M, oM)
    if reduced:
        rt = ld(fw, ld(iw, blk + K.LM_REDUCED_TOL))
        st(fw, F_RANK_TOL, max(s_tol, rt))
        st(fw, F_DAMPING, max(s_damp, rt))
    hierarchy(iw, fw, nvs, oP, otau)
    st(iw, H_O_LEVELS, s_lev)
    st(iw, H_NLEV, s_n)
    st(iw, H_F_M, s_m)
    st(fw, F_RANK_TOL, s_tol)
    st(fw, F_DAMPING, s_damp)


@njit(cache=True, error_model="numpy", **CALLEE)
def all_lost(iw, fw, ovl, r0, r1):  # pragma: no cover - compiled
    """Level rows r0 .. r1 - 1 report every direction lost (rank 0, ratio 0, A stored empty)."""
    for r in range(r0, r1):
        vrow = ovl + r * K.LV_W
        k = ld(iw, vrow + K.LV_DIM)
        st(iw, vrow + K.LV_LOST, k)
        st(fw, ld(iw, vrow + K.LV_F_RATIO), 0.0)
        oas = ld(iw, vrow + K.LV_F_ASTORE)
        for i in range(k * k):
            st(fw, oas + i, 0.0)
        st(fw, oas + k * k, 1.0)


@njit(cache=True, error_model="numpy", **CALLEE)
def point_rows(iw, first, count, col):  # pragma: no cover - compiled
    """Point virtual rows first.. at their full J, J P and the target at VS column ``col``."""
    for r in range(first, first + count):
        vrow = ld(iw, ld(iw, H_LIMITS) + K.LM_O_VLEV) + r * K.LV_W
        srow = ld(iw, ld(iw, H_LIMITS) + K.LM_O_VSRC) + r * K.VS_W
        st(iw, vrow + K.LV_F_J, ld(iw, srow + K.VS_J))
        st(iw, vrow + K.LV_F_JP, ld(iw, srow + K.VS_JP))
        st(iw, vrow + K.LV_F_D, ld(iw, srow + col))


@njit(cache=True, error_model="numpy", inline="always")
def torque_box(iw, fw, nv, n):  # pragma: no cover - compiled
    """The torque box [lo, hi] of this step (LimitedController.box)."""
    olo, ohi, _, _, _, _, _, _, _, _, _, _, _ = box_offsets(iw, n, nv)
    otl = ld(iw, ld(iw, H_LIMITS) + K.LM_F_TL)
    rho = ld(fw, ld(iw, ld(iw, H_LIMITS) + K.LM_RATE))
    otp = ld(iw, H_F_TAU_PREV)
    step = rho * ld(fw, F_DT) * (1.0 - ld(fw, ld(iw, ld(iw, H_LIMITS) + K.LM_RATE_TOL)))
    for i in range(nv):
        lo = -math.inf
        hi = math.inf
        if otl >= 0:
            lo = -ld(fw, otl + i)
            hi = ld(fw, otl + i)
        if not math.isinf(rho):
            rlo = ld(fw, otp + i) - step
            rhi = ld(fw, otp + i) + step
            lo, hi = min(max(lo, rlo), rhi), max(min(hi, rhi), rlo)
        st(fw, olo + i, lo)
        st(fw, ohi + i, hi)


@njit(cache=True, error_model="numpy", **CALLEE)
def _solve_reduced(iw, fw, nv, n, first, count, nfix):  # pragma: no cover - compiled
    """control.limited._solve_reduced: the virtual levels first..first + count - 1 solved for
    the increment with the joints K.LM_I_FIX[:nfix] held at d_fix; the increment at otv."""
    blk = ld(iw, H_LIMITS)
    _, _, _, _, odfix, _, otv, _, _, _, ored, oPf, oMf = box_offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    ovs = ld(iw, blk + K.LM_O_VSRC)
    if nfix == 0:
        point_rows(iw, first, count, K.VS_TINC)
        _solve_virtual(iw, fw, nv, first, count, oP, ld(iw, H_F_M), np.bool_(False), otv)
        return
    if nfix == nv:
        for c in range(nv):
            st(fw, otv + c, ld(fw, odfix + c))
        all_lost(iw, fw, ovl, first, first + count)  # every direction of every level
        return
    ofix = ld(iw, blk + K.LM_I_FIX)
    ofree = ld(iw, blk + K.LM_I_FREE)
    nf = np.int64(0)
    for c in range(nv):
        fixed = False
        for m in range(nfix):
            if ld(iw, ofix + m) == c:
                fixed = True
        if not fixed:
            st(iw, ofree + nf, c)
            nf += 1
    for a in range(nf):
        ra = ld(iw, ofree + a)
        for b in range(nf):
            st(fw, oPf + a * nf + b, ld(fw, oP + ra * nv + ld(iw, ofree + b)))
    if cholesky(fw, oPf, nf, 0.0, ld(iw, H_F_L)):
        cholesky_inverse(fw, ld(iw, H_F_L), nf, ld(iw, H_F_W), oMf)
    else:
        for i in range(nf * nf):
            st(fw, oMf + i, math.nan)
    for r in range(first, first + count):
        vrow = ovl + r * K.LV_W
        srow = ovs + r * K.VS_W
        k = ld(iw, vrow + K.LV_DIM)
        oJP = ld(iw, srow + K.VS_JP)
        oti = ld(iw, srow + K.VS_TINC)
        orj = ld(iw, srow + K.VS_RJ)
        orjp = ld(iw, srow + K.VS_RJP)
        ort = ld(iw, srow + K.VS_RT)
        for i in range(k):
            rjp = oJP + i * nv
            for b in range(nf):  # J_f = J P S^T P_f^-1
                acc = 0.0
                for a in range(nf):
                    acc += ld(fw, rjp + ld(iw, ofree + a)) * ld(fw, oMf + a * nf + b)
                st(fw, orj + i * nf + b, acc)
            for b in range(nf):  # J_f P_f
                acc = 0.0
                for a in range(nf):
                    acc += ld(fw, orj + i * nf + a) * ld(fw, oPf + a * nf + b)
                st(fw, orjp + i * nf + b, acc)
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, rjp + c) * ld(fw, odfix + c)
            st(fw, ort + i, ld(fw, oti + i) - acc)
        st(iw, vrow + K.LV_F_J, orj)
        st(iw, vrow + K.LV_F_JP, orjp)
        st(iw, vrow + K.LV_F_D, ort)
    _solve_virtual(iw, fw, nf, first, count, oPf, oMf, np.bool_(True), ored)
    for c in range(nv):
        st(fw, otv + c, ld(fw, odfix + c))
    for a in range(nf):
        c = ld(iw, ofree + a)
        st(fw, otv + c, ld(fw, otv + c) + ld(fw, ored + a))


@njit(cache=True, error_model="numpy", **CALLEE)
def in_box(iw, fw, nv, first, oout):  # pragma: no cover - compiled
    """The bounded solve through the ``limited_box`` block (:func:`box_c`, its address at
    the limit block's ``LM_ADDR_BOX``), so that its code is compiled once, in a library of its
    own that the precompile helper compiles beside the ``limited`` block, instead of linked,
    optimized and turned into machine code again under each of its four callers in
    :mod:`.limited` (and each of their callers). Returns the joints fixed."""
    return call_part(ld(iw, ld(iw, K.H_LIMITS) + K.LM_ADDR_BOX), iw, fw, fw, fw, fw, 0.0, nv,
                     0, first, oout)


def box_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, nv, mode, box_first, box_out):  # pragma: no cover
    """The C block ``limited_box`` (:mod:`.parts`): control.limited.solve_bounded over the
    virtual levels from the first limit slot ``box_first`` (the first limit level used; NG: no
    limit) with tau_ref = tau_{k-1}; tau at ``box_out``. Returns the joints fixed. The
    ``limited`` block's steps call it by address (:func:`in_box`). ``qp``, ``vp``, ``Fp``,
    ``t`` and ``mode`` are the blocks' common signature, unused here.

    The solve is the body of this C function itself (no jitted function under it whose library
    numba would optimize and turn into machine code once alone and again linked here: 4 178 LLVM
    IR instructions less to compile, docs/performance.md, branch ``cold``)."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    n = ld(iw, ld(iw, K.H_LIMITS) + K.LM_N)
    first = box_first
    oout = box_out
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    olo, ohi, odlo, odhi, odfix, _, otv, oref, opref, oover, _, _, _ = box_offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    otp = ld(iw, H_F_TAU_PREV)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    ovs = ld(iw, blk + K.LM_O_VSRC)
    ofix = ld(iw, blk + K.LM_I_FIX)
    btol = ld(fw, ld(iw, blk + K.LM_BOX_TOL))
    for c in range(nv):
        st(fw, oref + c, ld(fw, otp + c))
    for a in range(nv):
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oP + a * nv + c) * ld(fw, oref + c)
        st(fw, opref + a, acc)
    for r in range(first, nlev + NG):  # t_inc = t - J (P ref)
        srow = ovs + r * K.VS_W
        k = ld(iw, ovl + r * K.LV_W + K.LV_DIM)
        oJ = ld(iw, srow + K.VS_J)
        ot = ld(iw, srow + K.VS_T)
        oti = ld(iw, srow + K.VS_TINC)
        for i in range(k):
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, oJ + i * nv + c) * ld(fw, opref + c)
            st(fw, oti + i, ld(fw, ot + i) - acc)
    for c in range(nv):
        st(fw, odlo + c, ld(fw, olo + c) - ld(fw, oref + c))
        st(fw, odhi + c, ld(fw, ohi + c) - ld(fw, oref + c))
        st(fw, odfix + c, 0.0)
    osave = save_offset(iw, n, nv)
    for c in range(nv):
        st(fw, osave + c, 0.0)
        st(fw, otv + c, 0.0)
    nfix = np.int64(0)
    for kk in range(1, nlev + NG + 1 - first):
        n_prev = nfix
        above = 0
        for r in range(first, first + kk - 1):
            above += ld(iw, ovl + r * K.LV_W + K.LV_LOST)
        for c in range(nv):
            st(fw, osave + c, ld(fw, otv + c))
        while True:
            _solve_reduced(iw, fw, nv, n, first, kk, nfix)
            if kk > 1:
                cur = 0
                for r in range(first, first + kk - 1):
                    cur += ld(iw, ovl + r * K.LV_W + K.LV_LOST)
                if cur > above:  # level kk's fixed joints would cost a level above: scale it
                    for m in range(n_prev, nfix):
                        st(fw, odfix + ld(iw, ofix + m), 0.0)
                    nfix = n_prev
                    _scaled(iw, fw, nv, n, first, kk, nfix, oout)
                    return nfix
            j = 0
            best = -math.inf
            for c in range(nv):
                x = ld(fw, otv + c)
                over = max(x - ld(fw, odhi + c), ld(fw, odlo + c) - x)
                for m in range(nfix):
                    if ld(iw, ofix + m) == c:
                        over = -math.inf
                st(fw, oover + c, over)
                width = max(ld(fw, ohi + c) - ld(fw, olo + c), 1e-12)
                ratio = over / width if math.isfinite(width) else -math.inf
                if math.isnan(ratio):  # np.argmax: the first NaN
                    j = c
                    break
                if ratio > best:
                    best = ratio
                    j = c
            lim = btol * max(1.0, abs(ld(fw, ohi + j)), abs(ld(fw, olo + j)))
            if nfix == nv or not ld(fw, oover + j) > lim:
                break
            st(iw, ofix + nfix, j)
            nfix += 1
            st(fw, odfix + j, min(max(ld(fw, otv + j), ld(fw, odlo + j)), ld(fw, odhi + j)))
    for c in range(nv):
        st(fw, oout + c, ld(fw, oref + c) + ld(fw, otv + c))
    return nfix




@njit(cache=True, error_model="numpy", inline="always")
def _scaled(iw, fw, nv, n, first, kk, nfix, oout):  # pragma: no cover - compiled
    """control.limited._scaled: levels 1..kk-1 as accepted (their increment at the save
    buffer), level kk's increment on the same joints scaled by the largest alpha in [0, 1]
    inside the box; level kk and the levels below report every direction lost. tau at oout."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    _, _, odlo, odhi, _, _, otv, oref, _, _, _, _, _ = box_offsets(iw, n, nv)
    osave = save_offset(iw, n, nv)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    _solve_reduced(iw, fw, nv, n, first, kk, nfix)
    alpha = 1.0
    for c in range(nv):
        x = ld(fw, otv + c) - ld(fw, osave + c)
        if x > 0.0:
            alpha = min(alpha, (ld(fw, odhi + c) - ld(fw, osave + c)) / x)
        elif x < 0.0:
            alpha = min(alpha, (ld(fw, odlo + c) - ld(fw, osave + c)) / x)
    alpha = max(alpha, 0.0)
    for c in range(nv):
        x = ld(fw, otv + c) - ld(fw, osave + c)
        st(fw, oout + c, ld(fw, oref + c) + ld(fw, osave + c) + alpha * x)
    all_lost(iw, fw, ovl, first + kk - 1, nlev + NG)
