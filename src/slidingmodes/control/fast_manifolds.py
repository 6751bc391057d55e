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


@njit(cache=True)
def eval_manifold(iw, fw, mrow, t, q, v, F, nv, oJl, osig, odr, oovr):  # pragma: no cover
    """One manifold into rows MN_ROW.. of its level's sigma (osig), J (oJl, rows of nv) and
    drift (odr); the sigma_{k-1} it gives (interaction manifolds) into oovr. Returns a status."""
    k = iw[mrow + MN_DIM]
    r0 = iw[mrow + MN_ROW]
    s = iw[mrow + MN_F_S]
    ox, ojd, orr, ord_, ordd = s, s + k, s + 2 * k, s + 3 * k, s + 4 * k
    oe, oed, oep, og = s + 5 * k, s + 6 * k, s + 7 * k, s + 8 * k
    osp, osf, ospp, osfp = s + 9 * k, s + 10 * k, s + 11 * k, s + 12 * k
    sc = iw[H_F_SC]
    trow = iw[H_O_TASKS] + iw[mrow + MN_TASK] * TK_W
    oJ = oJl + r0 * nv
    st = eval_task(iw, fw, trow, iw[H_O_FRAMES], q, v, nv, ox, oJ, ojd, sc)
    if st != TASK_OK:
        iw[H_ERR_TASK] = iw[mrow + MN_TASK]
        fw[F_ERR_VALUE] = fw[sc]
        return st
    eval_reference(iw, fw, iw[H_O_TERMS], iw[mrow + MN_REF0], iw[mrow + MN_NREF], t,
                   orr, ord_, ordd)
    dt = fw[F_DT]
    diff = iw[mrow + MN_RATE] == RATE_DIFFERENCE
    for i in range(k):
        fw[oe + i] = fw[ox + i] - fw[orr + i]
    for i in range(k):
        if diff:
            if iw[mrow + MN_HAS_EPREV] == 0:
                fw[oed + i] = 0.0
            else:
                fw[oed + i] = (fw[oe + i] - fw[oep + i]) / dt
        else:
            jv = 0.0
            rj = oJ + i * nv
            for c in range(nv):
                jv += fw[rj + c] * v[c]
            fw[oed + i] = jv - fw[ord_ + i]
    for i in range(k):
        fw[oep + i] = fw[oe + i]
    iw[mrow + MN_HAS_EPREV] = 1
    og_ = iw[mrow + MN_F_G]
    ch = iw[H_F_CH]
    ce = iw[mrow + MN_CH_E]
    cr = iw[mrow + MN_CH_REF]
    if iw[mrow + MN_KIND] == MK_TRACKING:
        for i in range(k):
            G = fw[og_ + i]
            fw[osig + r0 + i] = G * fw[oe + i] + fw[oed + i]
            fw[odr + r0 + i] = G * fw[oed + i] + fw[ojd + i] - fw[ordd + i]
        for i in range(k):
            fw[ch + iw[ce + i]] = fw[oe + i]
        for i in range(k):
            fw[ch + iw[cr + i]] = fw[orr + i]
        iw[mrow + MN_OVR_VALID] = 0
        return TASK_OK
    # ---- interaction manifold (manifolds.interaction.InteractionManifold.evaluate) ----------
    fm = iw[mrow + MN_F_FMAP]
    oc = iw[mrow + MN_F_COMPL]
    oks = iw[mrow + MN_F_KS]
    has_ks = iw[mrow + MN_HAS_KS] == 1
    for i in range(k):
        fw[og + i] = fw[fm + 3 * i] * F[0] + fw[fm + 3 * i + 1] * F[1] + fw[fm + 3 * i + 2] * F[2]
    for i in range(k):
        G = fw[og_ + i]
        fw[osp + i] = G * fw[oe + i] + fw[oed + i] + fw[oc + i] * fw[og + i]
        d = G * fw[oed + i] + fw[ojd + i] - fw[ordd + i]
        if has_ks:
            xdot = fw[oed + i] + fw[ord_ + i]
            rate = fw[oks + i] * xdot if fw[og + i] > 0 else 0.0
            d = d + fw[oc + i] * rate
        fw[odr + r0 + i] = d
        fw[osig + r0 + i] = fw[osp + i]
    cg = iw[mrow + MN_CH_G]
    for i in range(k):
        fw[ch + iw[ce + i]] = fw[oe + i]
    for i in range(k):
        fw[ch + iw[cr + i]] = fw[orr + i]
    for i in range(k):
        fw[ch + iw[cg + i]] = fw[og + i]
    valid = iw[mrow + MN_HAS_SPOS]
    for i in range(k):
        fw[oovr + r0 + i] = fw[ospp + i]
    nf = iw[mrow + MN_NF]
    if nf > 0:
        of = s + 13 * k
        ofr, ofrd, ofrdd = of, of + nf, of + 2 * nf
        ols = of + 3 * nf
        eval_reference(iw, fw, iw[H_O_TERMS], iw[mrow + MN_FREF0], iw[mrow + MN_NFREF], t,
                       ofr, ofrd, ofrdd)
        fa = iw[mrow + MN_I_FAXES]
        sw = iw[mrow + MN_F_SW]
        f_on = fw[sw]
        f_off = fw[sw + 1]
        lost_time = fw[sw + 2]
        # _update_mode
        if iw[mrow + MN_MODE] == 0:
            on = False
            pos = False
            for j in range(nf):
                if fw[og + iw[fa + j]] >= f_on:
                    on = True
                if fw[ofr + j] > 0:
                    pos = True
            if on and pos:
                iw[mrow + MN_MODE] = 1
                iw[mrow + MN_HAS_LOST] = 0
        else:
            release = True
            for j in range(nf):
                if not (fw[ofr + j] <= 0):
                    release = False
            if release:
                iw[mrow + MN_MODE] = 0
            else:
                lost = True
                for j in range(nf):
                    if not (fw[og + iw[fa + j]] <= f_off):
                        lost = False
                if lost:
                    if iw[mrow + MN_HAS_LOST] == 0:
                        iw[mrow + MN_HAS_LOST] = 1
                        fw[ols] = t
                    if t - fw[ols] >= lost_time:
                        iw[mrow + MN_MODE] = 0
                        iw[mrow + MN_HAS_LOST] = 0
                else:
                    iw[mrow + MN_HAS_LOST] = 0
        oadm = iw[mrow + MN_F_ADM]
        for i in range(k):
            fw[osf + i] = fw[osp + i]
        for j in range(nf):
            a = iw[fa + j]
            xdot = fw[oed + a] + fw[ord_ + a]
            fw[osf + a] = xdot + fw[oadm + j] * (fw[og + a] - fw[ofr + j])
        if iw[mrow + MN_MODE] == 1:
            for i in range(k):
                fw[osig + r0 + i] = fw[osf + i]
            for j in range(nf):
                a = iw[fa + j]
                fd = fw[ojd + a] - fw[oadm + j] * fw[ofrd + j]
                if has_ks:
                    xdot = fw[oed + a] + fw[ord_ + a]
                    rate = fw[oks + a] * xdot if fw[og + a] > 0 else 0.0
                    fd = fd + fw[oadm + j] * rate
                fw[odr + r0 + a] = fd
            valid = iw[mrow + MN_HAS_SFORCE]
            for i in range(k):
                fw[oovr + r0 + i] = fw[osfp + i]
        for i in range(k):
            fw[osfp + i] = fw[osf + i]
        iw[mrow + MN_HAS_SFORCE] = 1
        cf = iw[mrow + MN_CH_FREF]
        for j in range(nf):
            fw[ch + iw[cf + j]] = fw[ofr + j]
        fw[ch + iw[mrow + MN_CH_CONTACT]] = float(iw[mrow + MN_MODE])
    for i in range(k):
        fw[ospp + i] = fw[osp + i]
    iw[mrow + MN_HAS_SPOS] = 1
    iw[mrow + MN_OVR_VALID] = valid
    return TASK_OK


