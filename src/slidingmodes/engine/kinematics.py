"""Compiled kinematic ingredients of the fast controller step: frames, task maps, references.

These numba kernels read the Pinocchio ``Data`` that ``crba`` (world convention) and ``rnea(q, v, 0)``
filled (:meth:`~.step.FastStep.compute`; through
raw addresses of its Eigen buffers, checked once by :mod:`.step`) and write into the flat
workspace ``fw`` (float64) described by the integer program ``iw`` (int64). They reproduce, term
for term, what the Python task maps compute through the Pinocchio bindings:

* frames (:func:`eval_frames`): the frame placement oMf = oMi * iMf, the 6 x nv frame Jacobian in
  LOCAL_WORLD_ALIGNED (``getFrameJacobian``: the world joint Jacobians ``data.J`` shifted to the
  frame origin, columns outside the frame's support set to zero) and J' v, the classical
  acceleration of the frame at q'' = 0 in LOCAL_WORLD_ALIGNED (``getFrameClassicalAcceleration``
  from ``data.v`` and ``data.a`` of the parent joint; here ``data.a`` = ``data.a_gf`` + R^T g);
* task maps (:func:`task_c`): ``JointTask``, ``FramePosition``, ``FrameOrientation``
  (SO(3) log and the left-Jacobian inverse of :mod:`slidingmodes.manifolds.frame`), ``FramePose``,
  ``PointOnPlane``, ``FrameDistance``, ``AxisAlignment`` -- x (k,), J (k, nv), J' v (k,);
* references (:func:`eval_reference`): ``Constant``, ``Sinusoid``, ``Circle``, ``Ramp``,
  ``Waypoints`` (the cubic spline's coefficients) and sums of these.

The tables they read are described in :mod:`.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from ..manifolds.frame import chart_coefficients
from .jit_options import CALLEE
from .layout import (
    FR_COLS,
    FR_JOINT,
    FR_OUT,
    FR_PLACE,
    FR_W,
    H_ADDR_J,
    H_ADDR_TASK,
    H_ADDR_TERMS,
    H_F_SC,
    H_NFRAMES,
    H_NQ,
    H_NV,
    H_O_FRAMES,
    H_O_JOINTS,
    JA_A,
    JA_P,
    JA_R,
    JA_V,
    JA_W,
    R_CIRCLE,
    R_CONSTANT,
    R_RAMP,
    R_SINUSOID,
    R_SPLINE,
    RT_DIM,
    RT_N,
    RT_PF,
    RT_TYPE,
    RT_W,
    T_AXIS,
    T_DISTANCE,
    T_JOINT,
    T_ORIENTATION,
    T_PLANE,
    T_POSE,
    T_POSITION,
    TASK_COINCIDE,
    TASK_NEAR_PI,
    TASK_OK,
    TK_DIM,
    TK_FA,
    TK_FB,
    TK_PF,
    TK_PI,
    TK_TYPE,
)
from .memory import call_part, ld, peek, st

#: FrameOrientation refuses |x| > pi - PI_MARGIN (same value as manifolds.frame.PI_MARGIN)
PI_MARGIN = 1e-3


# ------------------------------------------------------------------------------------------------
def eval_frames(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a_, b_, c_, d_):  # pragma: no cover - compiled
    """Placement, LWA Jacobian and J' v of every frame of the program (see module docstring):
    the C block ``frames`` (:func:`~.memory.call_part`).

    Compiled only as its C block (:mod:`.parts`): a jitted body under a C wrapper went through
    LLVM twice (its own library, then linked into the wrapper's).
    """
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    o_frames, n_frames, o_joints = iw[H_O_FRAMES], iw[H_NFRAMES], iw[H_O_JOINTS]
    addr_J, nv = iw[H_ADDR_J], iw[H_NV]
    for f in range(n_frames):
        row = o_frames + f * FR_W
        ja = o_joints + ld(iw, row + FR_JOINT) * JA_W
        aR = ld(iw, ja + JA_R)  # column-major: R[a, b] at a + 3 b
        aP = ld(iw, ja + JA_P)
        aV = ld(iw, ja + JA_V)
        aA = ld(iw, ja + JA_A)
        pl = ld(iw, row + FR_PLACE)
        out = ld(iw, row + FR_OUT)
        cols = ld(iw, row + FR_COLS)
        # oMf: R = R_i R_if, p = p_i + R_i t_if
        for a in range(3):
            r0 = peek(aR, a)
            r1 = peek(aR, a + 3)
            r2 = peek(aR, a + 6)
            st(fw, out + a, peek(aP, a) + (r0 * ld(fw, pl + 9) + r1 * ld(fw, pl + 10) + r2 * ld(fw, pl + 11)))
            for b in range(3):
                st(fw, out + 3 + 3 * a + b,
                   r0 * ld(fw, pl + b) + r1 * ld(fw, pl + 3 + b) + r2 * ld(fw, pl + 6 + b))
        px = ld(fw, out)
        py = ld(fw, out + 1)
        pz = ld(fw, out + 2)
        oj = out + 12
        for c in range(nv):
            if ld(iw, cols + c) == 0:
                for r in range(6):
                    st(fw, oj + r * nv + c, 0.0)
                continue
            lx = peek(addr_J, 6 * c)
            ly = peek(addr_J, 6 * c + 1)
            lz = peek(addr_J, 6 * c + 2)
            wx = peek(addr_J, 6 * c + 3)
            wy = peek(addr_J, 6 * c + 4)
            wz = peek(addr_J, 6 * c + 5)
            # linear velocity of the frame origin: v_o + w x p
            st(fw, oj + c, lx + (wy * pz - wz * py))
            st(fw, oj + nv + c, ly + (wz * px - wx * pz))
            st(fw, oj + 2 * nv + c, lz + (wx * py - wy * px))
            st(fw, oj + 3 * nv + c, wx)
            st(fw, oj + 4 * nv + c, wy)
            st(fw, oj + 5 * nv + c, wz)
        # J' v: classical acceleration of the frame origin at q'' = 0 (joint axes, then world).
        # The joint's bias acceleration a = a_gf + R^T g: rnea's a_gf (which starts from -g at
        # the root) without the gravity term (the angular parts are equal).
        tx = ld(fw, pl + 9)
        ty = ld(fw, pl + 10)
        tz = ld(fw, pl + 11)
        g0 = ld(fw, pl + 12)
        g1 = ld(fw, pl + 13)
        g2 = ld(fw, pl + 14)
        wx = peek(aV, 3)
        wy = peek(aV, 4)
        wz = peek(aV, 5)
        ax = peek(aA, 3)
        ay = peek(aA, 4)
        az = peek(aA, 5)
        alx = peek(aA, 0) + (peek(aR, 0) * g0 + peek(aR, 1) * g1 + peek(aR, 2) * g2)
        aly = peek(aA, 1) + (peek(aR, 3) * g0 + peek(aR, 4) * g1 + peek(aR, 5) * g2)
        alz = peek(aA, 2) + (peek(aR, 6) * g0 + peek(aR, 7) * g1 + peek(aR, 8) * g2)
        vlx = peek(aV, 0) + (wy * tz - wz * ty)
        vly = peek(aV, 1) + (wz * tx - wx * tz)
        vlz = peek(aV, 2) + (wx * ty - wy * tx)
        clx = alx + (ay * tz - az * ty) + (wy * vlz - wz * vly)
        cly = aly + (az * tx - ax * tz) + (wz * vlx - wx * vlz)
        clz = alz + (ax * ty - ay * tx) + (wx * vly - wy * vlx)
        oa = oj + 6 * nv
        for a in range(3):
            r0 = peek(aR, a)
            r1 = peek(aR, a + 3)
            r2 = peek(aR, a + 6)
            st(fw, oa + a, r0 * clx + r1 * cly + r2 * clz)
            st(fw, oa + 3 + a, r0 * ax + r1 * ay + r2 * az)
    return 0


# ------------------------------------------------------------------------------------------------
#: c(theta) of Jl^-1 and c'(theta)/theta: the reference's own function, compiled (inlined)
_c_coeffs = njit(cache=True, error_model="numpy", inline="always")(chart_coefficients)


@njit(cache=True, error_model="numpy", **CALLEE)
def _skew(fw, ox, oS):  # pragma: no cover - compiled
    """[x]_x (3 x 3, row-major at oS) of the 3-vector at ox."""
    st(fw, oS, 0.0)
    st(fw, oS + 1, -ld(fw, ox + 2))
    st(fw, oS + 2, ld(fw, ox + 1))
    st(fw, oS + 3, ld(fw, ox + 2))
    st(fw, oS + 4, 0.0)
    st(fw, oS + 5, -ld(fw, ox))
    st(fw, oS + 6, -ld(fw, ox + 1))
    st(fw, oS + 7, ld(fw, ox))
    st(fw, oS + 8, 0.0)


@njit(cache=True, error_model="numpy", **CALLEE)
def _orientation(fw, out, pf, v, nv, ox, oJ, ojd, r0, sc):  # pragma: no cover - compiled
    """FrameOrientation into rows r0..r0+2 of x (ox), J (oJ, rows of nv) and J' v (ojd);
    ``sc``: offset of 60 floats of scratch. Returns a task status."""
    oRm = sc
    for a in range(3):
        for b in range(3):
            t = 0.0
            for k in range(3):
                t += ld(fw, out + 3 + 3 * a + k) * ld(fw, pf + 3 * b + k)
            st(fw, oRm + 3 * a + b, t)
    wx = 0.5 * (ld(fw, oRm + 7) - ld(fw, oRm + 5))
    wy = 0.5 * (ld(fw, oRm + 2) - ld(fw, oRm + 6))
    wz = 0.5 * (ld(fw, oRm + 3) - ld(fw, oRm + 1))
    s = math.sqrt(wx * wx + wy * wy + wz * wz)
    theta = math.atan2(s, 0.5 * (ld(fw, oRm) + ld(fw, oRm + 4) + ld(fw, oRm + 8) - 1.0))
    if theta > math.pi - PI_MARGIN:
        st(fw, sc, theta)
        return TASK_NEAR_PI
    ratio = theta / s if s > 0.0 else 1.0
    oxv = sc + 9
    st(fw, oxv, ratio * wx)
    st(fw, oxv + 1, ratio * wy)
    st(fw, oxv + 2, ratio * wz)
    th = math.sqrt(ld(fw, oxv) ** 2 + ld(fw, oxv + 1) ** 2 + ld(fw, oxv + 2) ** 2)
    c, c1 = _c_coeffs(th)
    oS = sc + 12
    oS2 = sc + 21
    oLi = sc + 30
    _skew(fw, oxv, oS)
    for a in range(3):
        for b in range(3):
            t = 0.0
            for k in range(3):
                t += ld(fw, oS + 3 * a + k) * ld(fw, oS + 3 * k + b)
            st(fw, oS2 + 3 * a + b, t)
    for a in range(3):
        for b in range(3):
            st(fw, oLi + 3 * a + b, ((1.0 if a == b else 0.0) - 0.5 * ld(fw, oS + 3 * a + b)
                                   + c * ld(fw, oS2 + 3 * a + b)))
    oj = out + 12
    ow = sc + 39  # world angular velocity J_w v
    for a in range(3):
        t = 0.0
        for col in range(nv):
            t += ld(fw, oj + (3 + a) * nv + col) * ld(v, col)
        st(fw, ow + a, t)
    oxd = sc + 42
    for a in range(3):
        st(fw, oxd + a, (ld(fw, oLi + 3 * a) * ld(fw, ow) + ld(fw, oLi + 3 * a + 1) * ld(fw, ow + 1)
                       + ld(fw, oLi + 3 * a + 2) * ld(fw, ow + 2)))
    oSd = sc + 45
    _skew(fw, oxd, oSd)
    xxd = ld(fw, oxv) * ld(fw, oxd) + ld(fw, oxv + 1) * ld(fw, oxd + 1) + ld(fw, oxv + 2) * ld(fw, oxd + 2)
    oa = oj + 6 * nv
    for a in range(3):
        st(fw, ox + r0 + a, ld(fw, oxv + a))
        acc = 0.0
        for b in range(3):
            sds = 0.0
            for k in range(3):
                sds += (ld(fw, oSd + 3 * a + k) * ld(fw, oS + 3 * k + b)
                        + ld(fw, oS + 3 * a + k) * ld(fw, oSd + 3 * k + b))
            rate = -0.5 * ld(fw, oSd + 3 * a + b) + (c1 * xxd) * ld(fw, oS2 + 3 * a + b) + c * sds
            acc += ld(fw, oLi + 3 * a + b) * ld(fw, oa + 3 + b) + rate * ld(fw, ow + b)
        st(fw, ojd + r0 + a, acc)
        l0 = ld(fw, oLi + 3 * a)
        l1 = ld(fw, oLi + 3 * a + 1)
        l2 = ld(fw, oLi + 3 * a + 2)
        rj = oJ + (r0 + a) * nv
        for col in range(nv):
            st(fw, rj + col, (l0 * ld(fw, oj + 3 * nv + col) + l1 * ld(fw, oj + 4 * nv + col)
                            + l2 * ld(fw, oj + 5 * nv + col)))
    return TASK_OK


@njit(cache=True, error_model="numpy", forceinline=True)
def joint_task(iw, fw, row, q, nv, ox, oJ, ojd):  # pragma: no cover - compiled
    """JointTask: x = q[indices], J the selection rows, J' v = 0 (small: inlined by callers)."""
    pi = ld(iw, row + TK_PI)
    for i in range(ld(iw, row + TK_DIM)):
        j = ld(iw, pi + i)
        st(fw, ox + i, ld(q, j))
        for col in range(nv):
            st(fw, oJ + i * nv + col, 0.0)
        st(fw, oJ + i * nv + j, 1.0)
        st(fw, ojd + i, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _distance(iw, fw, row, o_frames, v, nv, out, pf, ox, oJ, ojd):  # pragma: no cover - compiled
    """FrameDistance: x = |p_a - p_b| - d, its J and J' v (TASK_COINCIDE at coincident frames)."""
    oj = out + 12
    oa = oj + 6 * nv
    outb = ld(iw, o_frames + ld(iw, row + TK_FB) * FR_W + FR_OUT)
    ojb = outb + 12
    oab = ojb + 6 * nv
    r0 = ld(fw, out) - ld(fw, outb)
    r1 = ld(fw, out + 1) - ld(fw, outb + 1)
    r2 = ld(fw, out + 2) - ld(fw, outb + 2)
    nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if nr < 1e-12:
        return TASK_COINCIDE
    u0 = r0 / nr
    u1 = r1 / nr
    u2 = r2 / nr
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for col in range(nv):
        w0 += (ld(fw, oj + col) - ld(fw, ojb + col)) * ld(v, col)
        w1 += (ld(fw, oj + nv + col) - ld(fw, ojb + nv + col)) * ld(v, col)
        w2 += (ld(fw, oj + 2 * nv + col) - ld(fw, ojb + 2 * nv + col)) * ld(v, col)
    uw = u0 * w0 + u1 * w1 + u2 * w2
    ww = w0 * w0 + w1 * w1 + w2 * w2
    ua = (u0 * (ld(fw, oa) - ld(fw, oab)) + u1 * (ld(fw, oa + 1) - ld(fw, oab + 1))
          + u2 * (ld(fw, oa + 2) - ld(fw, oab + 2)))
    st(fw, ox, nr - ld(fw, pf))
    st(fw, ojd, ua + (ww - uw * uw) / nr)
    for col in range(nv):
        st(fw, oJ + col, (u0 * (ld(fw, oj + col) - ld(fw, ojb + col))
                        + u1 * (ld(fw, oj + nv + col) - ld(fw, ojb + nv + col))
                        + u2 * (ld(fw, oj + 2 * nv + col) - ld(fw, ojb + 2 * nv + col))))
    return TASK_OK


def task_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t_, row, ox, oJ, ojd):  # pragma: no cover
    """Task coordinates x (k, at ox), J (k x nv, row-major at oJ) and J' v (k, at ojd) of the
    task at iw offset ``row`` (64 floats of scratch at ``H_F_SC``; F and t unused). Returns a
    status. The C block ``task`` (:mod:`.parts`; called by address from the manifolds and,
    through :func:`eval_task`, from :mod:`.limited`), compiled only as its C function."""
    iw = carray(iwp, niw)
    fw = carray(fwp, nfw)
    nv = iw[H_NV]
    q = carray(qp, iw[H_NQ])
    v = carray(vp, nv)
    o_frames = iw[H_O_FRAMES]
    sc = iw[H_F_SC]
    kind = ld(iw, row + TK_TYPE)
    dim = ld(iw, row + TK_DIM)
    pf = ld(iw, row + TK_PF)
    out = 0
    if ld(iw, row + TK_FA) >= 0:
        out = ld(iw, o_frames + ld(iw, row + TK_FA) * FR_W + FR_OUT)
    oj = out + 12
    oa = oj + 6 * nv
    if kind == T_JOINT:
        joint_task(iw, fw, row, q, nv, ox, oJ, ojd)
        return TASK_OK
    if kind == T_POSITION or kind == T_POSE:
        npos = dim if kind == T_POSITION else 3
        for i in range(npos):
            if kind == T_POSITION:
                s0 = ld(fw, pf + 3 * i)
                s1 = ld(fw, pf + 3 * i + 1)
                s2 = ld(fw, pf + 3 * i + 2)
            else:
                s0 = 1.0 if i == 0 else 0.0
                s1 = 1.0 if i == 1 else 0.0
                s2 = 1.0 if i == 2 else 0.0
            st(fw, ox + i, s0 * ld(fw, out) + s1 * ld(fw, out + 1) + s2 * ld(fw, out + 2))
            st(fw, ojd + i, s0 * ld(fw, oa) + s1 * ld(fw, oa + 1) + s2 * ld(fw, oa + 2))
            rj = oJ + i * nv
            for col in range(nv):
                st(fw, rj + col, (s0 * ld(fw, oj + col) + s1 * ld(fw, oj + nv + col)
                                + s2 * ld(fw, oj + 2 * nv + col)))
        if kind == T_POSE:
            return _orientation(fw, out, pf, v, nv, ox, oJ, ojd, np.int64(3), sc)
        return TASK_OK
    if kind == T_ORIENTATION:
        return _orientation(fw, out, pf, v, nv, ox, oJ, ojd, np.int64(0), sc)
    if kind == T_PLANE:
        n0 = ld(fw, pf)
        n1 = ld(fw, pf + 1)
        n2 = ld(fw, pf + 2)
        st(fw, ox, (n0 * (ld(fw, out) - ld(fw, pf + 3)) + n1 * (ld(fw, out + 1) - ld(fw, pf + 4))
                  + n2 * (ld(fw, out + 2) - ld(fw, pf + 5))))
        st(fw, ojd, n0 * ld(fw, oa) + n1 * ld(fw, oa + 1) + n2 * ld(fw, oa + 2))
        for col in range(nv):
            st(fw, oJ + col, n0 * ld(fw, oj + col) + n1 * ld(fw, oj + nv + col)
               + n2 * ld(fw, oj + 2 * nv + col))
        return TASK_OK
    if kind == T_DISTANCE:
        return _distance(iw, fw, row, o_frames, v, nv, out, pf, ox, oJ, ojd)
    if kind == T_AXIS:
        a0 = ld(fw, pf)
        a1 = ld(fw, pf + 1)
        a2 = ld(fw, pf + 2)
        c0 = ld(fw, out + 3) * a0 + ld(fw, out + 4) * a1 + ld(fw, out + 5) * a2
        c1 = ld(fw, out + 6) * a0 + ld(fw, out + 7) * a1 + ld(fw, out + 8) * a2
        c2 = ld(fw, out + 9) * a0 + ld(fw, out + 10) * a1 + ld(fw, out + 11) * a2
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for col in range(nv):
            w0 += ld(fw, oj + 3 * nv + col) * ld(v, col)
            w1 += ld(fw, oj + 4 * nv + col) * ld(v, col)
            w2 += ld(fw, oj + 5 * nv + col) * ld(v, col)
        al0 = ld(fw, oa + 3)
        al1 = ld(fw, oa + 4)
        al2 = ld(fw, oa + 5)
        # alpha x c + w x (w x c)
        wc0 = w1 * c2 - w2 * c1
        wc1 = w2 * c0 - w0 * c2
        wc2 = w0 * c1 - w1 * c0
        g0 = (al1 * c2 - al2 * c1) + (w1 * wc2 - w2 * wc1)
        g1 = (al2 * c0 - al0 * c2) + (w2 * wc0 - w0 * wc2)
        g2 = (al0 * c1 - al1 * c0) + (w0 * wc1 - w1 * wc0)
        for i in range(2):
            b0 = ld(fw, pf + 3 + 3 * i)
            b1 = ld(fw, pf + 4 + 3 * i)
            b2 = ld(fw, pf + 5 + 3 * i)
            st(fw, ox + i, b0 * c0 + b1 * c1 + b2 * c2)
            st(fw, ojd + i, b0 * g0 + b1 * g1 + b2 * g2)
            # row i of -B [c]x J_w: -(b_i^T [c]x) = (c x b_i)^T
            e0 = c1 * b2 - c2 * b1
            e1 = c2 * b0 - c0 * b2
            e2 = c0 * b1 - c1 * b0
            rj = oJ + i * nv
            for col in range(nv):
                st(fw, rj + col, (e0 * ld(fw, oj + 3 * nv + col) + e1 * ld(fw, oj + 4 * nv + col)
                                + e2 * ld(fw, oj + 5 * nv + col)))
        return TASK_OK
    return TASK_OK


# ------------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", forceinline=True)
def eval_reference(iw, fw, o_terms, start, count, t, o_r, o_rd, o_rdd):  # pragma: no cover
    """r, r', r'' (dim each, at fw offsets o_r, o_rd, o_rdd) of the sum of the reference terms
    start..start+count-1 at time t [s]."""
    dim = ld(iw, o_terms + start * RT_W + RT_DIM)
    for i in range(dim):
        st(fw, o_r + i, 0.0)
        st(fw, o_rd + i, 0.0)
        st(fw, o_rdd + i, 0.0)
    for term in range(start, start + count):
        row = o_terms + term * RT_W
        kind = ld(iw, row + RT_TYPE)
        pf = ld(iw, row + RT_PF)
        if kind == R_CONSTANT:
            for i in range(dim):
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + i)))
        elif kind == R_SINUSOID:
            for i in range(dim):
                a = ld(fw, pf + dim + i)
                w = ld(fw, pf + 2 * dim + i)
                arg = w * t + ld(fw, pf + 3 * dim + i)
                c = math.cos(arg)
                s = math.sin(arg)
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + i) + a * c))
                st(fw, o_rd + i, ld(fw, o_rd + i) + (-a * w * s))
                st(fw, o_rdd + i, ld(fw, o_rdd + i) + (-a * w * w * c))
        else:  # Circle, Ramp, Waypoints: compiled on their own (terms_c)
            call_part(ld(iw, H_ADDR_TERMS), iw, fw, fw, fw, fw, t, row, o_r, o_rd, o_rdd)


