"""The compiled step of a :class:`~slidingmodes.control.limited.LimitedController` (issue 11).

:func:`limited_c` replaces the step kernel's :func:`~.hierarchy.hierarchy` call when the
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
the tolerances swapped for the call). The rank loss reported is the final solve's. The box and
the solve inside it (``solve_bounded``, its scaled path) are :mod:`.limited_box`; the set-aside
rule (``LimitedController._set_aside``) is :func:`_set_aside` here.

Counters and constants that reach a jitted callee are ``np.int64(0)`` (a run-time int64, as in
:mod:`.limited_box`): a counter starting at a literal ``0`` (``m = 0; m += 1``), or a literal
argument, made numba compile ``_push_of``, ``_gather`` and ``point_rows`` a second time, for
``Literal[int](0)`` (``int(0)`` would do as well, but ruff's UP018 rewrites it to ``0``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from . import layout as K
from .estimators import rows_disturbance
from .hierarchy import hierarchy
from .jit_options import CALLEE
from .kinematics import eval_task, joint_task
from .layout import (
    EST_DOB,
    EST_EXACT,
    F_ERR_VALUE,
    H_ERR_TASK,
    H_EST,
    H_F_CH,
    H_F_DOB,
    H_F_N,
    H_F_P,
    H_F_SC,
    H_F_TAU,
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
from .limited_box import (
    NG,
    box_offsets,
    in_box,
    point_rows,
    torque_box,
)
from .manifolds import mode_rule
from .memory import ld, st

#: a limit row's float slots (after K.LR_F) of UnilateralLimit.reach, .priority and .inset
#: (encode_limits)
REACH = 10
PRIORITY = 11
INSET = 12



def float_count(n: int, nv: int) -> int:
    """Floats of the limit block at ``K.LM_F`` (n limits, nv joints): :func:`_offsets`."""
    return 4 * n * nv + 10 * n + 13 * nv + 2 * nv * nv


@njit(cache=True, error_model="numpy", **CALLEE)
def _offsets(iw, n, nv):  # pragma: no cover - compiled
    """fw offsets of the limit rows' J, J P, sigma, drift, d, target, the pushes (final, free,
    now, one), and the gathered active rows' J, J P and target."""
    o = ld(iw, ld(iw, H_LIMITS) + K.LM_F)
    m = 2 * n * nv
    return (o, o + n * nv, o + m, o + m + n, o + m + 2 * n, o + m + 3 * n, o + m + 4 * n,
            o + m + 5 * n, o + m + 6 * n, o + m + 7 * n, o + m + 8 * n, o + m + 8 * n + n * nv,
            o + 2 * m + 8 * n)


@njit(cache=True, error_model="numpy", inline="always")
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


@njit(cache=True, error_model="numpy", inline="always")
def _disturbance(iw, fw, nv, n):  # pragma: no cover - compiled
    """d of every limit row (the estimator's level_disturbance, the limits stacked as one set
    of level terms) and its target -d - D sigma."""
    blk = ld(iw, H_LIMITS)
    _, oJP, osig, odr, od, otg, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    est = ld(iw, H_EST)
    if est == EST_EXACT or est == EST_DOB:  # -J P n + drift, or -J P tau_dis + drift
        ox = ld(iw, H_F_N) if est == EST_EXACT else ld(iw, H_F_DOB) + 3 * nv
        rows_disturbance(fw, oJP, ox, odr, od, n, nv)
    else:  # no estimate (LimitedController accepts no other estimator)
        for i in range(n):
            st(fw, od + i, 0.0)
    for i in range(n):
        lrow = ld(iw, blk + K.LM_O_ROWS) + i * K.LR_W
        D = ld(fw, ld(iw, lrow + K.LR_F) + 3)
        st(fw, otg + i, -ld(fw, od + i) - D * ld(fw, osig + i))


@njit(cache=True, error_model="numpy", **CALLEE)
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


