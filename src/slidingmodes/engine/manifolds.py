"""Manifolds of the compiled step, one kernel per manifold kind.

:func:`eval_manifold` evaluates one manifold exactly as its Python class does, including its
per-run state and its channels:

* :class:`~slidingmodes.manifolds.tracking.TrackingManifold`: sigma = G e + e', drift
  G e' + J' v - x_ref'' (:func:`_tracking`);
* :class:`~slidingmodes.manifolds.interaction.InteractionManifold`: the compliance Gamma g, the
  force manifold sigma = x' + eta_F D_F (g - f_ref) on the force axes in contact, the
  free/contact switching rule and the sigma_{k-1} it reports at a switch (:func:`eval_interaction`);
* :class:`~slidingmodes.manifolds.force_limit.ForceLimitedTracking`: the position / force
  modes (the compiled shared mode rule, the overrun band with its predicted force, the
  reference-free speed of the force manifold) and the sigma_{k-1} of the active mode
  (:func:`_force_limit`);
* the bilateral couplings: :func:`~.couplings.eval_coupling`.

All start from :func:`_task_error` (the task map, the reference, e and e').
"""

from __future__ import annotations

from numba import carray, njit

from ..manifolds.mode_rule import hysteretic_mode
from .couplings import eval_coupling
from .kinematics import eval_reference, joint_task
from .layout import (
    F_DT,
    F_ERR_VALUE,
    H_ADDR_INTER,
    H_ADDR_TASK,
    H_ERR_TASK,
    H_F_CH,
    H_F_SC,
    H_NQ,
    H_NV,
    H_O_TASKS,
    H_O_TERMS,
    LV_F_DRIFT,
    LV_F_J,
    LV_F_OVR,
    LV_F_SIGMA,
    MK_FORCE_LIMIT,
    MK_POSITION_COUPLING,
    MK_TRACKING,
    MN_CH_CONTACT,
    MN_CH_E,
    MN_CH_FREF,
    MN_CH_G,
    MN_CH_REF,
    MN_DIM,
    MN_F_ADM,
    MN_F_COMPL,
    MN_F_FMAP,
    MN_F_G,
    MN_F_KS,
    MN_F_S,
    MN_F_SW,
    MN_FREF0,
    MN_HAS_EPREV,
    MN_HAS_KS,
    MN_HAS_LOST,
    MN_HAS_SFORCE,
    MN_HAS_SPOS,
    MN_I_FAXES,
    MN_KIND,
    MN_MODE,
    MN_NF,
    MN_NFREF,
    MN_NREF,
    MN_OVR_VALID,
    MN_RATE,
    MN_REF0,
    MN_ROW,
    MN_TASK,
    RATE_DIFFERENCE,
    T_JOINT,
    TASK_OK,
    TK_TYPE,
    TK_W,
)
from .memory import call_part, ld, st

#: the reference's mode rule, compiled once (one definition: manifolds.mode_rule); also the
#: limits' (engine/limited.py)
mode_rule = njit(cache=True, error_model="numpy", forceinline=True)(hysteretic_mode)


