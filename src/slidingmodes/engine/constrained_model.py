"""The compiled step's blocks for a physically constrained plant: the five-bar's constrained model
and its passive-joint actuation, alone (``fivebar-task``) or inside the compound plant of
``bilateral-xy`` (the classes' encodings are in :mod:`.encode_parts`, :mod:`.encode_tasks`,
:mod:`.encode_couplings`).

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

The compound model :class:`~slidingmodes.plants.compound.TeleoperatorModel` (the five-bar's
nm = 4 velocities first, then the stages' masses: nv = 6) is the same blocks with the five-bar's
nm (``CB_NM``; nm = nv for the five-bar alone): :func:`model_c` runs the rigid-body block and
the five-bar's terms on the first nm velocities (the program's header set to nm around the
rigid-body block), then pads M, P and n to nv with the stages' masses m_i, 1 / m_i and zeros on
the diagonal, as ``TeleoperatorModel.evaluate`` does; :func:`frames_c` (bound at
``H_ADDR_FRAMES``) runs the frames block on the first nm velocities and pads each frame's
Jacobian with zero columns (``HandleTask``: the five-bar's planar handle position, its
Jacobian padded); the actuation's phases are
:class:`~slidingmodes.control.constrained_actuation.TeleoperatorActuation`'s (the five-bar's
ConstrainedActuation on tau[:nm], then the stages' forces tau[nm:] as the last commands); and
:func:`manifold_c` adds to a bilateral coupling (:mod:`.couplings`, which evaluates its rows
over q) what its coordinates' task terms w . (x(q) - x_0) add
(:class:`~slidingmodes.manifolds.bilateral.Coordinate`: the handle point in the x-y couplings).

The one difference from the reference: an *exactly* singular S_p J^T (a zero pivot) gives a NaN
command (fault 2, the command held) where ``numpy.linalg.solve`` raises ``LinAlgError``.
"""

from __future__ import annotations

import math

from numba import carray, njit