@njit(cache=True, error_model="numpy", **CALLEE)
def _push_of(iw, fw, nv, n, oact, na, oout):  # pragma: no cover - compiled
    """push = sigma' + D sigma of every limit under the motion with the limits
    ``iw[oact:oact + na]`` on top, inside the torque box (LimitedController._limit_rows.push_of),
    at oout."""
    blk = ld(iw, H_LIMITS)
    nlev = ld(iw, H_NLEV)
    _, oJP, osig, _, od, _, _, _, _, _, _, _, _ = _offsets(iw, n, nv)
    olo, ohi, _, _, _, otfree, _, _, _, _, _, oPf, _ = box_offsets(iw, n, nv)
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
        point_rows(iw, np.int64(0), nlev + NG, K.VS_T)
        otau = oPf + nv * nv  # (nv floats between P_f and P_f^-1)
        in_box(iw, fw, nv, first, otau)
    for i in range(n):
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oJP + i * nv + c) * ld(fw, otau + c)
        lrow = ld(iw, blk + K.LM_O_ROWS) + i * K.LR_W
        D = ld(fw, ld(iw, lrow + K.LR_F) + 3)
        st(fw, oout + i, acc + ld(fw, od + i) + D * ld(fw, osig + i))


@njit(cache=True, error_model="numpy", inline="always")
def _modes(iw, fw, nv, n):  # pragma: no cover - compiled
    """The mode rule of every limit (pushes as LimitedController._limit_rows); the active
    limits listed at K.LM_I_ACT. Returns their number."""
    blk = ld(iw, H_LIMITS)
    _, _, _, _, _, _, opush, ofree, onow, oone, _, _, _ = _offsets(iw, n, nv)
    orows = ld(iw, blk + K.LM_O_ROWS)
    oact = ld(iw, blk + K.LM_I_ACT)
    owas = ld(iw, blk + K.LM_I_WAS)
    nw = np.int64(0)
    for i in range(n):
        if ld(iw, orows + i * K.LR_W + K.LR_ACTIVE) == 1:
            st(iw, owas + nw, i)
            nw += 1
    _push_of(iw, fw, nv, n, owas, np.int64(0), ofree)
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
                m = np.int64(0)
                for u in range(nw):
                    if u != w:
                        st(iw, oact + m, ld(iw, owas + u))
                        m += 1
                _push_of(iw, fw, nv, n, oact, m, oone)
                st(fw, opush + i, ld(fw, oone + i))
    ch = ld(iw, H_F_CH)
    na = np.int64(0)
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
    # a release judged again under the motion applied where this step released another limit
    # or entered one (LimitedController._limit_rows): not moved away (push > -delta), it stays
    nrel = 0
    for w in range(nw):
        if ld(iw, orows + ld(iw, owas + w) * K.LR_W + K.LR_ACTIVE) == 0:
            nrel += 1
    if nrel > 0 and (na - (nw - nrel) > 0 or nrel > 1):
        _push_of(iw, fw, nv, n, oact, na, oone)
        for w in range(nw):
            i = ld(iw, owas + w)
            lrow = orows + i * K.LR_W
            if ld(iw, lrow + K.LR_ACTIVE) == 0 and ld(fw, oone + i) > -ld(fw, ld(iw, lrow + K.LR_F) + 5):
                st(iw, lrow + K.LR_ACTIVE, 1)
                st(fw, ch + ld(iw, lrow + K.LR_CH_ACT), 1.0)
        na = np.int64(0)
        for i in range(n):
            if ld(iw, orows + i * K.LR_W + K.LR_ACTIVE) == 1:
                st(iw, oact + na, i)
                na += 1
    return na


