"""The strict hierarchy of the compiled step (control.hierarchy.solve_hierarchy, eqs. (23), (29),
(36)): the dynamically consistent pseudo-inverse level by level, with the reference's rank-loss
rule (directions whose eigenvalue of the projected A_i = J_i P C_i is at most ``rank_tol`` times
the trace of the unprojected J_i P J_i^T are lost; a level with a loss takes the damped
solution U diag(s / (s^2 + mu^2)) U^T r, mu = ``damping`` x that trace).

How each level is solved (:func:`solve_level`), all giving the reference's numbers to rounding:

* a level whose A - rank_tol*scale*I has a Cholesky factor has every eigenvalue above the
  threshold: f = A^-1 r (Cholesky), and A^-1 for the projector;
* the lowest level otherwise: A = Q T Q^T (Householder), the number of lost directions by a
  Sturm count on T, and the damped solution through T as Re (T - i mu I)^-1 (no eigenvectors,
  no squared condition number);
* a rank-deficient level above the lowest: the eigen-decomposition (cyclic Jacobi), as the
  reference does, for the damped f and the inverse on the kept directions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from .jit_options import CALLEE
from .layout import (
    F_DAMPING,
    F_RANK_TOL,
    H_ADDR_HIER,
    H_F_A,
    H_F_AINV,
    H_F_C,
    H_F_M,
    H_F_NT,
    H_F_VK,
    H_F_X,
    H_F_Y,
    H_KMAX,
    H_NLEV,
    H_O_LEVELS,
    LV_DIM,
    LV_F_ASTORE,
    LV_F_D,
    LV_F_J,
    LV_F_JP,
    LV_F_RATIO,
    LV_I_SEL,
    LV_LOST,
    LV_SEL,
    LV_W,
)
from .linalg import (
    cholesky,
    cholesky_inverse,
    cholesky_solve,
    jacobi_eigh,
    reflect,
    row_times,
    sturm_count,
    tridiagonal_solve,
    tridiagonalize,
)
from .memory import call_part, ld, st


@njit(cache=True, error_model="numpy", inline="always")
def _solve_scalar(iw, fw, lrow, scale, oA, oAinv, ov):  # pragma: no cover - compiled
    """:func:`solve_level` of a 1 x 1 level (its first branch, on its own for the scalar level)."""
    mu = ld(fw, F_DAMPING) * scale
    thr = ld(fw, F_RANK_TOL) * scale
    orr = ov
    of = ov + ld(iw, H_KMAX)
    a = ld(fw, oA)
    st(fw, ld(iw, lrow + LV_F_RATIO), a / scale)
    if a <= thr:
        st(fw, of, ld(fw, orr) * (a / (a * a + mu * mu)) if a > 0 else 0.0)
        st(fw, oAinv, 0.0)
        return 1
    st(fw, of, ld(fw, orr) / a)
    st(fw, oAinv, 1.0 / a)
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def solve_level(iw, fw, lrow, k, last, free, scale, oA, oAinv, ov):  # pragma: no cover
    """f (at ov + k) of one level from A (k x k at oA, symmetrized) and r (at ov), the kept
    inverse Ainv (oAinv) if not the lowest level, and the lost rank (solve_hierarchy's rule:
    eigenvalues <= rank_tol * scale are lost; with a loss, f = U diag(s / (s^2 + mu^2)) U^T r).

    ``free``: directions the levels above left; a level with more rows surely loses rank.
    """
    tol = ld(fw, F_RANK_TOL)
    mu = ld(fw, F_DAMPING) * scale
    thr = tol * scale
    oL = oA + k * k
    oW = oL + k * k
    oV = oW + k * k
    km = ld(iw, H_KMAX)
    orr = ov
    of = ov + km
    os_ = ov + 2 * km
    od = ov + 3 * km
    oe = ov + 4 * km
    otmp = ov + 5 * km
    ob = ov + 6 * km
    oz = ov + 7 * km
    ol = ov + 8 * km  # 3 km
    if k == 1:
        return _solve_scalar(iw, fw, lrow, scale, oA, oAinv, ov)
    if k <= free and cholesky(fw, oA, k, thr, oL) and cholesky(fw, oA, k, 0.0, oL):
        cholesky_solve(fw, oL, k, orr, of)  # every eigenvalue above the threshold: A^-1 r
        if not last:
            cholesky_inverse(fw, oL, k, oW, oAinv)
        return 0
    if last:
        # A = Q T Q^T: count the lost directions on T, solve through T (no eigenvectors)
        tridiagonalize(fw, oA, k, oA, od, oe, ob)  # in place: A is not read after it
        lost = sturm_count(fw, od, oe, k, thr)
        for i in range(k):
            st(fw, oz + i, ld(fw, orr + i))
        reflect(fw, oA, k, ob, oz, np.bool_(True))
        if not tridiagonal_solve(fw, od, oe, k, mu if lost > 0 else 0.0, oz, of, ol):
            if lost == 0 and tridiagonal_solve(fw, od, oe, k, mu, oz, of, ol):
                lost = 0  # at the threshold: the damped solution
            else:  # not for finite A: the command is refused as non-finite (fault 2)
                for i in range(k):
                    st(fw, of + i, math.nan)
                return lost
        reflect(fw, oA, k, ob, of, np.bool_(False))
        return lost
    jacobi_eigh(fw, oA, k, oW, os_, oV)
    lost = 0
    for i in range(k):
        if not (ld(fw, os_ + i) > thr):
            lost += 1
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += ld(fw, oV + j * k + i) * ld(fw, orr + j)
        si = ld(fw, os_ + i)
        if lost == 0:
            st(fw, otmp + i, acc / si)
        else:
            sp = max(si, 0.0)
            st(fw, otmp + i, acc * sp / (sp * sp + mu * mu))
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += ld(fw, oV + i * k + j) * ld(fw, otmp + j)
        st(fw, of + i, acc)
    for i in range(k):
        for j in range(k):
            acc = 0.0
            for c in range(k):
                sc_ = ld(fw, os_ + c)
                if sc_ > thr:
                    acc += ld(fw, oV + i * k + c) / sc_ * ld(fw, oV + j * k + c)
            st(fw, oAinv + i * k + j, acc)
    return lost



@njit(cache=True, error_model="numpy", inline="always")
def _project(iw, fw, nv, li, k, last, oJ, oJP, sel, osel, oPN, oPCt, oA):  # pragma: no cover
    """PC^T = J PN (PN symmetric) and A = J PC of level ``li`` (a joint selection: rows of PN,
    read in place at the lowest level, where nothing changes PN after it)."""
    if sel and last:
        for i in range(k):
            jj = ld(iw, osel + i)
            for j in range(k):
                st(fw, oA + i * k + j, ld(fw, oPN + ld(iw, osel + j) * nv + jj))
    elif sel:
        for j in range(k):
            rs = oPN + ld(iw, osel + j) * nv
            rd = oPCt + j * nv
            for c in range(nv):
                st(fw, rd + c, ld(fw, rs + c))
        for i in range(k):
            jj = ld(iw, osel + i)
            for j in range(k):
                st(fw, oA + i * k + j, ld(fw, oPCt + j * nv + jj))
    elif li == 0:  # PN = P: PC^T = J P, already formed by the level (LV_F_JP)
        for i in range(k * nv):
            st(fw, oPCt + i, ld(fw, oJP + i))
    else:  # PC^T = J PN, row by row
        for j in range(k):
            row_times(fw, oJ + j * nv, oPN, nv, oPCt + j * nv)
    if not sel:
        for i in range(k):
            ri = oJ + i * nv
            for j in range(k):
                rj = oPCt + j * nv
                acc = 0.0
                for c in range(nv):
                    acc += ld(fw, ri + c) * ld(fw, rj + c)
                st(fw, oA + i * k + j, acc)


@njit(cache=True, error_model="numpy", inline="always")
def _update_projector(fw, nv, k, oPNr, oPN, oPCt, oYt, oAinv):  # pragma: no cover - compiled
    """PN <- PN - PC Ainv PC^T, PN read at ``oPNr`` (P itself below the first level) and
    written at ``oPN``: Y^T = Ainv PC^T, then a symmetric rank-k update (each entry summed in a
    register in the order of the terms: j, then i)."""
    for i in range(k):
        ry = oYt + i * nv
        for c in range(nv):
            acc = 0.0
            for j in range(k):
                x = ld(fw, oAinv + i * k + j)
                if x != 0.0:
                    acc = acc + (x * ld(fw, oPCt + j * nv + c))
            st(fw, ry + c, acc)
    for a in range(nv):
        ra = oPN + a * nv
        rr = oPNr + a * nv
        for c in range(a, nv):
            acc = ld(fw, rr + c)
            for i in range(k):
                acc = acc - (ld(fw, oPCt + i * nv + a) * ld(fw, oYt + i * nv + c))
            st(fw, ra + c, acc)
    for a in range(nv):
        for c in range(a + 1, nv):
            st(fw, oPN + c * nv + a, ld(fw, oPN + a * nv + c))


@njit(cache=True, error_model="numpy", inline="always")
def _scalar_level(iw, fw, nv, oP, otau):  # pragma: no cover - compiled
    """:func:`hierarchy` for one level of one joint (a 1-DOF controller, or a single joint
    task): the same operations on the same numbers without the projector work."""
    lrow = ld(iw, H_O_LEVELS)
    j = ld(iw, ld(iw, lrow + LV_I_SEL))
    oJ = ld(iw, lrow + LV_F_J)
    oJP = ld(iw, lrow + LV_F_JP)
    ov = ld(iw, H_F_VK)
    oA = ld(iw, H_F_A)
    for i in range(nv):
        st(fw, otau + i, 0.0)
    st(fw, oA, ld(fw, oP + j * nv + j))  # A = J P J^T
    scale = 0.0 + ld(fw, oJP + j)
    acc = 0.0
    for c in range(nv):
        acc += ld(fw, oJP + c) * ld(fw, otau + c)
    st(fw, ov, ld(fw, ld(iw, lrow + LV_F_D)) - acc)
    scale = max(scale, 1e-300)
    oas = ld(iw, lrow + LV_F_ASTORE)
    st(fw, oas, ld(fw, oA))
    st(fw, oas + 1, scale)
    of = ov + ld(iw, H_KMAX)
    if not math.isfinite(scale):  # a non-finite model: the command is refused (fault 2)
        lost = 0
        st(fw, of, math.nan)
    else:
        lost = _solve_scalar(iw, fw, lrow, scale, oA, ld(iw, H_F_AINV), ov)
    st(iw, lrow + LV_LOST, lost)
    fj = ld(fw, of)
    for c in range(nv):
        st(fw, otau + c, ld(fw, otau + c) + (ld(fw, oJ + c) * fj))


def hierarchy_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, nv, oP, otau, d_):  # pragma: no cover
    """control.hierarchy.solve_hierarchy(P, Js, targets, projector=False): tau at ``otau`` for
    ``nv`` joints with the inverse inertia P at ``oP`` (q, v, F, t unused): the C block
    ``hierarchy`` (:mod:`.parts`; called by address from the step kernel and, through
    :func:`hierarchy`, from :mod:`.limited`). Compiled only as its C function: its code goes
    through LLVM once (a jitted body under a C wrapper went through twice, and again in every
    caller that linked it).

    Written with PN = P N_{<i}^T (symmetric, since P N^T = N P N^T) in place of N_{<i}^T: the
    torque columns C_i = N_{<i}^T J_i^T give P C_i = PN J_i^T =: PC, hence A_i = J_i P C_i =
    J_i PC, tau_i = C_i f_i = M (PC f_i) (J_i^T f_i at the first level) and
    P N_{<=i}^T = PN - PC A_i^+ PC^T: the reference's quantities in fewer products. PC is
    kept transposed (k x nv) so that every inner loop runs over contiguous rows.
    """
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nlev = ld(iw, H_NLEV)
    lrow0 = ld(iw, H_O_LEVELS)
    if nlev == 1 and ld(iw, lrow0 + LV_DIM) == 1 and ld(iw, lrow0 + LV_SEL) == 1:
        _scalar_level(iw, fw, nv, oP, otau)
        return 0
    km = ld(iw, H_KMAX)
    for i in range(nv):
        st(fw, otau + i, 0.0)
    oPN = ld(iw, H_F_NT)  # nv x nv
    oPCt = ld(iw, H_F_C)  # k x nv
    oYt = ld(iw, H_F_Y)  # k x nv
    oA = ld(iw, H_F_A)
    oAinv = ld(iw, H_F_AINV)
    ov = ld(iw, H_F_VK)
    oM = ld(iw, H_F_M)
    og = ld(iw, H_F_X)  # nv: PC f
    free = nv
    for li in range(nlev):
        lrow = ld(iw, H_O_LEVELS) + li * LV_W
        k = ld(iw, lrow + LV_DIM)
        last = li == nlev - 1
        oJ = ld(iw, lrow + LV_F_J)
        oJP = ld(iw, lrow + LV_F_JP)
        otg = ld(iw, lrow + LV_F_D)
        sel = ld(iw, lrow + LV_SEL) == 1
        osel = ld(iw, lrow + LV_I_SEL)
        oPNr = oP if li == 0 else oPN  # PN = P at the first level: read in place
        _project(iw, fw, nv, li, k, last, oJ, oJP, sel, osel, oPNr, oPCt, oA)
        # reference scale: trace of the unprojected J P J^T; r = target - J P tau
        scale = 0.0
        for i in range(k):
            ri = oJP + i * nv
            if sel:
                scale += ld(fw, ri + ld(iw, osel + i))
            else:
                rj = oJ + i * nv
                acc = 0.0
                for c in range(nv):
                    acc += ld(fw, ri + c) * ld(fw, rj + c)
                scale += acc
            acc = 0.0
            for c in range(nv):
                acc += ld(fw, ri + c) * ld(fw, otau + c)
            st(fw, ov + i, ld(fw, otg + i) - acc)
        scale = max(scale, 1e-300)
        if not (sel and li > 0):  # a selection of the symmetric PN below the first level is
            for i in range(k):  # symmetric already (bit for bit)
                for j in range(i + 1, k):
                    m = 0.5 * (ld(fw, oA + i * k + j) + ld(fw, oA + j * k + i))
                    st(fw, oA + i * k + j, m)
                    st(fw, oA + j * k + i, m)
        oas = ld(iw, lrow + LV_F_ASTORE)
        for i in range(k * k):
            st(fw, oas + i, ld(fw, oA + i))
        st(fw, oas + k * k, scale)
        of = ov + km
        if not math.isfinite(scale):  # a non-finite model: the command is refused (fault 2)
            lost = 0
            for i in range(k):
                st(fw, of + i, math.nan)
        else:
            lost = solve_level(iw, fw, lrow, k, last, free, scale, oA, oAinv, ov)
        free -= k - lost
        st(iw, lrow + LV_LOST, lost)
        if li == 0:  # C = J^T (each entry summed over j in order in a register)
            for c in range(nv):
                acc = ld(fw, otau + c)
                for j in range(k):
                    acc = acc + (ld(fw, oJ + j * nv + c) * ld(fw, of + j))
                st(fw, otau + c, acc)
        else:  # C f = M (PC f)
            for c in range(nv):
                acc = 0.0
                for j in range(k):
                    pc = oPNr + ld(iw, osel + j) * nv if sel and last else oPCt + j * nv
                    acc = acc + (ld(fw, pc + c) * ld(fw, of + j))
                st(fw, og + c, acc)
            for a in range(nv):
                ra = oM + a * nv
                acc = 0.0
                for c in range(nv):
                    acc += ld(fw, ra + c) * ld(fw, og + c)
                st(fw, otau + a, ld(fw, otau + a) + (acc))
        if last:
            break
        _update_projector(fw, nv, k, oPNr, oPN, oPCt, oYt, oAinv)
    return 0


@njit(cache=True, error_model="numpy", **CALLEE)
def hierarchy(iw, fw, nv, oP, otau):  # pragma: no cover - compiled
    """:func:`hierarchy_c` on arrays, by address (``H_ADDR_HIER``, bound by :mod:`.parts` for
    every program that may call it): the entry of :mod:`.limited`, which so does not link the
    hierarchy's code into its own block."""
    call_part(ld(iw, H_ADDR_HIER), iw, fw, fw, fw, fw, 0.0, nv, oP, otau, nv)


@njit(cache=True, error_model="numpy", forceinline=True)
def solve_hierarchy(iw, fw, t, q, v, F, nv, oP, otau):  # pragma: no cover - compiled
    """The hierarchy as the step kernel calls it: one scalar joint level here, any other
    hierarchy through its C block (:func:`hierarchy_c`, compiled on first use)."""
    lrow0 = ld(iw, H_O_LEVELS)
    if ld(iw, H_NLEV) == 1 and ld(iw, lrow0 + LV_DIM) == 1 and ld(iw, lrow0 + LV_SEL) == 1:
        _scalar_level(iw, fw, nv, oP, otau)
    else:
        call_part(ld(iw, H_ADDR_HIER), iw, fw, q, v, F, t, nv, oP, otau, nv)