@njit(cache=True, error_model="numpy", inline="always")
def _other_term(fw, kind, pf, m, dim, t, o_r, o_rd, o_rdd):  # pragma: no cover - compiled
    """Add a Circle, Ramp or Waypoints term (m: its breakpoints) at t to r, r', r''."""
    if kind == R_CIRCLE:
        rad = ld(fw, pf + dim)
        om = ld(fw, pf + dim + 1)
        a = om * t + ld(fw, pf + dim + 2)
        c = math.cos(a)
        s = math.sin(a)
        ou = pf + dim + 3
        ow = ou + dim
        rw = rad * om
        mrww = -rad * om * om
        for i in range(dim):
            u = ld(fw, ou + i)
            w = ld(fw, ow + i)
            st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + i) + rad * (c * u + s * w)))
            st(fw, o_rd + i, ld(fw, o_rd + i) + (rw * (-s * u + c * w)))
            st(fw, o_rdd + i, ld(fw, o_rdd + i) + (mrww * (c * u + s * w)))
    elif kind == R_RAMP:
        t0 = ld(fw, pf + 2 * dim)
        dur = ld(fw, pf + 2 * dim + 1)
        s = min(max((t - t0) / dur, 0.0), 1.0)
        if s <= 0.0:
            for i in range(dim):
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + i)))
        elif s >= 1.0:
            for i in range(dim):
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + dim + i)))
        else:
            s2 = s * s
            s3 = s2 * s
            p = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
            dp = (30 * s2 - 60 * s3 + 30 * s3 * s) / dur
            ddp = (60 * s - 180 * s2 + 120 * s3) / (dur * dur)
            for i in range(dim):
                s0 = ld(fw, pf + i)
                dd = ld(fw, pf + dim + i) - s0
                st(fw, o_r + i, ld(fw, o_r + i) + (s0 + p * dd))
                st(fw, o_rd + i, ld(fw, o_rd + i) + (dp * dd))
                st(fw, o_rdd + i, ld(fw, o_rdd + i) + (ddp * dd))
    elif kind == R_SPLINE:
        if t <= ld(fw, pf):
            for i in range(dim):
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + m + i)))
        elif t >= ld(fw, pf + m - 1):
            for i in range(dim):
                st(fw, o_r + i, ld(fw, o_r + i) + (ld(fw, pf + m + dim + i)))
        else:
            k = 0
            while k < m - 2 and t >= ld(fw, pf + k + 1):
                k += 1
            dx = t - ld(fw, pf + k)
            oc = pf + m + 2 * dim
            stride = (m - 1) * dim
            for i in range(dim):
                c0 = ld(fw, oc + k * dim + i)
                c1 = ld(fw, oc + stride + k * dim + i)
                c2 = ld(fw, oc + 2 * stride + k * dim + i)
                c3 = ld(fw, oc + 3 * stride + k * dim + i)
                st(fw, o_r + i, ld(fw, o_r + i) + (((c0 * dx + c1) * dx + c2) * dx + c3))
                st(fw, o_rd + i, ld(fw, o_rd + i) + ((3.0 * c0 * dx + 2.0 * c1) * dx + c2))
                st(fw, o_rdd + i, ld(fw, o_rdd + i) + (6.0 * c0 * dx + 2.0 * c1))