from ..plants.five_bar import SINGULAR_RCOND
from .layout import (
    CB_ADDR_FRAMES,
    CB_ADDR_MANIFOLD,
    CB_ADDR_RIGID,
    CB_F,
    CB_F_MASS,
    CB_FA,
    CB_FB,
    CB_M,
    CB_NA,
    CB_NM,
    CB_O_ACT,
    FR_OUT,
    FR_W,
    H_ADDR_FRAMES,
    H_ADDR_TASK,
    H_CONSTRAINED,
    H_F_CH,
    H_F_M,
    H_F_N,
    H_F_P,
    H_F_TAU,
    H_F_TAU_APP,
    H_F_U,
    H_F_UREQ,
    H_NFRAMES,
    H_NQ,
    H_NV,
    H_O_FRAMES,
    H_O_TASKS,
    LV_F_DRIFT,
    LV_F_J,
    LV_F_SIGMA,
    MK_POSITION_COUPLING,
    MN_CH_E,
    MN_DIM,
    MN_F_G,
    MN_F_TERMS,
    MN_HAS_EPREV,
    MN_I_TERMS,
    MN_KIND,
    MN_ROW,
    TASK_OK,
    TK_DIM,
    TK_W,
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
    ``a_`` < 0: the actuation's phase (-1, -2). On a compound model (nm < nv) the five-bar's
    terms are those of its first nm velocities, then M, P and n are padded (:func:`_compound`)."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    if a_ < 0:  # the actuation's phases (module docstring)
        return _actuation(iw, fw, a_)
    nf = iw[H_NV]  # the program's velocities (the frames' Jacobian columns)
    cb = ld(iw, H_CONSTRAINED)
    nv = ld(iw, cb + CB_NM)  # the five-bar's: nf, or the first nm of a compound model
    q = carray(qp, nv)
    v = carray(vp, nv)
    F = carray(Fp, nF)
    st(iw, H_NV, nv)  # the rigid-body block on the five-bar's velocities
    st(iw, H_NQ, nv)
    call_part(ld(iw, cb + CB_ADDR_RIGID), iw, fw, q, v, F, t, a_, b_, c_, d_)  # M, M^-1, n
    st(iw, H_NV, nf)
    st(iw, H_NQ, nf)
    call_part(ld(iw, H_ADDR_FRAMES), iw, fw, q, v, F, t, nf, nf, nf, nf)  # the tips
    m = ld(iw, cb + CB_M)
    o_phi, o_J, o_jd, o_L, o_Jt, o_MJ, o_a0, _, _, _ = block_offsets(ld(iw, cb + CB_F), m, nv)
    ofr = ld(iw, H_O_FRAMES)
    oa = ld(iw, ofr + ld(iw, cb + CB_FA) * FR_W + FR_OUT)  # p (3), R (9), J (6 x nf), a (6)
    ob = ld(iw, ofr + ld(iw, cb + CB_FB) * FR_W + FR_OUT)
    for i in range(m):
        st(fw, o_phi + i, ld(fw, oa + i) - ld(fw, ob + i))
        for c in range(nv):
            st(fw, o_J + i * nv + c,
               ld(fw, oa + 12 + i * nf + c) - ld(fw, ob + 12 + i * nf + c))
        st(fw, o_jd + i, ld(fw, oa + 12 + 6 * nf + i) - ld(fw, ob + 12 + 6 * nf + i))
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
    if nv < nf:
        _compound(iw, fw, cb, nv, nf)
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def _pad(fw, o, nv, nf):  # pragma: no cover - compiled
    """The nv x nv matrix at fw[o] (row stride nv) as the top-left block of an nf x nf one
    (row stride nf), zeros elsewhere; in place (from the last entry back)."""
    for r in range(nf - 1, -1, -1):
        for c in range(nf - 1, -1, -1):
            st(fw, o + r * nf + c, ld(fw, o + r * nv + c) if r < nv and c < nv else 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _compound(iw, fw, cb, nv, nf):  # pragma: no cover - compiled
    """TeleoperatorModel.evaluate: M, P of the five-bar's nv velocities padded to the program's
    nf with the other velocities' masses m_i on the diagonal (P: 1 / m_i), n padded with zeros
    (the five-bar's a0 stays in the block: the other velocities' are zero)."""
    oM = ld(iw, H_F_M)
    oP = ld(iw, H_F_P)
    _pad(fw, oM, nv, nf)
    _pad(fw, oP, nv, nf)
    om = ld(iw, cb + CB_F_MASS)
    on = ld(iw, H_F_N)
    for i in range(nv, nf):
        mi = ld(fw, om + i - nv)
        st(fw, oM + i * nf + i, mi)
        st(fw, oP + i * nf + i, 1.0 / mi)
        st(fw, on + i, 0.0)


def frames_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """The frame block of a compound model's program (at ``H_ADDR_FRAMES``): the frames block
    (``CB_ADDR_FRAMES``) on the five-bar's first nm velocities, then each frame's Jacobian
    (6 x nm) padded with zero columns to the program's nv and its J' v moved after it."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nf = iw[H_NV]
    cb = ld(iw, H_CONSTRAINED)
    nv = ld(iw, cb + CB_NM)
    st(iw, H_NV, nv)
    st(iw, H_NQ, nv)
    call_part(ld(iw, cb + CB_ADDR_FRAMES), iw, fw, carray(qp, nv), carray(vp, nv),
              carray(Fp, nF), t, nv, nv, nv, nv)
    st(iw, H_NV, nf)
    st(iw, H_NQ, nf)
    ofr = ld(iw, H_O_FRAMES)
    for f in range(ld(iw, H_NFRAMES)):
        oj = ld(iw, ofr + f * FR_W + FR_OUT) + 12
        for i in range(5, -1, -1):  # J' v (6) after the padded Jacobian
            st(fw, oj + 6 * nf + i, ld(fw, oj + 6 * nv + i))
        for r in range(5, -1, -1):
            for c in range(nf - 1, -1, -1):
                st(fw, oj + r * nf + c, ld(fw, oj + r * nv + c) if c < nv else 0.0)
    return 0


def manifold_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """The manifold at row ``a_`` of level row ``b_`` (the manifolds' block, by address), a
    coupling's task terms (:func:`_task_terms`), then J a0 added to its drift rows (module
    docstring)."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = iw[H_NV]
    cb = ld(iw, H_CONSTRAINED)
    q = carray(qp, iw[H_NQ])
    v = carray(vp, nv)
    F = carray(Fp, nF)
    first = ld(iw, a_ + MN_HAS_EPREV) == 0
    status = call_part(ld(iw, cb + CB_ADDR_MANIFOLD), iw, fw, q, v, F, t, a_, b_, c_, d_)
    if status != TASK_OK:
        return status
    if ld(iw, a_ + MN_KIND) >= MK_POSITION_COUPLING and ld(iw, a_ + MN_F_TERMS) > 0:
        status = _task_terms(iw, fw, a_, b_, q, v, F, t, nv, first)
        if status != TASK_OK:
            return status
    m = ld(iw, cb + CB_M)
    nm = ld(iw, cb + CB_NM)
    o_a0 = ld(iw, cb + CB_F) + m + m * nm + m + m * m + 2 * nm * m
    oJ = ld(iw, b_ + LV_F_J)
    odr = ld(iw, b_ + LV_F_DRIFT)
    r0 = ld(iw, a_ + MN_ROW)
    for r in range(r0, r0 + ld(iw, a_ + MN_DIM)):
        acc = 0.0
        for c in range(nm):
            acc += ld(fw, oJ + r * nv + c) * ld(fw, o_a0 + c)
        st(fw, odr + r, ld(fw, odr + r) + acc)
    return TASK_OK


@njit(cache=True, error_model="numpy", inline="always")
def _term(iw, fw, mrow, j, q, v, F, t, nv):  # pragma: no cover - compiled
    """Coordinate j's task term (Coordinate.at): its task's x, J, J' v into the term's
    floats, then (w . (x - x_0), its J row w J at the returned offset, w . J' v, w J v);
    status first."""
    row = ld(iw, H_O_TASKS) + ld(iw, ld(iw, mrow + MN_I_TERMS) + j) * TK_W
    k = ld(iw, row + TK_DIM)
    o = ld(iw, mrow + MN_F_TERMS) + 1 + j * (4 * k + k * nv + nv)
    ow, ox0, ox, oJ = o, o + k, o + 2 * k, o + 3 * k
    ojd = oJ + k * nv
    status = call_part(ld(iw, H_ADDR_TASK), iw, fw, q, v, F, t, row, ox, oJ, ojd)
    c = 0.0
    jdv = 0.0
    for i in range(k):
        c += ld(fw, ow + i) * (ld(fw, ox + i) - ld(fw, ox0 + i))
        jdv += ld(fw, ow + i) * ld(fw, ojd + i)
    ojw = ojd + k  # w J (nv): scratch after J' v
    vel = 0.0
    for col in range(nv):
        acc = 0.0
        for i in range(k):
            acc += ld(fw, ow + i) * ld(fw, oJ + i * nv + col)
        st(fw, ojw + col, acc)
        vel += acc * ld(v, col)
    return status, c, ojw, jdv, vel


@njit(cache=True, error_model="numpy", inline="always")
def _task_terms(iw, fw, mrow, lrow, q, v, F, t, nv, first):  # pragma: no cover - compiled
    """A bilateral coupling whose coordinates have task terms (the x-y handle): the compiled
    coupling (:mod:`.couplings`) evaluated the rows over q; this adds what
    :class:`~slidingmodes.manifolds.bilateral.Coordinate`'s task term w . (x(q) - x_0) adds to
    them (sigma, J, drift and the channel are linear in the coordinates). Position coupling:
    sigma += C c + c', drift += C c' + w . J' v, zeta += c. Force coupling (velocity coordinate
    c_v, damped c_m, m_t(q(0)) kept at the first sample): sigma += c_v' + K_F B_v (c_m -
    c_m(q(0))), drift += w . J_v' v + K_F B_v c_m'."""
    r0 = ld(iw, mrow + MN_ROW)
    oJl = ld(iw, lrow + LV_F_J) + r0 * nv
    osig = ld(iw, lrow + LV_F_SIGMA) + r0
    odr = ld(iw, lrow + LV_F_DRIFT) + r0
    og = ld(iw, mrow + MN_F_G)
    o0 = ld(iw, mrow + MN_F_TERMS)
    status, c, ojw, jdv, vel = _term(iw, fw, mrow, 0, q, v, F, t, nv)
    if status != TASK_OK:
        return status
    for col in range(nv):
        st(fw, oJl + col, ld(fw, oJl + col) + ld(fw, ojw + col))
    if ld(iw, mrow + MN_KIND) == MK_POSITION_COUPLING:
        C = ld(fw, og)
        st(fw, osig, ld(fw, osig) + (C * c + vel))
        st(fw, odr, ld(fw, odr) + (C * vel + jdv))
        ch = ld(iw, H_F_CH) + ld(iw, ld(iw, mrow + MN_CH_E))
        st(fw, ch, ld(fw, ch) + c)
        return TASK_OK
    status, cm, _, _, velm = _term(iw, fw, mrow, 1, q, v, F, t, nv)
    if status != TASK_OK:
        return status
    if first:  # ForceCoupling.reset: the damped coordinate at q(0)
        st(fw, o0, cm)
    kb = ld(fw, og) * ld(fw, og + 1)
    st(fw, osig, ld(fw, osig) + (vel + kb * (cm - ld(fw, o0))))
    st(fw, odr, ld(fw, odr) + (jdv + kb * velm))
    return TASK_OK


@njit(cache=True, error_model="numpy", inline="always")
def _actuation(iw, fw, phase):  # pragma: no cover - compiled
    """ConstrainedActuation (module docstring) on the five-bar's nm velocities, and on a
    compound model TeleoperatorActuation's other commands (the other velocities' forces,
    after the n_a): ``phase`` -1 u_req from tau, -2 the applied force from u. Returns 0."""
    nf = ld(iw, H_NV)
    cb = ld(iw, H_CONSTRAINED)
    nv = ld(iw, cb + CB_NM)
    m = ld(iw, cb + CB_M)
    na = ld(iw, cb + CB_NA)
    oact = ld(iw, cb + CB_O_ACT)
    opas = oact + na
    if phase == -2:
        otapp = ld(iw, H_F_TAU_APP)
        ou = ld(iw, H_F_U)
        for c in range(nf):
            st(fw, otapp + c, 0.0)
        for i in range(na):
            st(fw, otapp + ld(iw, oact + i), ld(fw, ou + i))
        for i in range(nf - nv):
            st(fw, otapp + nv + i, ld(fw, ou + na + i))
        return 0
    otau = ld(iw, H_F_TAU)
    oureq = ld(iw, H_F_UREQ)
    for i in range(nf - nv):
        st(fw, oureq + na + i, ld(fw, otau + nv + i))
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
#: a compound model's frame block (bound at ``H_ADDR_FRAMES``, the frames block behind it)
COMPOUND_BLOCKS = {"compound_frames": frames_c}