@njit(cache=True)
def reaching_law(iw, fw, lrow, k, osig, opsi):  # pragma: no cover - compiled
    """Psi(sigma) of the level's reaching law (control.reaching) at opsi."""
    kind = iw[lrow + LV_LAW]
    p = iw[lrow + LV_F_LAW]
    if kind == LAW_LINEAR:
        for i in range(k):
            fw[opsi + i] = fw[p + i] * fw[osig + i]
    elif kind == LAW_RELAY:
        for i in range(k):
            s = fw[osig + i]
            sg = 1.0 if s > 0 else (-1.0 if s < 0 else (0.0 if s == 0 else s))
            fw[opsi + i] = fw[p + i] * sg
    elif kind == LAW_BOUNDARY:
        for i in range(k):
            x = fw[osig + i] / fw[p + k + i]
            if x < -1.0:
                x = -1.0
            elif x > 1.0:
                x = 1.0
            fw[opsi + i] = fw[p + i] * x
    else:
        ss = 0.0
        for i in range(k):
            ss += fw[osig + i] * fw[osig + i]
        if ss == 0.0:
            for i in range(k):
                fw[opsi + i] = 0.0
        else:
            vv = 0.5 * ss
            coef = fw[p] * vv ** fw[p + 1] / ss
            for i in range(k):
                fw[opsi + i] = coef * fw[osig + i]
