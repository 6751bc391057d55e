"""Two blocks of the step kernel (:func:`~.kernels.step_body`), inlined into it as before: each
level's estimate and target (:func:`estimate_targets`, step 4 of the kernel) and the actuation map
with its bound (:func:`actuate`, step 6). On their own so that :mod:`.kernels` stays a readable size.
"""

from __future__ import annotations

import math

from numba import njit

from .laws import reaching_law
from .layout import (
    ACT_GAIN,
    EST_DOB,
    EST_EXACT,
    EST_NONE,
    F_EST_G,
    F_NORM_BOUND,
    H_ACT,
    H_ADDR_MODEL,
    H_DOB_HAS_N,
    H_DOB_HAS_V,
    H_DOB_HAS_Z,
    H_EST,
    H_EST_DRIFT,
    H_EST_FF,
    H_F_CLIP,
    H_F_DOB,
    H_F_GAIN,
    H_F_M,
    H_F_N,
    H_F_TAU,
    H_F_TAU_APP,
    H_F_TAU_PREV,
    H_F_U,
    H_F_UREQ,
    H_F_V,
    H_F_VK,
    H_F_X,
    H_FIRST,
    H_KMAX,
    H_NLEV,
    H_NU,
    H_O_LEVELS,
    H_SAT,
    H_SATURATED,
    LV_DIM,
    LV_F_D,
    LV_F_DRIFT,
    LV_F_EST,
    LV_F_JP,
    LV_F_OVR,
    LV_F_SIGMA,
    LV_HAS_DU,
    LV_HAS_FF,
    LV_KNOWN,
    LV_W,
    SAT_CLIP,
    SAT_NORM,
)
from .memory import call_part, ld, st


@njit(cache=True, error_model="numpy")
def estimate_targets(iw, fw, nv, dt):  # pragma: no cover - compiled
    """Each level's d (estimator) and target -d - Psi(sigma), written at LV_F_D."""
    est = ld(iw, H_EST)
    g = ld(fw, F_EST_G)
    a_filt = 1.0 if math.isinf(g) else 1.0 - math.exp(-g * dt)
    otp = ld(iw, H_F_TAU_PREV)
    odob = ld(iw, H_F_DOB)
    ovel = ld(iw, H_F_V)
    on = ld(iw, H_F_N)
    oM = ld(iw, H_F_M)
    if est == EST_DOB:  # joint-level disturbance observer, eq. (7) (estimators.DisturbanceObserver)
        use_acc = ld(iw, H_FIRST) == 0 and ld(iw, H_DOB_HAS_V) == 1
        oacc = ld(iw, H_F_X)  # the differenced acceleration (v - v_prev) / dt: the hierarchy's
        for i in range(nv):  # nv of scratch, free until it runs; nv divisions, not nv^2
            st(fw, odob + 5 * nv + i, ld(fw, on + i) if ld(iw, H_EST_FF) == 1 else 0.0)
            if use_acc:
                st(fw, oacc + i, (ld(fw, ovel + i) - ld(fw, odob + nv + i)) / dt)
        for i in range(nv):
            macc = 0.0
            if use_acc:
                for c in range(nv):
                    macc += ld(fw, oM + i * nv + c) * ld(fw, oacc + c)
            nff = ld(fw, odob + 5 * nv + i)
            npv = ld(fw, odob + 2 * nv + i) if ld(iw, H_DOB_HAS_N) == 1 else nff
            raw = ld(fw, otp + i) - npv - macc
            if ld(iw, H_DOB_HAS_Z) == 0 or math.isinf(g):
                zn = raw
            else:
                zn = ld(fw, odob + i) + a_filt * (raw - ld(fw, odob + i))
            st(fw, odob + 4 * nv + i, zn)
            st(fw, odob + 3 * nv + i, nff + zn)
    ops = ld(iw, H_F_VK) + 11 * ld(iw, H_KMAX)
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        osig = ld(iw, lrow + LV_F_SIGMA)
        odr = ld(iw, lrow + LV_F_DRIFT)
        oJP = ld(iw, lrow + LV_F_JP)
        od = ld(iw, lrow + LV_F_D)
        oovr = ld(iw, lrow + LV_F_OVR)
        oest = ld(iw, lrow + LV_F_EST)
        ojpn = oest + 4 * k
        if est == EST_EXACT:
            for i in range(k):
                st(fw, od + i, -ld(fw, ojpn + i) + ld(fw, odr + i))
        elif est == EST_NONE:
            for i in range(k):
                st(fw, od + i, 0.0)
        elif est == EST_DOB:
            for i in range(k):
                acc = 0.0
                ri = oJP + i * nv
                for c in range(nv):
                    acc += ld(fw, ri + c) * ld(fw, odob + 3 * nv + c)
                st(fw, od + i, -acc + ld(fw, odr + i))
        else:  # equivalent-control estimate (estimators.EquivalentControlEstimate)
            known = ld(iw, lrow + LV_KNOWN) == 1
            for i in range(k):
                x = -ld(fw, ojpn + i) if ld(iw, H_EST_FF) == 1 else 0.0
                if ld(iw, H_EST_DRIFT) == 1:
                    x = x + ld(fw, odr + i)
                st(fw, oest + 2 * k + i, x)
            for i in range(k):
                ffn = ld(fw, oest + 2 * k + i)
                ffp = ld(fw, oest + i) if ld(iw, lrow + LV_HAS_FF) == 1 else ffn
                dsig = (ld(fw, osig + i) - ld(fw, oovr + i)) / dt if known else 0.0
                acc = 0.0
                ri = oJP + i * nv
                for c in range(nv):
                    acc += ld(fw, ri + c) * ld(fw, otp + c)
                raw = dsig - acc - ffp
                if ld(iw, lrow + LV_HAS_DU) == 0 or math.isinf(g):
                    dun = raw
                else:
                    dun = ld(fw, oest + k + i) + a_filt * (raw - ld(fw, oest + k + i))
                st(fw, oest + 3 * k + i, dun)
                st(fw, od + i, ffn + dun)
        reaching_law(iw, fw, lrow, k, osig, ops)
        for i in range(k):
            st(fw, od + i, -ld(fw, od + i) - ld(fw, ops + i))


