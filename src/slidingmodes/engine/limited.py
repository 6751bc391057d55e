"""The compiled step of a :class:`~slidingmodes.control.limited.LimitedController` (issue 11).

:func:`limited_hierarchy` replaces the step kernel's :func:`~.hierarchy.hierarchy` call when the
program has a limit block (``H_LIMITS``, :mod:`.encode_limits`) and does what
``LimitedController._solve_step`` does, in the same order: tau_free (the levels alone); the
torque box (effort limit, rate limit rho T (1 - RATE_TOL) around tau_{k-1}); every limit's e,
sigma, J, drift, J P, the estimator's d, the pushes under the motions (inside the box) with the
active limits on top and the shared mode rule (``hysteretic_mode``); ``solve_bounded``: the
hierarchy with the active limits on top (one level per priority group) solved for the increment
tau - tau_{k-1}, fixing the joint furthest outside the box and solving again on the joints left
(P_f = S P S^T, J_f = J P S^T P_f^-1, rank threshold and damping >= REDUCED_RANK_TOL).

Every hierarchy solve is the engine's one :func:`~.hierarchy.hierarchy` on a *virtual* level
table (NG limit-level slots, then the levels; the header's table, M (P_f^-1 when reduced) and
the tolerances swapped for the call). The rank loss reported is the final solve's.
"""
from __future__ import annotations

import math

from numba import carray, njit

from ..manifolds.limits import PRIORITY_GROUPS
from . import layout as K
from .hierarchy import hierarchy
from .kinematics import eval_task, joint_task
from .layout import (
    EST_DOB,
    EST_EXACT,
    F_DAMPING,
    F_DT,
    F_ERR_VALUE,
    F_RANK_TOL,
    H_ERR_TASK,
    H_EST,
    H_F_CH,
    H_F_DOB,
    H_F_L,
    H_F_M,
    H_F_N,
    H_F_P,
    H_F_SC,
    H_F_TAU,
    H_F_TAU_PREV,
    H_F_W,
    H_FIRST,
    H_LIMITS,
    H_NLEV,
    H_NQ,
    H_NV,
    H_O_FRAMES,
    H_O_LEVELS,
    H_O_TASKS,
    T_JOINT,
    TASK_OK,
    TK_TYPE,
    TK_W,
)
from .linalg import cholesky, cholesky_inverse
from .manifolds import mode_rule
from .memory import ld, st

#: a limit row's float slots (after K.LR_F) of UnilateralLimit.reach, .priority and .inset
#: (encode_limits)
REACH = 10
PRIORITY = 11
INSET = 12
#: the limit levels of the virtual table (one per priority group), before the levels
NG = len(PRIORITY_GROUPS)



def float_count(n: int, nv: int) -> int:
    """Floats of the limit block at ``K.LM_F`` (n limits, nv joints): :func:`_offsets`."""
    return 4 * n * nv + 10 * n + 13 * nv + 2 * nv * nv


@njit(cache=True, error_model="numpy")
def _offsets(iw, n, nv):  # pragma: no cover - compiled
    """fw offsets of the limit rows' J, J P, sigma, drift, d, target, the pushes (final, free,
    now, one), and the gathered active rows' J, J P and target."""
    o = ld(iw, ld(iw, H_LIMITS) + K.LM_F)
    m = 2 * n * nv
    return (o, o + n * nv, o + m, o + m + n, o + m + 2 * n, o + m + 3 * n, o + m + 4 * n,
            o + m + 5 * n, o + m + 6 * n, o + m + 7 * n, o + m + 8 * n, o + m + 8 * n + n * nv,
            o + 2 * m + 8 * n)


@njit(cache=True, error_model="numpy")
def _box_offsets(iw, n, nv):  # pragma: no cover - compiled
    """fw offsets of the box buffers (nv each; P_f, P_f^-1: nv x nv) after :func:`_offsets`."""
    o = ld(iw, ld(iw, H_LIMITS) + K.LM_F) + 4 * n * nv + 10 * n
    return (o, o + nv, o + 2 * nv, o + 3 * nv, o + 4 * nv, o + 5 * nv, o + 6 * nv, o + 7 * nv,
            o + 8 * nv, o + 9 * nv, o + 10 * nv, o + 11 * nv, o + 12 * nv + nv * nv)