@njit(cache=True, error_model="numpy", inline="always")
def _task_error(iw, fw, mrow, t, q, v, nv, oJ, s):  # pragma: no cover - compiled
    """x, J (at oJ), J' v, r, r', r'', e, e' of a manifold (scratch at s, see MN_F_S), and the
    e_{k-1} update. Returns a task status. Inlined into its one caller, :func:`eval_manifold`
    (numba's IR inlining; LLVM had kept it a call): the PZT's manifold block 7-11 % faster
    (docs/performance.md, branch ``pzt``), the same operations."""
    k = ld(iw, mrow + MN_DIM)
    ox, ojd, orr, ord_, ordd = s, s + k, s + 2 * k, s + 3 * k, s + 4 * k
    oe, oed, oep = s + 5 * k, s + 6 * k, s + 7 * k
    sc = ld(iw, H_F_SC)
    trow = ld(iw, H_O_TASKS) + ld(iw, mrow + MN_TASK) * TK_W
    if ld(iw, trow + TK_TYPE) == T_JOINT:  # the common 1-DOF case without the general call
        joint_task(iw, fw, trow, q, nv, ox, oJ, ojd)
        status = TASK_OK
    else:  # eval_task, compiled on its own (kinematics.task_c)
        status = call_part(ld(iw, H_ADDR_TASK), iw, fw, q, v, v, t, trow, ox, oJ, ojd)
    if status != TASK_OK:
        st(iw, H_ERR_TASK, ld(iw, mrow + MN_TASK))
        st(fw, F_ERR_VALUE, ld(fw, sc))
        return status
    eval_reference(iw, fw, ld(iw, H_O_TERMS), ld(iw, mrow + MN_REF0), ld(iw, mrow + MN_NREF), t,
                   orr, ord_, ordd)
    dt = ld(fw, F_DT)
    diff = ld(iw, mrow + MN_RATE) == RATE_DIFFERENCE
    for i in range(k):
        st(fw, oe + i, ld(fw, ox + i) - ld(fw, orr + i))
    for i in range(k):
        if diff:
            if ld(iw, mrow + MN_HAS_EPREV) == 0:
                st(fw, oed + i, 0.0)
            else:
                st(fw, oed + i, (ld(fw, oe + i) - ld(fw, oep + i)) / dt)
        else:
            jv = 0.0
            rj = oJ + i * nv
            for c in range(nv):
                jv += ld(fw, rj + c) * v[c]
            st(fw, oed + i, jv - ld(fw, ord_ + i))
    for i in range(k):
        st(fw, oep + i, ld(fw, oe + i))
    st(iw, mrow + MN_HAS_EPREV, 1)
    return TASK_OK


@njit(cache=True, error_model="numpy", inline="always")
def _tracking(iw, fw, mrow, k, r0, s, osig, odr):  # pragma: no cover - compiled
    """TrackingManifold.evaluate after _task_error: sigma, drift, channels e and ref."""
    ojd, orr, ordd = s + k, s + 2 * k, s + 4 * k
    oe, oed = s + 5 * k, s + 6 * k
    og_ = ld(iw, mrow + MN_F_G)
    ch = ld(iw, H_F_CH)
    ce = ld(iw, mrow + MN_CH_E)
    cr = ld(iw, mrow + MN_CH_REF)
    for i in range(k):
        G = ld(fw, og_ + i)
        st(fw, osig + r0 + i, G * ld(fw, oe + i) + ld(fw, oed + i))
        st(fw, odr + r0 + i, G * ld(fw, oed + i) + ld(fw, ojd + i) - ld(fw, ordd + i))
    for i in range(k):
        st(fw, ch + ld(iw, ce + i), ld(fw, oe + i))
    for i in range(k):
        st(fw, ch + ld(iw, cr + i), ld(fw, orr + i))
    st(iw, mrow + MN_OVR_VALID, 0)