@njit(cache=True, error_model="numpy")
def actuate(iw, fw, nv):  # pragma: no cover - compiled
    """u_req, the bound (eq. (6) or a clip), applied force; False when not finite (fault 2)."""
    nu = ld(iw, H_NU)
    otau = ld(iw, H_F_TAU)
    ou = ld(iw, H_F_U)
    oureq = ld(iw, H_F_UREQ)
    otapp = ld(iw, H_F_TAU_APP)
    og = ld(iw, H_F_GAIN)
    gain = ld(iw, H_ACT) == ACT_GAIN
    cons = ld(iw, H_ACT) > ACT_GAIN  # ConstrainedActuation: the model's block, phases -1 and -2
    for i in range(call_part(ld(iw, H_ADDR_MODEL), iw, fw, fw, fw, fw, 0.0, -1, 0, 0, 0) if cons else nu):
        st(fw, oureq + i, ld(fw, otau + i) / ld(fw, og + i) if gain else ld(fw, otau + i))
    sat = ld(iw, H_SAT)
    active = False
    if sat == SAT_NORM:
        ss = 0.0
        for i in range(nu):
            ss += ld(fw, oureq + i) * ld(fw, oureq + i)
        nrm = math.sqrt(ss)
        bound = ld(fw, F_NORM_BOUND)
        if nrm <= bound:
            for i in range(nu):
                st(fw, ou + i, ld(fw, oureq + i))
        else:
            active = True
            for i in range(nu):
                st(fw, ou + i, ld(fw, oureq + i) * (bound / nrm))
    elif sat == SAT_CLIP:
        oc = ld(iw, H_F_CLIP)
        for i in range(nu):
            x = ld(fw, oureq + i)
            y = x
            if y < ld(fw, oc + i):
                y = ld(fw, oc + i)
            if y > ld(fw, oc + nu + i):
                y = ld(fw, oc + nu + i)
            if y != x:
                active = True
            st(fw, ou + i, y)
    else:
        for i in range(nu):
            st(fw, ou + i, ld(fw, oureq + i))
    for i in range(call_part(ld(iw, H_ADDR_MODEL), iw, fw, fw, fw, fw, 0.0, -2, 0, 0, 0) if cons else nv):
        st(fw, otapp + i, ld(fw, ou + i) * ld(fw, og + i) if gain else ld(fw, ou + i))
    st(iw, H_SATURATED, 1 if active else 0)
    for i in range(nu):
        if not math.isfinite(ld(fw, ou + i)):
            return False
    for i in range(nv):
        if not math.isfinite(ld(fw, otapp + i)):
            return False
    return True