@njit(cache=True, error_model="numpy")
def _save_offset(iw, n, nv):  # pragma: no cover - compiled
    """fw offset of the nv floats after :func:`_box_offsets`' buffers: the increment levels
    1..k-1 accepted (:func:`_bounded`)."""
    return ld(iw, ld(iw, H_LIMITS) + K.LM_F) + 4 * n * nv + 10 * n + 12 * nv + 2 * nv * nv


@njit(cache=True, error_model="numpy")
def _evaluate(iw, fw, q, v, nv, n):  # pragma: no cover - compiled
    """sigma, J, drift (UnilateralLimit.evaluate), J P, gap channels; a task status."""
    blk = ld(iw, H_LIMITS)
    oJ, oJP, osig, odr, _, _, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    ch = ld(iw, H_F_CH)
    sc = ld(iw, H_F_SC)
    for i in range(n):
        lrow = ld(iw, blk + K.LM_O_ROWS) + i * K.LR_W
        pf = ld(iw, lrow + K.LR_F)
        ox = pf + 6
        ojd = pf + 7
        rj = oJ + i * nv
        trow = ld(iw, H_O_TASKS) + ld(iw, lrow + K.LR_TASK) * TK_W
        if ld(iw, trow + TK_TYPE) == T_JOINT:
            joint_task(iw, fw, trow, q, nv, ox, rj, ojd)
            status = TASK_OK
        else:
            status = eval_task(iw, fw, trow, ld(iw, H_O_FRAMES), q, v, nv, ox, rj, ojd, sc)
        if status != TASK_OK:
            st(iw, H_ERR_TASK, ld(iw, lrow + K.LR_TASK))
            st(fw, F_ERR_VALUE, ld(fw, sc))
            return status
        s = ld(fw, pf)
        b = ld(fw, pf + 1)
        G = ld(fw, pf + 2)
        mu = ld(fw, pf + INSET)
        xdot = 0.0
        for c in range(nv):
            xdot += ld(fw, rj + c) * ld(v, c)
        if ld(iw, lrow + K.LR_KIND) == 0:  # position: sigma = G (e + inset) + e'
            e = s * (ld(fw, ox) - b)
            sigma = G * (e + mu) + s * xdot
            drift = s * ld(fw, ojd) + G * s * xdot
        else:  # velocity: sigma = e + inset on the rate
            e = s * (xdot - b)
            sigma = e + mu
            drift = s * ld(fw, ojd)
        st(fw, pf + 8, e)
        st(fw, pf + 9, sigma)
        st(fw, osig + i, sigma)
        st(fw, odr + i, drift)
        for c in range(nv):
            st(fw, rj + c, s * ld(fw, rj + c))
        rjp = oJP + i * nv
        for c in range(nv):
            st(fw, rjp + c, 0.0)
        for a in range(nv):
            x = ld(fw, rj + a)
            if x != 0.0:
                rp = oP + a * nv
                for c in range(nv):
                    st(fw, rjp + c, ld(fw, rjp + c) + x * ld(fw, rp + c))
        st(fw, ch + ld(iw, lrow + K.LR_CH_GAP), e)
    return TASK_OK


@njit(cache=True, error_model="numpy")
def _disturbance(iw, fw, nv, n):  # pragma: no cover - compiled
    """d of every limit row (the estimator's level_disturbance, the limits stacked as one set
    of level terms) and its target -d - D sigma."""
    blk = ld(iw, H_LIMITS)
    _, oJP, osig, odr, od, otg, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    est = ld(iw, H_EST)
    odob = ld(iw, H_F_DOB)
    on = ld(iw, H_F_N)
    for i in range(n):
        rjp = oJP + i * nv
        d = 0.0
        if est == EST_EXACT:
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, rjp + c) * ld(fw, on + c)
            d = -acc + ld(fw, odr + i)
        elif est == EST_DOB:
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, rjp + c) * ld(fw, odob + 3 * nv + c)
            d = -acc + ld(fw, odr + i)
        lrow = ld(iw, blk + K.LM_O_ROWS) + i * K.LR_W
        D = ld(fw, ld(iw, lrow + K.LR_F) + 3)
        st(fw, od + i, d)
        st(fw, otg + i, -d - D * ld(fw, osig + i))


