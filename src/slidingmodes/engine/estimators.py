"""The step kernel's estimators with a state of their own, each a C block of :mod:`.parts`
(compiled on its own, bound at the program's ``H_ADDR_EST`` only when the program uses it):

* :func:`dob_c` -- the joint-level disturbance observer of eq. (7) / physics notes A.7
  (:class:`~slidingmodes.control.estimators.DisturbanceObserver`);
* :func:`equivalent_c` -- the equivalent-control estimate of eq. (8) / physics notes A.6
  (:class:`~slidingmodes.control.estimators.EquivalentControlEstimate`).

The step kernel calls the program's block twice a step (:func:`~.memory.call_part`, its ``a``
argument the phase): ``EST_ESTIMATE`` in :func:`~.step_parts.estimate_targets` writes every
level's d at ``LV_F_D`` (and the new state beside the old), ``EST_COMMIT`` in the kernel's commit
makes the new state the old one, only after a successful step (a fault never corrupts the
estimate). The exact model's d (-J P n + drift) and no estimate's (0) have no state and stay in
:func:`~.step_parts.estimate_targets`. Each body *is* the C function (it reads its arrays from
(pointer, size) pairs itself), so its code goes through LLVM once: a program with one estimator
never compiles the other.
"""

from __future__ import annotations

import math

from numba import carray, njit

from .layout import (
    EST_COMMIT,
    F_DT,
    F_EST_G,
    H_DOB_HAS_N,
    H_DOB_HAS_V,
    H_DOB_HAS_Z,
    H_EST_DRIFT,
    H_EST_FF,
    H_F_DOB,
    H_F_M,
    H_F_N,
    H_F_TAU_PREV,
    H_F_V,
    H_F_X,
    H_FIRST,
    H_NLEV,
    H_NV,
    H_O_LEVELS,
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
)
from .memory import ld, st


@njit(cache=True, error_model="numpy", inline="always")
def _filter(g, dt):  # pragma: no cover - compiled
    """The filter coefficient of g/(s+g) over dt (1: the previous-sample form, g = inf)."""
    return 1.0 if math.isinf(g) else 1.0 - math.exp(-g * dt)


@njit(cache=True, error_model="numpy", inline="always")
def rows_disturbance(fw, oJP, ox, odr, od, k, nv):  # pragma: no cover - compiled
    """d = -J P x + drift of k rows (J P at ``oJP``, rows of nv; the drift at ``odr``; d written
    at ``od``) from a joint-level vector x at ``ox``: the observer's tau_dis for a level's rows
    (:func:`dob_c`) and for the limit rows (:func:`~.limited.limited_c`, which also takes the
    exact model's d from it with x = n): the one form of a row's d from a joint-level term."""
    for i in range(k):
        acc = 0.0
        ri = oJP + i * nv
        for c in range(nv):
            acc += ld(fw, ri + c) * ld(fw, ox + c)
        st(fw, od + i, -acc + ld(fw, odr + i))


def dob_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, phase, b_, c_, d_):  # pragma: no cover - compiled
    """The disturbance observer's block: ``EST_ESTIMATE`` -- tau_dis = n_ff + z_new with
    z_new = z + a (tau_prev - n_prev - M (v - v_prev)/dt - z), then each level's
    d = -J P tau_dis + drift; ``EST_COMMIT`` -- z, v_prev, n_prev of the next step."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = ld(iw, H_NV)
    odob = ld(iw, H_F_DOB)  # z, v_prev, n_prev, tau_dis, z_new, n_ff (nv each)
    ovel = ld(iw, H_F_V)
    if phase == EST_COMMIT:
        for i in range(nv):
            st(fw, odob + i, ld(fw, odob + 4 * nv + i))
            st(fw, odob + nv + i, ld(fw, ovel + i))
            st(fw, odob + 2 * nv + i, ld(fw, odob + 5 * nv + i))
        st(iw, H_DOB_HAS_Z, 1)
        st(iw, H_DOB_HAS_V, 1)
        st(iw, H_DOB_HAS_N, 1)
        return 0
    dt = ld(fw, F_DT)
    g = ld(fw, F_EST_G)
    a_filt = _filter(g, dt)
    otp = ld(iw, H_F_TAU_PREV)
    on = ld(iw, H_F_N)
    oM = ld(iw, H_F_M)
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
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        rows_disturbance(fw, ld(iw, lrow + LV_F_JP), odob + 3 * nv, ld(iw, lrow + LV_F_DRIFT),
                         ld(iw, lrow + LV_F_D), ld(iw, lrow + LV_DIM), nv)
    return 0


def equivalent_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, phase, b_, c_,
                 d_):  # pragma: no cover - compiled
    """The equivalent-control estimate's block, per level: ``EST_ESTIMATE`` --
    d = d_ff + du_new with du_new = du + a ((sigma - sigma_{k-1})/dt - J P tau_prev - d_ff_prev
    - du); ``EST_COMMIT`` -- d_ff and du of the next step."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = ld(iw, H_NV)
    if phase == EST_COMMIT:
        for li in range(ld(iw, H_NLEV)):
            lrow = ld(iw, H_O_LEVELS) + li * LV_W
            k = ld(iw, lrow + LV_DIM)
            oest = ld(iw, lrow + LV_F_EST)
            for i in range(k):
                st(fw, oest + i, ld(fw, oest + 2 * k + i))
                st(fw, oest + k + i, ld(fw, oest + 3 * k + i))
            st(iw, lrow + LV_HAS_FF, 1)
            st(iw, lrow + LV_HAS_DU, 1)
        return 0
    dt = ld(fw, F_DT)
    g = ld(fw, F_EST_G)
    a_filt = _filter(g, dt)
    otp = ld(iw, H_F_TAU_PREV)
    for li in range(ld(iw, H_NLEV)):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        osig = ld(iw, lrow + LV_F_SIGMA)
        odr = ld(iw, lrow + LV_F_DRIFT)
        oJP = ld(iw, lrow + LV_F_JP)
        od = ld(iw, lrow + LV_F_D)
        oovr = ld(iw, lrow + LV_F_OVR)
        oest = ld(iw, lrow + LV_F_EST)  # ff_prev, du, ff_new, du_new, J P n (k each)
        ojpn = oest + 4 * k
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
    return 0