@njit(cache=True, error_model="numpy", inline="always")
def _force_limit(iw, fw, mrow, t, F, s, osig, odr, oovr):  # pragma: no cover - compiled
    """ForceLimitedTracking.evaluate (1-D) after _task_error: the mode logic with its
    hysteresis and overrun band, sigma and drift of the active mode, its sigma_{k-1}, the
    channels (the same operations in the same order as the reference)."""
    ox, ojd, orr, ord_, ordd = s, s + 1, s + 2, s + 3, s + 4
    oe, oed = s + 5, s + 6
    osp, osf, ospp, osfp = s + 9, s + 10, s + 11, s + 12
    ofr = s + 13  # F_r, F_r', F_r''
    r0 = ld(iw, mrow + MN_ROW)
    eval_reference(iw, fw, ld(iw, H_O_TERMS), ld(iw, mrow + MN_FREF0), ld(iw, mrow + MN_NFREF), t,
                   ofr, ofr + 1, ofr + 2)
    sw = ld(iw, mrow + MN_F_SW)
    kf = ld(fw, sw)
    dx = ld(fw, sw + 1)
    f = ld(F, 0)
    fr = ld(fw, ofr)
    x = ld(fw, ox)
    xr = ld(fw, orr)
    G = ld(fw, ld(iw, mrow + MN_F_G))
    e = ld(fw, oe)
    ed = ld(fw, oed)
    sigma_pos = G * e + ed
    orp = s + 8  # r_{k-1} (the slot g of the interaction manifold)
    if ld(iw, mrow + MN_RATE) == RATE_DIFFERENCE and ld(iw, mrow + MN_HAS_SFORCE) == 1:
        rate_r = (xr - ld(fw, orp)) / ld(fw, F_DT)
    else:
        rate_r = ld(fw, ord_)
    st(fw, orp, xr)
    sigma_force = ed + rate_r + kf * (f - fr)
    dfb = ld(fw, sw + 2)
    # the overrun band delta_F, on whatever the push and never released: the force is beyond
    # F_r + delta_F, or in contact and pushed it will be (the force manifold's prediction
    # F + x' / k, judged only while the reference pushes: noise on x' cannot re-enter)
    push = xr - x + ld(fw, ord_) / G
    overrun = f >= fr + dfb or (f > dfb and sigma_force >= kf * dfb and push >= -0.5 * dx)
    on = mode_rule(ld(iw, mrow + MN_MODE) == 1, f >= fr, push, dx) or overrun
    st(iw, mrow + MN_MODE, 1 if on else 0)
    if ld(iw, mrow + MN_MODE) == 1:
        st(fw, osig + r0, sigma_force)
        st(fw, odr + r0, -kf * ld(fw, ofr + 1))  # F_e' is unknown: left to the estimate
        st(iw, mrow + MN_OVR_VALID, ld(iw, mrow + MN_HAS_SFORCE))
        st(fw, oovr + r0, ld(fw, osfp))
    else:
        st(fw, osig + r0, sigma_pos)
        st(fw, odr + r0, G * ed + ld(fw, ojd) - ld(fw, ordd))
        st(iw, mrow + MN_OVR_VALID, ld(iw, mrow + MN_HAS_SPOS))
        st(fw, oovr + r0, ld(fw, ospp))
    st(fw, osp, sigma_pos)
    st(fw, osf, sigma_force)
    st(fw, ospp, sigma_pos)
    st(iw, mrow + MN_HAS_SPOS, 1)
    st(fw, osfp, sigma_force)
    st(iw, mrow + MN_HAS_SFORCE, 1)
    ch = ld(iw, H_F_CH)
    st(fw, ch + ld(iw, mrow + MN_CH_CONTACT), float(ld(iw, mrow + MN_MODE)))
    st(fw, ch + ld(iw, ld(iw, mrow + MN_CH_E)), e)
    st(fw, ch + ld(iw, ld(iw, mrow + MN_CH_G)), f - fr)
    st(fw, ch + ld(iw, ld(iw, mrow + MN_CH_FREF)), fr)


@njit(cache=True, error_model="numpy", inline="always")
def _interaction_mode(iw, fw, mrow, t, og, ofr, nf):  # pragma: no cover - compiled
    """InteractionManifold._update_mode: the free/contact switch on the force axes."""
    fa = ld(iw, mrow + MN_I_FAXES)
    sw = ld(iw, mrow + MN_F_SW)
    f_on = ld(fw, sw)
    f_off = ld(fw, sw + 1)
    lost_time = ld(fw, sw + 2)
    ols = ofr + 3 * nf
    if ld(iw, mrow + MN_MODE) == 0:
        on = False
        pos = False
        for j in range(nf):
            if ld(fw, og + ld(iw, fa + j)) >= f_on:
                on = True
            if ld(fw, ofr + j) > 0:
                pos = True
        if on and pos:
            st(iw, mrow + MN_MODE, 1)
            st(iw, mrow + MN_HAS_LOST, 0)
        return
    release = True
    for j in range(nf):
        if not (ld(fw, ofr + j) <= 0):
            release = False
    if release:
        st(iw, mrow + MN_MODE, 0)
        return
    lost = True
    for j in range(nf):
        if not (ld(fw, og + ld(iw, fa + j)) <= f_off):
            lost = False
    if lost:
        if ld(iw, mrow + MN_HAS_LOST) == 0:
            st(iw, mrow + MN_HAS_LOST, 1)
            st(fw, ols, t)
        if t - ld(fw, ols) >= lost_time:
            st(iw, mrow + MN_MODE, 0)
            st(iw, mrow + MN_HAS_LOST, 0)
    else:
        st(iw, mrow + MN_HAS_LOST, 0)