@njit(cache=True, error_model="numpy")
def _gather(iw, fw, nv, n, oact, na):  # pragma: no cover - compiled
    """The limit levels of the virtual table (LimitedController.limit_levels): the rows
    ``iw[oact:oact + na]`` (J, J P, target) grouped by priority, one level per group with an
    active limit, in the last of the NG limit slots. Returns the first slot used (NG: none)."""
    blk = ld(iw, H_LIMITS)
    oJ, oJP, _, _, _, otg, _, _, _, _, ogJ, ogJP, ogT = _offsets(iw, n, nv)
    orows = ld(iw, blk + K.LM_O_ROWS)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    ovs = ld(iw, blk + K.LM_O_VSRC)
    ng = 0
    for g in range(NG):
        for r in range(na):
            if int(ld(fw, ld(iw, orows + ld(iw, oact + r) * K.LR_W + K.LR_F) + PRIORITY)) == g:
                ng += 1
                break
    first = NG - ng
    for r in range(first):
        st(iw, ovl + r * K.LV_W + K.LV_DIM, 0)
    m = 0
    slot = first
    for g in range(NG):
        start = m
        for r in range(na):
            i = ld(iw, oact + r)
            if int(ld(fw, ld(iw, orows + i * K.LR_W + K.LR_F) + PRIORITY)) != g:
                continue
            for c in range(nv):
                st(fw, ogJ + m * nv + c, ld(fw, oJ + i * nv + c))
                st(fw, ogJP + m * nv + c, ld(fw, oJP + i * nv + c))
            st(fw, ogT + m, ld(fw, otg + i))
            m += 1
        if m > start:
            srow = ovs + slot * K.VS_W
            st(iw, ovl + slot * K.LV_W + K.LV_DIM, m - start)
            st(iw, srow + K.VS_J, ogJ + start * nv)
            st(iw, srow + K.VS_JP, ogJP + start * nv)
            st(iw, srow + K.VS_T, ogT + start)
            slot += 1
    return first


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def _point(iw, first, count, col):  # pragma: no cover - compiled
    """Point virtual rows first.. at their full J, J P and the target at VS column ``col``."""
    for r in range(first, first + count):
        vrow = ld(iw, ld(iw, H_LIMITS) + K.LM_O_VLEV) + r * K.LV_W
        srow = ld(iw, ld(iw, H_LIMITS) + K.LM_O_VSRC) + r * K.VS_W
        st(iw, vrow + K.LV_F_J, ld(iw, srow + K.VS_J))
        st(iw, vrow + K.LV_F_JP, ld(iw, srow + K.VS_JP))
        st(iw, vrow + K.LV_F_D, ld(iw, srow + col))


