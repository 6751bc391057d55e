"""The bilateral coupling manifolds in the compiled step (encoders in :mod:`.encode_couplings`).

:func:`eval_coupling` evaluates, exactly as its Python class does (same operations in the same
order, its per-run state and its channel):

* :class:`~slidingmodes.manifolds.bilateral.PositionCoupling` with a row coordinate
  zeta = a . q: sigma = C zeta + zeta', J = a, drift C zeta' (``MK_POSITION_COUPLING``);
* :class:`~slidingmodes.manifolds.bilateral.ForceCoupling` with row coordinates (velocity row c,
  damped row m): the force error sum_j b_j F_j, the integral I_k (the running integrals
  ``<signal>@integral`` when the measurement carries them all, else I_{k-1} + dt sum_j b_j F_j),
  sigma = c . v - K_F (I_k - B_v (m . q - m . q(0))), J = c, drift
  -K_F ((I_k - I_{k-1}) / dt - B_v m . v) (``MK_FORCE_COUPLING``).

Both read scalar signals through the step's ``F``: value ``F[2 j]`` and presence ``F[2 j + 1]``
(1: the measurement has it) of the program's j-th scalar signal (``Program.scalars``).
"""

from __future__ import annotations

from numba import njit

from .jit_options import CALLEE
from .layout import (
    F_DT,
    H_F_CH,
    MK_POSITION_COUPLING,
    MN_CH_E,
    MN_F_ADM,
    MN_F_COMPL,
    MN_F_FMAP,
    MN_F_G,
    MN_F_S,
    MN_HAS_EPREV,
    MN_I_FAXES,
    MN_NF,
    MN_OVR_VALID,
)
from .memory import ld, st


@njit(cache=True, error_model="numpy", inline="always")
def _dot(fw, o, x, nv):  # pragma: no cover - compiled
    """row . x for the row of nv floats at fw[o]."""
    acc = 0.0
    for c in range(nv):
        acc += ld(fw, o + c) * x[c]
    return acc


@njit(cache=True, error_model="numpy", **CALLEE)
def eval_coupling(iw, fw, mrow, kind, q, v, F, nv, oJ, r0, osig, odr):  # pragma: no cover
    """One coupling manifold (module docstring) into row r0 of its level (J row at oJ)."""
    orow = ld(iw, mrow + MN_F_FMAP)
    for c in range(nv):
        st(fw, oJ + c, ld(fw, orow + c))
    vel = _dot(fw, orow, v, nv)
    ch = ld(iw, H_F_CH) + ld(iw, ld(iw, mrow + MN_CH_E))
    og = ld(iw, mrow + MN_F_G)
    st(iw, mrow + MN_OVR_VALID, 0)
    if kind == MK_POSITION_COUPLING:
        zeta = _dot(fw, orow, q, nv)
        C = ld(fw, og)
        st(fw, osig + r0, C * zeta + vel)
        st(fw, odr + r0, C * vel + 0.0)
        st(fw, ch, zeta)
        return
    nf = ld(iw, mrow + MN_NF)
    idx = ld(iw, mrow + MN_I_FAXES)
    ob = ld(iw, mrow + MN_F_ADM)
    eF = 0.0
    have_all = True
    for j in range(nf):
        eF += ld(fw, ob + j) * ld(F, 2 * ld(iw, idx + j))
        if ld(F, 2 * ld(iw, idx + nf + j) + 1) == 0.0:
            have_all = False
    s = ld(iw, mrow + MN_F_S)
    od = ld(iw, mrow + MN_F_COMPL)
    m = _dot(fw, od, q, nv)
    if ld(iw, mrow + MN_HAS_EPREV) == 0:  # ForceCoupling.reset: m(q(0)) at the first sample
        st(fw, s + 1, m)
        st(iw, mrow + MN_HAS_EPREV, 1)
    dt = ld(fw, F_DT)
    if have_all:
        integral = 0.0
        for j in range(nf):
            integral += ld(fw, ob + j) * ld(F, 2 * ld(iw, idx + nf + j))
    else:
        integral = ld(fw, s) + dt * eF
    rate = (integral - ld(fw, s)) / dt
    st(fw, s, integral)
    K_F = ld(fw, og)
    B_v = ld(fw, og + 1)
    st(fw, osig + r0, vel - K_F * (integral - B_v * (m - ld(fw, s + 1))))
    st(fw, odr + r0, 0.0 - K_F * (rate - B_v * _dot(fw, od, v, nv)))
    st(fw, ch, eF)