@njit(cache=True, error_model="numpy", inline="always")
def _set_aside(iw, fw, nv, n, na, first, nfix, otau):  # pragma: no cover - compiled
    """LimitedController._set_aside: where a limit level lost directions, the active limits
    with push J P tau - target <= -delta are set aside for this step and the hierarchy solved
    again (kept only if none of them then presses, push <= 0, and it presses no released,
    reached limit the first solve did not, push >= -delta / 2; else the first solve is done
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
    _, _, _, _, _, _, _, _, _, _, _, oPf, _ = box_offsets(iw, n, nv)
    orows = ld(iw, blk + K.LM_O_ROWS)
    oact = ld(iw, blk + K.LM_I_ACT)
    okeep = ld(iw, blk + K.LM_I_WAS)  # (the pushes are done: its list is free)
    m = np.int64(0)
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
    point_rows(iw, np.int64(0), nlev + NG, K.VS_T)
    nfix2 = in_box(iw, fw, nv, first2, otry)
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
    for i in range(n):  # nor a released limit the first solve did not press (its entry rule)
        lrow = orows + i * K.LR_W
        if not ok or ld(iw, lrow + K.LR_ACTIVE) == 1:
            continue
        pf = ld(iw, lrow + K.LR_F)
        e, sigma, act = ld(fw, pf + 8), ld(fw, pf + 9), ld(fw, pf + 4)
        if ld(iw, lrow + K.LR_KIND) == 1:
            reached = sigma >= -act
        else:
            reached = sigma >= -ld(fw, pf + REACH) and e >= -act
        if not reached:
            continue
        a1 = 0.0
        a2 = 0.0
        for c in range(nv):
            a1 += ld(fw, oJP + i * nv + c) * ld(fw, otau + c)
            a2 += ld(fw, oJP + i * nv + c) * ld(fw, otry + c)
        half = -0.5 * ld(fw, pf + 5)
        if a2 - ld(fw, otg + i) >= half and a1 - ld(fw, otg + i) < half:
            ok = False
    if ok:
        for c in range(nv):
            st(fw, otau + c, ld(fw, otry + c))
        return first2, nfix2
    first = _gather(iw, fw, nv, n, oact, na)
    point_rows(iw, np.int64(0), nlev + NG, K.VS_T)
    nfix = in_box(iw, fw, nv, first, otau)
    return first, nfix


def limited_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, nv, mode, box_first, box_out):  # pragma: no cover
    """The C block ``limited`` (:mod:`.parts`) of the step kernel: LimitedController._solve_step
    (module docstring) for ``nv`` joints: tau at H_F_TAU, the levels' rank loss of the final
    solve in their rows, the limit channels; returns a task status. Its steps call
    the bounded solve :func:`~.limited_box.box_c` by address (:func:`~.limited_box.in_box`: the
    ``limited_box`` block, a library of its own compiled beside this one), so that its code is
    not linked into each of them. ``mode``, ``box_first``, ``box_out``: the blocks' common
    signature, unused here (the step kernel passes 0).

    The block's body is this C function itself (no jitted body under it: its code goes through
    LLVM once), and its steps with one caller (``_evaluate``, ``_disturbance``, ``_modes``,
    ``_set_aside``; :mod:`.limited_box`'s ``torque_box`` and ``_scaled``) are inlined into it or
    into :func:`~.limited_box.box_c` (numba's ``inline="always"``): each jitted callee is
    a library of its own whose code numba links, optimizes and turns into machine code again in
    every caller above it."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    blk = ld(iw, H_LIMITS)
    q = carray(qp, ld(iw, H_NQ))
    v = carray(vp, ld(iw, H_NV))
    n = ld(iw, blk + K.LM_N)
    nlev = ld(iw, H_NLEV)
    orows = ld(iw, blk + K.LM_O_ROWS)
    if ld(iw, H_FIRST) == 1:  # a new run (reset): every limit released
        for i in range(n):
            st(iw, orows + i * K.LR_W + K.LR_ACTIVE, 0)
    olo, ohi, _, _, _, otfree, _, _, _, oover, ored, _, _ = box_offsets(iw, n, nv)
    oP = ld(iw, H_F_P)
    hierarchy(iw, fw, nv, oP, otfree)
    otau = ld(iw, H_F_TAU)
    ch = ld(iw, H_F_CH)
    na = 0
    if n > 0:
        status = _evaluate(iw, fw, q, v, nv, n)
        if status != TASK_OK:
            return status
    torque_box(iw, fw, nv, n)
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
        point_rows(iw, np.int64(0), nlev + NG, K.VS_T)
        nfix = in_box(iw, fw, nv, first, otau)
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