@njit(cache=True, error_model="numpy", inline="always")
def _interaction_force(iw, fw, mrow, t, k, r0, s, osig, odr, oovr):  # pragma: no cover
    """The force axes of an InteractionManifold with a force reference: the mode, the force
    manifold and, in contact, its sigma, drift and sigma_{k-1}. Returns the override flag."""
    ojd, ord_ = s + k, s + 3 * k
    oed, og = s + 6 * k, s + 8 * k
    osp, osf, osfp = s + 9 * k, s + 10 * k, s + 12 * k
    nf = ld(iw, mrow + MN_NF)
    ofr = s + 13 * k
    ofrd = ofr + nf
    eval_reference(iw, fw, ld(iw, H_O_TERMS), ld(iw, mrow + MN_FREF0), ld(iw, mrow + MN_NFREF), t,
                   ofr, ofrd, ofr + 2 * nf)
    _interaction_mode(iw, fw, mrow, t, og, ofr, nf)
    fa = ld(iw, mrow + MN_I_FAXES)
    oks = ld(iw, mrow + MN_F_KS)
    has_ks = ld(iw, mrow + MN_HAS_KS) == 1
    oadm = ld(iw, mrow + MN_F_ADM)
    for i in range(k):
        st(fw, osf + i, ld(fw, osp + i))
    for j in range(nf):
        a = ld(iw, fa + j)
        xdot = ld(fw, oed + a) + ld(fw, ord_ + a)
        st(fw, osf + a, xdot + ld(fw, oadm + j) * (ld(fw, og + a) - ld(fw, ofr + j)))
    valid = ld(iw, mrow + MN_HAS_SPOS)
    if ld(iw, mrow + MN_MODE) == 1:
        for i in range(k):
            st(fw, osig + r0 + i, ld(fw, osf + i))
        for j in range(nf):
            a = ld(iw, fa + j)
            fd = ld(fw, ojd + a) - ld(fw, oadm + j) * ld(fw, ofrd + j)
            if has_ks:
                xdot = ld(fw, oed + a) + ld(fw, ord_ + a)
                rate = ld(fw, oks + a) * xdot if ld(fw, og + a) > 0 else 0.0
                fd = fd + ld(fw, oadm + j) * rate
            st(fw, odr + r0 + a, fd)
        valid = ld(iw, mrow + MN_HAS_SFORCE)
        for i in range(k):
            st(fw, oovr + r0 + i, ld(fw, osfp + i))
    for i in range(k):
        st(fw, osfp + i, ld(fw, osf + i))
    st(iw, mrow + MN_HAS_SFORCE, 1)
    ch = ld(iw, H_F_CH)
    cf = ld(iw, mrow + MN_CH_FREF)
    for j in range(nf):
        st(fw, ch + ld(iw, cf + j), ld(fw, ofr + j))
    st(fw, ch + ld(iw, mrow + MN_CH_CONTACT), float(ld(iw, mrow + MN_MODE)))
    return valid


