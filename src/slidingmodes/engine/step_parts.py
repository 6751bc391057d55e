"""Two blocks of the step kernel (:func:`~.kernels.step_body`), linked into it: each level's
estimate and target (:func:`estimate_targets`, step 4 of the kernel; the estimators with a state
are C blocks of their own, :mod:`.estimators`) and the actuation map with its bound
(:func:`actuate`, step 6). On their own so that :mod:`.kernels` stays a readable size.
"""

from __future__ import annotations

import math

from numba import njit

from .jit_options import CALLEE
from .laws import reaching_law
from .layout import (
    ACT_GAIN,
    EST_DOB,
    EST_EQUIVALENT,
    EST_ESTIMATE,
    EST_EXACT,
    EST_NONE,
    F_NORM_BOUND,
    H_ACT,
    H_ADDR_EST,
    H_ADDR_MODEL,
    H_EST,
    H_F_CLIP,
    H_F_GAIN,
    H_F_TAU,
    H_F_TAU_APP,
    H_F_U,
    H_F_UREQ,
    H_F_VK,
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
    LV_F_SIGMA,
    LV_W,
    SAT_CLIP,
    SAT_NORM,
)
from .memory import call_part, ld, st


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def estimate_targets(iw, fw):  # pragma: no cover - compiled
    """Each level's d (the estimator) and target -d - Psi(sigma), written at LV_F_D: a
    DisturbanceObserver's or an EquivalentControlEstimate's d from its block (:mod:`.estimators`,
    at ``H_ADDR_EST``), the exact model's -J P n + drift and no estimate's 0 here."""
    est = ld(iw, H_EST)
    if est == EST_DOB or est == EST_EQUIVALENT:
        call_part(ld(iw, H_ADDR_EST), iw, fw, fw, fw, fw, 0.0, EST_ESTIMATE, 0, 0, 0)
    ops = ld(iw, H_F_VK) + 11 * ld(iw, H_KMAX)
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        osig = ld(iw, lrow + LV_F_SIGMA)
        od = ld(iw, lrow + LV_F_D)
        if est == EST_EXACT:
            odr = ld(iw, lrow + LV_F_DRIFT)
            ojpn = ld(iw, lrow + LV_F_EST) + 4 * k
            for i in range(k):
                st(fw, od + i, -ld(fw, ojpn + i) + ld(fw, odr + i))
        elif est == EST_NONE:
            for i in range(k):
                st(fw, od + i, 0.0)
        reaching_law(iw, fw, lrow, k, osig, ops)
        for i in range(k):
            st(fw, od + i, -ld(fw, od + i) - ld(fw, ops + i))


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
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


