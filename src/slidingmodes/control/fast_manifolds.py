"""Manifolds and reaching laws of the compiled step.

:func:`eval_manifold` evaluates one manifold exactly as its Python class does
(:class:`~slidingmodes.manifolds.tracking.TrackingManifold`: sigma = G e + e', drift
G e' + J' v - x_ref''; :class:`~slidingmodes.manifolds.interaction.InteractionManifold`: the
compliance Gamma g, the force manifold sigma = x' + eta_F D_F (g - f_ref) on the force axes in
contact, the free/contact switching rule and the sigma_{k-1} it reports at a switch), including
its per-run state and its channels. :func:`reaching_law` is Psi(sigma) of
:mod:`slidingmodes.control.reaching` (linear, relay, boundary-layer relay, finite time).
"""

from __future__ import annotations

from numba import njit

from .fast_kinematics import eval_reference, eval_task
from .fast_layout import (
    F_DT,
    F_ERR_VALUE,
    H_ERR_TASK,
    H_F_CH,
    H_F_SC,
    H_O_FRAMES,
    H_O_TASKS,
    H_O_TERMS,
    LAW_BOUNDARY,
    LAW_LINEAR,
    LAW_RELAY,
    LV_F_LAW,
    LV_LAW,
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
    TASK_OK,
    TK_W,
)
from .fast_memory import ld, st


@njit(cache=True, error_model="numpy")
def eval_manifold(iw, fw, mrow, t, q, v, F, nv, oJl, osig, odr, oovr):  # pragma: no cover
    """One manifold into rows MN_ROW.. of its level's sigma (osig), J (oJl, rows of nv) and
    drift (odr); the sigma_{k-1} it gives (interaction manifolds) into oovr. Returns a status."""
    k = ld(iw, mrow + MN_DIM)
    r0 = ld(iw, mrow + MN_ROW)
    s = ld(iw, mrow + MN_F_S)
    ox, ojd, orr, ord_, ordd = s, s + k, s + 2 * k, s + 3 * k, s + 4 * k
    oe, oed, oep, og = s + 5 * k, s + 6 * k, s + 7 * k, s + 8 * k
    osp, osf, ospp, osfp = s + 9 * k, s + 10 * k, s + 11 * k, s + 12 * k
    sc = ld(iw, H_F_SC)
    trow = ld(iw, H_O_TASKS) + ld(iw, mrow + MN_TASK) * TK_W
    oJ = oJl + r0 * nv
    status = eval_task(iw, fw, trow, ld(iw, H_O_FRAMES), q, v, nv, ox, oJ, ojd, sc)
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
    og_ = ld(iw, mrow + MN_F_G)
    ch = ld(iw, H_F_CH)
    ce = ld(iw, mrow + MN_CH_E)
    cr = ld(iw, mrow + MN_CH_REF)
    if ld(iw, mrow + MN_KIND) == MK_TRACKING:
        for i in range(k):
            G = ld(fw, og_ + i)
            st(fw, osig + r0 + i, G * ld(fw, oe + i) + ld(fw, oed + i))
            st(fw, odr + r0 + i, G * ld(fw, oed + i) + ld(fw, ojd + i) - ld(fw, ordd + i))
        for i in range(k):
            st(fw, ch + ld(iw, ce + i), ld(fw, oe + i))
        for i in range(k):
            st(fw, ch + ld(iw, cr + i), ld(fw, orr + i))
        st(iw, mrow + MN_OVR_VALID, 0)
        return TASK_OK
    # ---- interaction manifold (manifolds.interaction.InteractionManifold.evaluate) ----------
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
    nf = ld(iw, mrow + MN_NF)
    if nf > 0:
        of = s + 13 * k
        ofr, ofrd, ofrdd = of, of + nf, of + 2 * nf
        ols = of + 3 * nf
        eval_reference(iw, fw, ld(iw, H_O_TERMS), ld(iw, mrow + MN_FREF0), ld(iw, mrow + MN_NFREF), t,
                       ofr, ofrd, ofrdd)
        fa = ld(iw, mrow + MN_I_FAXES)
        sw = ld(iw, mrow + MN_F_SW)
        f_on = ld(fw, sw)
        f_off = ld(fw, sw + 1)
        lost_time = ld(fw, sw + 2)
        # _update_mode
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
        else:
            release = True
            for j in range(nf):
                if not (ld(fw, ofr + j) <= 0):
                    release = False
            if release:
                st(iw, mrow + MN_MODE, 0)
            else:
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
        oadm = ld(iw, mrow + MN_F_ADM)
        for i in range(k):
            st(fw, osf + i, ld(fw, osp + i))
        for j in range(nf):
            a = ld(iw, fa + j)
            xdot = ld(fw, oed + a) + ld(fw, ord_ + a)
            st(fw, osf + a, xdot + ld(fw, oadm + j) * (ld(fw, og + a) - ld(fw, ofr + j)))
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
        cf = ld(iw, mrow + MN_CH_FREF)
        for j in range(nf):
            st(fw, ch + ld(iw, cf + j), ld(fw, ofr + j))
        st(fw, ch + ld(iw, mrow + MN_CH_CONTACT), float(ld(iw, mrow + MN_MODE)))
    for i in range(k):
        st(fw, ospp + i, ld(fw, osp + i))
    st(iw, mrow + MN_HAS_SPOS, 1)
    st(iw, mrow + MN_OVR_VALID, valid)
    return TASK_OK


@njit(cache=True, error_model="numpy")
def reaching_law(iw, fw, lrow, k, osig, opsi):  # pragma: no cover - compiled
    """Psi(sigma) of the level's reaching law (control.reaching) at opsi."""
    kind = ld(iw, lrow + LV_LAW)
    p = ld(iw, lrow + LV_F_LAW)
    if kind == LAW_LINEAR:
        for i in range(k):
            st(fw, opsi + i, ld(fw, p + i) * ld(fw, osig + i))
    elif kind == LAW_RELAY:
        for i in range(k):
            s = ld(fw, osig + i)
            sg = 1.0 if s > 0 else (-1.0 if s < 0 else (0.0 if s == 0 else s))
            st(fw, opsi + i, ld(fw, p + i) * sg)
    elif kind == LAW_BOUNDARY:
        for i in range(k):
            x = ld(fw, osig + i) / ld(fw, p + k + i)
            if x < -1.0:
                x = -1.0
            elif x > 1.0:
                x = 1.0
            st(fw, opsi + i, ld(fw, p + i) * x)
    else:
        ss = 0.0
        for i in range(k):
            ss += ld(fw, osig + i) * ld(fw, osig + i)
        if ss == 0.0:
            for i in range(k):
                st(fw, opsi + i, 0.0)
        else:
            vv = 0.5 * ss
            coef = ld(fw, p) * vv ** ld(fw, p + 1) / ss
            for i in range(k):
                st(fw, opsi + i, coef * ld(fw, osig + i))