@njit(cache=True, error_model="numpy")
def _push_of(iw, fw, nv, n, oact, na, oout):  # pragma: no cover - compiled
    """push = sigma' + D sigma of every limit under the motion with the limits
    ``iw[oact:oact + na]`` on top, inside the torque box (LimitedController._limit_rows.push_of),
    at oout."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    _, oJP, osig, _, od, _, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    olo, ohi, _, _, _, otfree, _, _, _, _, _, oPf, _ = _box_offsets(iw, n, nv)
    otau = otfree
    inside = na == 0
    for c in range(nv):
        x = ld(fw, otfree + c)
        if not (x <= ld(fw, ohi + c) and x >= ld(fw, olo + c)):
            inside = False
    if not inside:
        first = NG
        if na > 0:
            first = _gather(iw, fw, nv, n, oact, na)
        _point(iw, 0, nlev + NG, K.VS_T)
        otau = oPf + nv * nv  # (nv floats between P_f and P_f^-1)
        _bounded(iw, fw, nv, n, first, otau)
    for i in range(n):
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oJP + i * nv + c) * ld(fw, otau + c)
        lrow = ld(iw, blk + K.LM_O_ROWS) + i * K.LR_W
        D = ld(fw, ld(iw, lrow + K.LR_F) + 3)
        st(fw, oout + i, acc + ld(fw, od + i) + D * ld(fw, osig + i))


@njit(cache=True, error_model="numpy")
def _modes(iw, fw, nv, n):  # pragma: no cover - compiled
    """The mode rule of every limit (pushes as LimitedController._limit_rows); the active
    limits listed at K.LM_I_ACT. Returns their number."""
    blk = ld(iw, H_LIMITS)
    _, _, _, _, _, _, opush, ofree, onow, oone, _, _, _ = _offsets(iw, n, nv)
    orows = ld(iw, blk + K.LM_O_ROWS)
    oact = ld(iw, blk + K.LM_I_ACT)
    owas = ld(iw, blk + K.LM_I_WAS)
    nw = 0
    for i in range(n):
        if ld(iw, orows + i * K.LR_W + K.LR_ACTIVE) == 1:
            st(iw, owas + nw, i)
            nw += 1
    _push_of(iw, fw, nv, n, owas, 0, ofree)
    if nw > 0:
        _push_of(iw, fw, nv, n, owas, nw, onow)
    for i in range(n):
        if ld(iw, orows + i * K.LR_W + K.LR_ACTIVE) == 1 or nw == 0:
            st(fw, opush + i, ld(fw, ofree + i))
        else:
            st(fw, opush + i, ld(fw, onow + i))
    if nw > 1:
        for w in range(nw):
            i = ld(iw, owas + w)
            delta = ld(fw, ld(iw, orows + i * K.LR_W + K.LR_F) + 5)
            if ld(fw, ofree + i) <= -delta:
                m = 0
                for u in range(nw):
                    if u != w:
                        st(iw, oact + m, ld(iw, owas + u))
                        m += 1
                _push_of(iw, fw, nv, n, oact, m, oone)
                st(fw, opush + i, ld(fw, oone + i))
    ch = ld(iw, H_F_CH)
    na = 0
    for i in range(n):
        lrow = orows + i * K.LR_W
        pf = ld(iw, lrow + K.LR_F)
        e, sigma, act = ld(fw, pf + 8), ld(fw, pf + 9), ld(fw, pf + 4)  # act: activation
        if ld(iw, lrow + K.LR_KIND) == 1:
            reached = sigma >= -act
        else:  # UnilateralLimit.reached: within reach of the braking curve
            reached = sigma >= -ld(fw, pf + REACH) and e >= -act
        active = mode_rule(ld(iw, lrow + K.LR_ACTIVE) == 1, reached, ld(fw, opush + i), ld(fw, pf + 5))
        st(iw, lrow + K.LR_ACTIVE, 1 if active else 0)
        st(fw, ch + ld(iw, lrow + K.LR_CH_ACT), 1.0 if active else 0.0)
        if active:
            st(iw, oact + na, i)
            na += 1
    return na


@njit(cache=True, error_model="numpy")
def _box(iw, fw, nv, n):  # pragma: no cover - compiled
    """The torque box [lo, hi] of this step (LimitedController.box)."""
    olo, ohi, _, _, _, _, _, _, _, _, _, _, _ = _box_offsets(iw, n, nv)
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


@njit(cache=True, error_model="numpy")
def _solve_reduced(iw, fw, nv, n, first, count, nfix):  # pragma: no cover - compiled
    """control.limited._solve_reduced: the virtual levels first..first + count - 1 solved for
    the increment with the joints K.LM_I_FIX[:nfix] held at d_fix; the increment at otv."""
    blk = ld(iw, H_LIMITS)
    _, _, _, _, odfix, _, otv, _, _, _, ored, oPf, oMf = _box_offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    ovs = ld(iw, blk + K.LM_O_VSRC)
    if nfix == 0:
        _point(iw, first, count, K.VS_TINC)
        _solve_virtual(iw, fw, nv, first, count, oP, ld(iw, H_F_M), False, otv)
        return
    if nfix == nv:
        for c in range(nv):
            st(fw, otv + c, ld(fw, odfix + c))
        for r in range(first, first + count):  # every direction of every level lost
            vrow = ovl + r * K.LV_W
            k = ld(iw, vrow + K.LV_DIM)
            st(iw, vrow + K.LV_LOST, k)
            st(fw, ld(iw, vrow + K.LV_F_RATIO), 0.0)
            oas = ld(iw, vrow + K.LV_F_ASTORE)
            for i in range(k * k):
                st(fw, oas + i, 0.0)
            st(fw, oas + k * k, 1.0)
        return
    ofix = ld(iw, blk + K.LM_I_FIX)
    ofree = ld(iw, blk + K.LM_I_FREE)
    nf = 0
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
    _solve_virtual(iw, fw, nf, first, count, oPf, oMf, True, ored)
    for c in range(nv):
        st(fw, otv + c, ld(fw, odfix + c))
    for a in range(nf):
        c = ld(iw, ofree + a)
        st(fw, otv + c, ld(fw, otv + c) + ld(fw, ored + a))


@njit(cache=True, error_model="numpy")
def _bounded(iw, fw, nv, n, first, oout):  # pragma: no cover - compiled
    """control.limited.solve_bounded over the virtual levels from ``first`` (the first limit
    level used; NG: no limit) with tau_ref = tau_{k-1}; tau at oout. Returns the joints fixed."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    olo, ohi, odlo, odhi, odfix, _, otv, oref, opref, oover, _, _, _ = _box_offsets(iw, n, nv)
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
    osave = _save_offset(iw, n, nv)
    for c in range(nv):
        st(fw, osave + c, 0.0)
        st(fw, otv + c, 0.0)
    nfix = 0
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