@njit(cache=True, error_model="numpy", **CALLEE)
def eval_task(iw, fw, row, o_frames, q, v, nv, ox, oJ, ojd, sc):  # pragma: no cover - compiled
    """:func:`task_c` on arrays, by address (``H_ADDR_TASK``, bound by :mod:`.parts` for every
    program that may call it): the entry of :mod:`.limited`, which so does not link the task
    maps' code into its own block. ``o_frames``, ``nv`` and ``sc`` must be the program's own
    (``H_O_FRAMES``, ``H_NV``, ``H_F_SC``: what :func:`task_c` reads)."""
    return call_part(ld(iw, H_ADDR_TASK), iw, fw, q, v, v, 0.0, row, ox, oJ, ojd)


# ---- the blocks compiled on their own (C functions, :mod:`.parts`) -----------------------------
def terms_c(iwp, niw, fwp, nfw, qp, vp, Fp, nF, t, a, b, c, d):  # pragma: no cover - compiled
    """:func:`_other_term` of the reference term at row ``a`` into r (``b``), r' (``c``), r''
    (``d``) at time ``t``, as a C block."""
    iw = carray(iwp, niw)
    _other_term(carray(fwp, nfw), iw[a + RT_TYPE], iw[a + RT_PF], iw[a + RT_N], iw[a + RT_DIM], t,
                b, c, d)
    return 0
