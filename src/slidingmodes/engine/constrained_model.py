"""The compiled step's blocks for a physically constrained plant: the five-bar's constrained model
and its passive-joint actuation (the classes' encodings are in :mod:`.encode_parts`).

Each block is a C function of the step kernel's block signature (:mod:`.parts`), called by
address (:func:`~.memory.call_part`), and computes what its Python class computes, in the same
order of operations:

* :func:`model_c` -- :class:`~slidingmodes.plants.five_bar.ConstrainedRigidBodyModel`
  ``evaluate`` (bound at ``H_ADDR_MODEL``): the rigid-body model's M, M^-1 and n (the ``model``
  block, by address), the frame block (tips a and b, by address), then phi = p_a - p_b,
  J_phi = J_a - J_b (the x, y rows of the LOCAL_WORLD_ALIGNED Jacobians), J_phi' v, M^-1 J^T,
  L = (J M^-1 J^T)^-1 (2 x 2 in closed form with the reference's singularity test
  ``SINGULAR_RCOND``; NaN when singular, so that the step holds its command: fault 2),
  J~ = M^-1 J^T L, P = M^-1 - J~ (M^-1 J^T)^T (written where the step reads P) and
  a0 = -J~ J_phi' v. Called with ``a_`` = -1 or -2 by the step's actuation (``kernels._actuate``
  for ``ACT_CONSTRAINED``) it is :class:`~slidingmodes.control.constrained_actuation.
  ConstrainedActuation`: -1 (before the bound) u_req = S_a (tau + J^T mu) with
  mu = -(S_p J^T)^-1 S_p tau (a zero tau gives a zero command, as ``command``), -2 (after it)
  the applied force S_a^T u; both return 0 (the kernel's own loops then do nothing);
* :func:`manifold_c` -- bound at ``H_ADDR_MANIFOLD`` around the manifolds' block: J a0 added to
  each manifold's drift rows (the estimators' ``Ja0 + drift``,
  :mod:`slidingmodes.control.estimators`).

The one difference from the reference: an *exactly* singular S_p J^T (a zero pivot) gives a NaN
command (fault 2, the command held) where ``numpy.linalg.solve`` raises ``LinAlgError``.
"""

from __future__ import annotations

import math

from numba import carray, njit

from ..plants.five_bar import SINGULAR_RCOND
from .layout import (
    CB_ADDR_MANIFOLD,
    CB_ADDR_RIGID,
    CB_F,
    CB_FA,
    CB_FB,
    CB_M,
    CB_NA,
    CB_O_ACT,
    FR_OUT,
    FR_W,
    H_ADDR_FRAMES,
    H_CONSTRAINED,
    H_F_P,
    H_F_TAU,
    H_F_TAU_APP,
    H_F_U,
    H_F_UREQ,
    H_NQ,
    H_NV,
    H_O_FRAMES,
    LV_F_DRIFT,
    LV_F_J,
    MN_DIM,
    MN_ROW,
    TASK_OK,
)
from .memory import call_part, ld, st


@njit(cache=True, error_model="numpy", inline="always")
def block_offsets(cb_f: int, m: int, nv: int) -> tuple[int, ...]:
    """fw offsets of phi, J, Jdot_v, L, Jt, MiJt, a0, mu, tau' in the block at ``cb_f``, and
    its size (layout ``CB_F``)."""
    o_phi = cb_f
    o_J = o_phi + m
    o_jd = o_J + m * nv
    o_L = o_jd + m
    o_Jt = o_L + m * m
    o_MJ = o_Jt + nv * m
    o_a0 = o_MJ + nv * m
    o_mu = o_a0 + nv
    o_tp = o_mu + m
    return o_phi, o_J, o_jd, o_L, o_Jt, o_MJ, o_a0, o_mu, o_tp, o_tp + nv - cb_f