@njit(cache=True, error_model="numpy")
def _scaled(iw, fw, nv, n, first, kk, nfix, oout):  # pragma: no cover - compiled
    """control.limited._scaled: levels 1..kk-1 as accepted (their increment at the save
    buffer), level kk's increment on the same joints scaled by the largest alpha in [0, 1]
    inside the box; level kk and the levels below report every direction lost. tau at oout."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    _, _, odlo, odhi, _, _, otv, oref, _, _, _, _, _ = _box_offsets(iw, n, nv)
    osave = _save_offset(iw, n, nv)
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
    for r in range(first + kk - 1, nlev + NG):
        vrow = ovl + r * K.LV_W
        k = ld(iw, vrow + K.LV_DIM)
        st(iw, vrow + K.LV_LOST, k)
        st(fw, ld(iw, vrow + K.LV_F_RATIO), 0.0)
        oas = ld(iw, vrow + K.LV_F_ASTORE)
        for i in range(k * k):
            st(fw, oas + i, 0.0)
        st(fw, oas + k * k, 1.0)


@njit(cache=True, error_model="numpy")
def _set_aside(iw, fw, nv, n, na, first, nfix, otau):  # pragma: no cover - compiled
    """LimitedController._set_aside: where a limit level lost directions, the active limits
    with push J P tau - target <= -delta are set aside for this step and the hierarchy solved
    again (kept only if none of them then presses, push <= 0; else the first solve is done
    again). Returns the first limit slot and the joints fixed of the solve kept."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    ovl = ld(iw, blk + K.LM_O_VLEV)
    lost = 0
    for r in range(first, NG):
        lost += ld(iw, ovl + r * K.LV_W + K.LV_LOST)
    if lost == 0:
        return first, nfix
    _, oJP, _, _, _, otg, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    _, _, _, _, _, _, _, _, _, _, _, oPf, _ = _box_offsets(iw, n, nv)
    orows = ld(iw, blk + K.LM_O_ROWS)
    oact = ld(iw, blk + K.LM_I_ACT)
    okeep = ld(iw, blk + K.LM_I_WAS)  # (the pushes are done: its list is free)
    m = 0
    for r in range(na):
        i = ld(iw, oact + r)
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oJP + i * nv + c) * ld(fw, otau + c)
        if not acc - ld(fw, otg + i) <= -ld(fw, ld(iw, orows + i * K.LR_W + K.LR_F) + 5):
            st(iw, okeep + m, i)
            m += 1
    if m == na:
        return first, nfix
    otry = oPf + nv * nv  # (the pushes' buffer, free now)
    first2 = NG
    if m > 0:
        first2 = _gather(iw, fw, nv, n, okeep, m)
    else:
        for r in range(NG):
            st(iw, ovl + r * K.LV_W + K.LV_DIM, 0)
    _point(iw, 0, nlev + NG, K.VS_T)
    nfix2 = _bounded(iw, fw, nv, n, first2, otry)
    ok = True
    k = 0
    for r in range(na):
        i = ld(iw, oact + r)
        if k < m and ld(iw, okeep + k) == i:
            k += 1
            continue
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oJP + i * nv + c) * ld(fw, otry + c)
        if acc - ld(fw, otg + i) > 0.0:
            ok = False
    if ok:
        for c in range(nv):
            st(fw, otau + c, ld(fw, otry + c))
        return first2, nfix2
    first = _gather(iw, fw, nv, n, oact, na)
    _point(iw, 0, nlev + NG, K.VS_T)
    nfix = _bounded(iw, fw, nv, n, first, otau)
    return first, nfix