def eval_interaction(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, mrow, osig, odr,
                     oovr):  # pragma: no cover - compiled
    """InteractionManifold.evaluate after _task_error (see module docstring) of the manifold at
    row ``mrow`` (sigma at ``osig``, drift ``odr``, sigma_{k-1} ``oovr``): the C block
    ``interaction`` (:func:`~.memory.call_part`).

    Compiled only as its C block (:mod:`.parts`): a jitted body under a C wrapper went through
    LLVM twice (its own library, then linked into the wrapper's).
    """
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    F = carray(Fp, nF)
    k, r0, s = iw[mrow + MN_DIM], iw[mrow + MN_ROW], iw[mrow + MN_F_S]
    ojd, orr, ord_, ordd = s + k, s + 2 * k, s + 3 * k, s + 4 * k
    oe, oed, og = s + 5 * k, s + 6 * k, s + 8 * k
    osp, ospp = s + 9 * k, s + 11 * k
    og_ = ld(iw, mrow + MN_F_G)
    fm = ld(iw, mrow + MN_F_FMAP)
    oc = ld(iw, mrow + MN_F_COMPL)
    oks = ld(iw, mrow + MN_F_KS)
    has_ks = ld(iw, mrow + MN_HAS_KS) == 1
    for i in range(k):
        st(fw, og + i, ld(fw, fm + 3 * i) * ld(F, 0) + ld(fw, fm + 3 * i + 1) * ld(F, 1)
           + ld(fw, fm + 3 * i + 2) * ld(F, 2))
    for i in range(k):
        G = ld(fw, og_ + i)
        st(fw, osp + i, G * ld(fw, oe + i) + ld(fw, oed + i) + ld(fw, oc + i) * ld(fw, og + i))
        d = G * ld(fw, oed + i) + ld(fw, ojd + i) - ld(fw, ordd + i)
        if has_ks:
            xdot = ld(fw, oed + i) + ld(fw, ord_ + i)
            rate = ld(fw, oks + i) * xdot if ld(fw, og + i) > 0 else 0.0
            d = d + ld(fw, oc + i) * rate
        st(fw, odr + r0 + i, d)
        st(fw, osig + r0 + i, ld(fw, osp + i))
    ch = ld(iw, H_F_CH)
    ce = ld(iw, mrow + MN_CH_E)
    cr = ld(iw, mrow + MN_CH_REF)
    cg = ld(iw, mrow + MN_CH_G)
    for i in range(k):
        st(fw, ch + ld(iw, ce + i), ld(fw, oe + i))
    for i in range(k):
        st(fw, ch + ld(iw, cr + i), ld(fw, orr + i))
    for i in range(k):
        st(fw, ch + ld(iw, cg + i), ld(fw, og + i))
    valid = ld(iw, mrow + MN_HAS_SPOS)
    for i in range(k):
        st(fw, oovr + r0 + i, ld(fw, ospp + i))
    if ld(iw, mrow + MN_NF) > 0:
        valid = _interaction_force(iw, fw, mrow, t, k, r0, s, osig, odr, oovr)
    for i in range(k):
        st(fw, ospp + i, ld(fw, osp + i))
    st(iw, mrow + MN_HAS_SPOS, 1)
    st(iw, mrow + MN_OVR_VALID, valid)
    return 0


def eval_manifold(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, mrow, lrow, c_, d_):  # pragma: no cover
    """The manifold at row ``mrow`` of the level at row ``lrow`` into rows MN_ROW.. of its
    level's sigma, J (rows of nv) and drift; the sigma_{k-1} it gives (interaction and
    force-limited manifolds) into the level's override, flagged by MN_OVR_VALID. Returns a task
    status. Compiled only as a C function (:mod:`.parts`, always bound), called by address from
    the step kernel's ``_levels``: its code goes through LLVM once, not in every level above."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = iw[H_NV]
    q = carray(qp, iw[H_NQ])
    v = carray(vp, nv)
    F = carray(Fp, nF)
    oJl = ld(iw, lrow + LV_F_J)
    osig = ld(iw, lrow + LV_F_SIGMA)
    odr = ld(iw, lrow + LV_F_DRIFT)
    oovr = ld(iw, lrow + LV_F_OVR)
    k = ld(iw, mrow + MN_DIM)
    r0 = ld(iw, mrow + MN_ROW)
    kind = ld(iw, mrow + MN_KIND)
    if kind >= MK_POSITION_COUPLING:  # the bilateral couplings: a row over q, no task map
        eval_coupling(iw, fw, mrow, kind, q, v, F, nv, oJl + r0 * nv, r0, osig, odr)
        return TASK_OK
    s = ld(iw, mrow + MN_F_S)
    status = _task_error(iw, fw, mrow, t, q, v, nv, oJl + r0 * nv, s)
    if status != TASK_OK:
        return status
    if kind == MK_TRACKING:
        _tracking(iw, fw, mrow, k, r0, s, osig, odr)
    elif kind == MK_FORCE_LIMIT:
        _force_limit(iw, fw, mrow, t, F, s, osig, odr, oovr)
    else:  # eval_interaction, compiled on its own (parts)
        call_part(ld(iw, H_ADDR_INTER), iw, fw, q, v, F, t, mrow, osig, odr, oovr)
    return TASK_OK