def model_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """ConstrainedRigidBodyModel.evaluate (module docstring): the C block at ``H_ADDR_MODEL``
    of a constrained program. M^-1 (from the rigid-body block) is replaced by P in place;
    ``a_`` < 0: the ConstrainedActuation's phase (-1, -2)."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    if a_ < 0:  # the actuation's phases (module docstring)
        return _actuation(iw, fw, a_)
    nv = iw[H_NV]
    q = carray(qp, iw[H_NQ])
    v = carray(vp, nv)
    F = carray(Fp, nF)
    cb = ld(iw, H_CONSTRAINED)
    call_part(ld(iw, cb + CB_ADDR_RIGID), iw, fw, q, v, F, t, a_, b_, c_, d_)  # M, M^-1, n
    call_part(ld(iw, H_ADDR_FRAMES), iw, fw, q, v, F, t, nv, nv, nv, nv)  # the tips
    m = ld(iw, cb + CB_M)
    o_phi, o_J, o_jd, o_L, o_Jt, o_MJ, o_a0, _, _, _ = block_offsets(ld(iw, cb + CB_F), m, nv)
    ofr = ld(iw, H_O_FRAMES)
    oa = ld(iw, ofr + ld(iw, cb + CB_FA) * FR_W + FR_OUT)  # p (3), R (9), J (6 x nv), a (6)
    ob = ld(iw, ofr + ld(iw, cb + CB_FB) * FR_W + FR_OUT)
    for i in range(m):
        st(fw, o_phi + i, ld(fw, oa + i) - ld(fw, ob + i))
        for c in range(nv):
            st(fw, o_J + i * nv + c,
               ld(fw, oa + 12 + i * nv + c) - ld(fw, ob + 12 + i * nv + c))
        st(fw, o_jd + i, ld(fw, oa + 12 + 6 * nv + i) - ld(fw, ob + 12 + 6 * nv + i))
    oP = ld(iw, H_F_P)  # M^-1 here (the rigid-body block's Cholesky inverse)
    for r in range(nv):  # M^-1 J^T (nv x m)
        for j in range(m):
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, oP + r * nv + c) * ld(fw, o_J + j * nv + c)
            st(fw, o_MJ + r * m + j, acc)
    # L = (J M^-1 J^T)^-1, 2 x 2 in closed form (plants.five_bar._inverse)
    a = 0.0
    b = 0.0
    c2 = 0.0
    d = 0.0
    for r in range(nv):
        a += ld(fw, o_J + r) * ld(fw, o_MJ + r * m)
        b += ld(fw, o_J + r) * ld(fw, o_MJ + r * m + 1)
        c2 += ld(fw, o_J + nv + r) * ld(fw, o_MJ + r * m)
        d += ld(fw, o_J + nv + r) * ld(fw, o_MJ + r * m + 1)
    det = a * d - b * c2
    if not (abs(det) > SINGULAR_RCOND * (a + d) ** 2) or not math.isfinite(det):
        for i in range(4):
            st(fw, o_L + i, math.nan)
    else:
        st(fw, o_L, d / det)
        st(fw, o_L + 1, -b / det)
        st(fw, o_L + 2, -c2 / det)
        st(fw, o_L + 3, a / det)
    for r in range(nv):  # J~ = M^-1 J^T L
        for j in range(m):
            acc = 0.0
            for i in range(m):
                acc += ld(fw, o_MJ + r * m + i) * ld(fw, o_L + i * m + j)
            st(fw, o_Jt + r * m + j, acc)
    for r in range(nv):  # P = M^-1 - J~ (M^-1 J^T)^T, a0 = -J~ J' v
        for c in range(nv):
            acc = 0.0
            for j in range(m):
                acc += ld(fw, o_Jt + r * m + j) * ld(fw, o_MJ + c * m + j)
            st(fw, oP + r * nv + c, ld(fw, oP + r * nv + c) - acc)
        acc = 0.0
        for j in range(m):
            acc += ld(fw, o_Jt + r * m + j) * ld(fw, o_jd + j)
        st(fw, o_a0 + r, -acc)
    return 0


def manifold_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """The manifold at row ``a_`` of level row ``b_`` (the manifolds' block, by address), then
    J a0 added to its drift rows (module docstring)."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = iw[H_NV]
    cb = ld(iw, H_CONSTRAINED)
    status = call_part(ld(iw, cb + CB_ADDR_MANIFOLD), iw, fw, carray(qp, iw[H_NQ]),
                       carray(vp, nv), carray(Fp, nF), t, a_, b_, c_, d_)
    if status != TASK_OK:
        return status
    m = ld(iw, cb + CB_M)
    o_a0 = ld(iw, cb + CB_F) + m + m * nv + m + m * m + 2 * nv * m
    oJ = ld(iw, b_ + LV_F_J)
    odr = ld(iw, b_ + LV_F_DRIFT)
    r0 = ld(iw, a_ + MN_ROW)
    for r in range(r0, r0 + ld(iw, a_ + MN_DIM)):
        acc = 0.0
        for c in range(nv):
            acc += ld(fw, oJ + r * nv + c) * ld(fw, o_a0 + c)
        st(fw, odr + r, ld(fw, odr + r) + acc)
    return TASK_OK


@njit(cache=True, error_model="numpy", inline="always")
def _actuation(iw, fw, phase):  # pragma: no cover - compiled
    """ConstrainedActuation (module docstring): ``phase`` -1 u_req from tau, -2 the applied
    force from u. Returns 0."""
    nv = ld(iw, H_NV)
    cb = ld(iw, H_CONSTRAINED)
    m = ld(iw, cb + CB_M)
    na = ld(iw, cb + CB_NA)
    oact = ld(iw, cb + CB_O_ACT)
    opas = oact + na
    if phase == -2:
        otapp = ld(iw, H_F_TAU_APP)
        ou = ld(iw, H_F_U)
        for c in range(nv):
            st(fw, otapp + c, 0.0)
        for i in range(na):
            st(fw, otapp + ld(iw, oact + i), ld(fw, ou + i))
        return 0
    otau = ld(iw, H_F_TAU)
    oureq = ld(iw, H_F_UREQ)
    nonzero = False
    for c in range(nv):
        if ld(fw, otau + c) != 0.0:
            nonzero = True
    if not nonzero:
        for i in range(na):
            st(fw, oureq + i, 0.0)
        return 0
    _, o_J, _, _, _, _, _, o_mu, o_tp, _ = block_offsets(ld(iw, cb + CB_F), m, nv)
    # mu = -(S_p J^T)^-1 S_p tau: A[i, j] = J[j, passive[i]], 2 x 2 LU with partial pivoting
    p0 = ld(iw, opas)
    p1 = ld(iw, opas + 1)
    a00 = ld(fw, o_J + p0)
    a01 = ld(fw, o_J + nv + p0)
    a10 = ld(fw, o_J + p1)
    a11 = ld(fw, o_J + nv + p1)
    b0 = ld(fw, otau + p0)
    b1 = ld(fw, otau + p1)
    if abs(a10) > abs(a00):
        a00, a01, a10, a11 = a10, a11, a00, a01
        b0, b1 = b1, b0
    if a00 == 0.0:
        x0 = math.nan
        x1 = math.nan
    else:
        lf = a10 * (1.0 / a00)
        u11 = a11 - lf * a01
        y1 = b1 - lf * b0
        x1 = y1 / u11 if u11 != 0.0 else math.nan
        x0 = (b0 - a01 * x1) / a00
    st(fw, o_mu, -x0)
    st(fw, o_mu + 1, -x1)
    for c in range(nv):  # tau' = tau + J^T mu
        acc = 0.0
        for j in range(m):
            acc += ld(fw, o_J + j * nv + c) * ld(fw, o_mu + j)
        st(fw, o_tp + c, ld(fw, otau + c) + acc)
    for i in range(na):
        st(fw, oureq + i, ld(fw, o_tp + ld(iw, oact + i)))
    return 0


#: the blocks (name -> body), compiled and bound by :mod:`.parts` for a constrained program
BLOCKS = {"constrained_model": model_c, "constrained_manifold": manifold_c}