@njit(cache=True, error_model="numpy")
def limited_hierarchy(iw, fw, q, v, nv):  # pragma: no cover - compiled
    """LimitedController._solve_step (module docstring): tau at H_F_TAU, the levels' rank loss
    of the final solve in their rows, the limit channels. Returns a task status."""
    blk = ld(iw, H_LIMITS)
    n = ld(iw, blk + K.LM_N)
    nlev = ld(iw, H_NLEV)
    orows = ld(iw, blk + K.LM_O_ROWS)
    if ld(iw, H_FIRST) == 1:  # a new run (reset): every limit released
        for i in range(n):
            st(iw, orows + i * K.LR_W + K.LR_ACTIVE, 0)
    olo, ohi, _, _, _, otfree, _, _, _, oover, ored, _, _ = _box_offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    hierarchy(iw, fw, nv, oP, otfree)
    otau = ld(iw, H_F_TAU)
    ch = ld(iw, H_F_CH)
    na = 0
    if n > 0:
        status = _evaluate(iw, fw, q, v, nv, n)
        if status != TASK_OK:
            return status
    _box(iw, fw, nv, n)
    first = NG
    if n > 0:
        _disturbance(iw, fw, nv, n)
        na = _modes(iw, fw, nv, n)
        first = _gather(iw, fw, nv, n, ld(iw, blk + K.LM_I_ACT), na)
    inside = na == 0
    for c in range(nv):
        x = ld(fw, otfree + c)
        if not (x <= ld(fw, ohi + c) and x >= ld(fw, olo + c)):
            inside = False
    nfix = 0
    ovl = ld(iw, blk + K.LM_O_VLEV)
    if inside:
        for c in range(nv):
            st(fw, otau + c, ld(fw, otfree + c))
    else:
        _point(iw, 0, nlev + NG, K.VS_T)
        nfix = _bounded(iw, fw, nv, n, first, otau)
        if na > 0:
            first, nfix = _set_aside(iw, fw, nv, n, na, first, nfix, otau)
        for li in range(nlev):  # the final solve's rank report
            lrow = ld(iw, H_O_LEVELS) + li * K.LV_W
            vrow = ovl + (li + NG) * K.LV_W
            k = ld(iw, lrow + K.LV_DIM)
            st(iw, lrow + K.LV_LOST, ld(iw, vrow + K.LV_LOST))
            st(fw, ld(iw, lrow + K.LV_F_RATIO), ld(fw, ld(iw, vrow + K.LV_F_RATIO)))
            oa = ld(iw, lrow + K.LV_F_ASTORE)
            ob = ld(iw, vrow + K.LV_F_ASTORE)
            for i in range(k * k + 1):
                st(fw, oa + i, ld(fw, ob + i))
    st(fw, ch + ld(iw, blk + K.LM_CH_NACT), float(na))
    lost = 0
    if na > 0:  # the limit levels' rank loss, summed
        for r in range(first, NG):
            lost += ld(iw, ovl + r * K.LV_W + K.LV_LOST)
    st(fw, ch + ld(iw, blk + K.LM_CH_RANK), float(lost))
    st(fw, ch + ld(iw, blk + K.LM_CH_NBOUND), float(nfix))
    for c in range(nv):  # limit_loss: |J P (tau - tau_free)|
        st(fw, oover + c, ld(fw, otau + c) - ld(fw, otfree + c))
    for a in range(nv):
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oP + a * nv + c) * ld(fw, oover + c)
        st(fw, ored + a, acc)
    ocl = ld(iw, blk + K.LM_CH_LOSS)
    for li in range(nlev):
        lrow = ld(iw, H_O_LEVELS) + li * K.LV_W
        k = ld(iw, lrow + K.LV_DIM)
        oJ = ld(iw, lrow + K.LV_F_J)
        ss = 0.0
        for i in range(k):
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, oJ + i * nv + c) * ld(fw, ored + c)
            ss += acc * acc
        st(fw, ch + ld(iw, ocl + li), math.sqrt(ss))
    return TASK_OK


def limited_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a, b, c, d):  # pragma: no cover - compiled
    """:func:`limited_hierarchy` (nv ``a``) as a C block of the step kernel (:mod:`.parts`)."""
    iw = carray(iwp, niw)
    return limited_hierarchy(iw, carray(fwp, nfw), carray(qp, iw[H_NQ]), carray(vp, iw[H_NV]), a)
