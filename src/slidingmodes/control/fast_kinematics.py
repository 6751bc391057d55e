"""Compiled kinematic ingredients of the fast controller step: frames, task maps, references.

These numba kernels read the Pinocchio ``Data`` that ``computeAllTerms(q, v)`` filled (through
raw addresses of its Eigen buffers, checked once by :mod:`.fast_step`) and write into the flat
workspace ``fw`` (float64) described by the integer program ``iw`` (int64). They reproduce, term
for term, what the Python task maps compute through the Pinocchio bindings:

* frames (:func:`eval_frames`): the frame placement oMf = oMi * iMf, the 6 x nv frame Jacobian in
  LOCAL_WORLD_ALIGNED (``getFrameJacobian``: the world joint Jacobians ``data.J`` shifted to the
  frame origin, columns outside the frame's support set to zero) and J' v, the classical
  acceleration of the frame at q'' = 0 in LOCAL_WORLD_ALIGNED (``getFrameClassicalAcceleration``
  from ``data.v`` and ``data.a`` of the parent joint);
* task maps (:func:`eval_task`): ``JointTask``, ``FramePosition``, ``FrameOrientation``
  (SO(3) log and the left-Jacobian inverse of :mod:`slidingmodes.manifolds.frame`), ``FramePose``,
  ``PointOnPlane``, ``FrameDistance``, ``AxisAlignment`` -- x (k,), J (k, nv), J' v (k,);
* references (:func:`eval_reference`): ``Constant``, ``Sinusoid``, ``Circle``, ``Ramp``,
  ``Waypoints`` (the cubic spline's coefficients) and sums of these.

The tables they read are described in :mod:`.fast_layout`.
"""

from __future__ import annotations

import math
from typing import Any

from numba import carray, njit, types
from numba.extending import intrinsic

from .fast_layout import (
    FR_COLS,
    FR_JOINT,
    FR_OUT,
    FR_PLACE,
    FR_W,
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

#: FrameOrientation refuses |x| > pi - PI_MARGIN (same value as manifolds.frame.PI_MARGIN)
PI_MARGIN = 1e-3
_SERIES = 0.3  # same switch as manifolds.frame._SERIES


def _peek(typingctx, addr, index):  # pragma: no cover - compiled
    """The float64 at ``addr + 8 * index`` (memory owned by Pinocchio's Data, read in place)."""
    if not isinstance(addr, types.Integer) or not isinstance(index, types.Integer):
        return None
    sig = types.float64(addr, index)

    def codegen(context, builder, signature, args):
        ptr_t = context.get_value_type(types.CPointer(types.float64))
        base = builder.inttoptr(args[0], ptr_t)
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        return builder.load(builder.gep(base, [idx]))

    return sig, codegen


peek: Any = intrinsic(_peek)


def _f64_ptr(typingctx, addr):  # pragma: no cover - compiled
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


def _i64_ptr(typingctx, addr):  # pragma: no cover - compiled
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.int64)(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


_f64_pointer: Any = intrinsic(_f64_ptr)
_i64_pointer: Any = intrinsic(_i64_ptr)


@njit(cache=True)
def borrowed_f64(x):  # pragma: no cover - compiled
    """The same float64 memory as ``x`` without a reference-counted owner.

    Compiled code takes and releases a reference (an atomic operation) each time an owned
    array crosses a function boundary; the step kernel hands these borrowed views (valid while
    the caller holds ``x``) to its helpers instead.
    """
    return carray(_f64_pointer(x.ctypes.data), x.size)


@njit(cache=True)
def borrowed_i64(x):  # pragma: no cover - compiled
    """:func:`borrowed_f64` for int64 arrays."""
    return carray(_i64_pointer(x.ctypes.data), x.size)


# ------------------------------------------------------------------------------------------------
@njit(cache=True)
def eval_frames(iw, fw, o_frames, n_frames, o_joints, addr_J, nv):  # pragma: no cover - compiled
    """Placement, LWA Jacobian and J' v of every frame (see module docstring)."""
    for f in range(n_frames):
        row = o_frames + f * FR_W
        ja = o_joints + iw[row + FR_JOINT] * JA_W
        aR = iw[ja + JA_R]  # column-major: R[a, b] at a + 3 b
        aP = iw[ja + JA_P]
        aV = iw[ja + JA_V]
        aA = iw[ja + JA_A]
        pl = iw[row + FR_PLACE]
        out = iw[row + FR_OUT]
        cols = iw[row + FR_COLS]
        # oMf: R = R_i R_if, p = p_i + R_i t_if
        for a in range(3):
            r0 = peek(aR, a)
            r1 = peek(aR, a + 3)
            r2 = peek(aR, a + 6)
            fw[out + a] = peek(aP, a) + (r0 * fw[pl + 9] + r1 * fw[pl + 10] + r2 * fw[pl + 11])
            for b in range(3):
                fw[out + 3 + 3 * a + b] = r0 * fw[pl + b] + r1 * fw[pl + 3 + b] + r2 * fw[pl + 6 + b]
        px = fw[out]
        py = fw[out + 1]
        pz = fw[out + 2]
        oj = out + 12
        for c in range(nv):
            if iw[cols + c] == 0:
                for r in range(6):
                    fw[oj + r * nv + c] = 0.0
                continue
            lx = peek(addr_J, 6 * c)
            ly = peek(addr_J, 6 * c + 1)
            lz = peek(addr_J, 6 * c + 2)
            wx = peek(addr_J, 6 * c + 3)
            wy = peek(addr_J, 6 * c + 4)
            wz = peek(addr_J, 6 * c + 5)
            # linear velocity of the frame origin: v_o + w x p
            fw[oj + c] = lx + (wy * pz - wz * py)
            fw[oj + nv + c] = ly + (wz * px - wx * pz)
            fw[oj + 2 * nv + c] = lz + (wx * py - wy * px)
            fw[oj + 3 * nv + c] = wx
            fw[oj + 4 * nv + c] = wy
            fw[oj + 5 * nv + c] = wz
        # J' v: classical acceleration of the frame origin at q'' = 0 (joint axes, then world)
        tx = fw[pl + 9]
        ty = fw[pl + 10]
        tz = fw[pl + 11]
        wx = peek(aV, 3)
        wy = peek(aV, 4)
        wz = peek(aV, 5)
        ax = peek(aA, 3)
        ay = peek(aA, 4)
        az = peek(aA, 5)
        vlx = peek(aV, 0) + (wy * tz - wz * ty)
        vly = peek(aV, 1) + (wz * tx - wx * tz)
        vlz = peek(aV, 2) + (wx * ty - wy * tx)
        clx = peek(aA, 0) + (ay * tz - az * ty) + (wy * vlz - wz * vly)
        cly = peek(aA, 1) + (az * tx - ax * tz) + (wz * vlx - wx * vlz)
        clz = peek(aA, 2) + (ax * ty - ay * tx) + (wx * vly - wy * vlx)
        oa = oj + 6 * nv
        for a in range(3):
            r0 = peek(aR, a)
            r1 = peek(aR, a + 3)
            r2 = peek(aR, a + 6)
            fw[oa + a] = r0 * clx + r1 * cly + r2 * clz
            fw[oa + 3 + a] = r0 * ax + r1 * ay + r2 * az


# ------------------------------------------------------------------------------------------------
@njit(cache=True)
def _c_coeffs(theta):  # pragma: no cover - compiled
    """c(theta) of Jl^-1 and c'(theta)/theta (manifolds.frame._c_coeffs)."""
    if theta < _SERIES:
        t2 = theta * theta
        c = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (
            1.0 / 1209600.0 + t2 / 47900160.0)))
        c1 = 1.0 / 360.0 + t2 * (1.0 / 7560.0 + t2 * (1.0 / 201600.0 + t2 * (1.0 / 5987520.0)))
        return c, c1
    half = 0.5 * theta
    cot = math.cos(half) / math.sin(half)
    csc2 = 1.0 / (math.sin(half) ** 2)
    c = 1.0 / theta**2 - cot / (2.0 * theta)
    dc = -2.0 / theta**3 + cot / (2.0 * theta**2) + csc2 / (4.0 * theta)
    return c, dc / theta


@njit(cache=True)
def _skew(fw, ox, oS):  # pragma: no cover - compiled
    """[x]_x (3 x 3, row-major at oS) of the 3-vector at ox."""
    fw[oS] = 0.0
    fw[oS + 1] = -fw[ox + 2]
    fw[oS + 2] = fw[ox + 1]
    fw[oS + 3] = fw[ox + 2]
    fw[oS + 4] = 0.0
    fw[oS + 5] = -fw[ox]
    fw[oS + 6] = -fw[ox + 1]
    fw[oS + 7] = fw[ox]
    fw[oS + 8] = 0.0


@njit(cache=True)
def _orientation(fw, out, pf, v, nv, ox, oJ, ojd, r0, sc):  # pragma: no cover - compiled
    """FrameOrientation into rows r0..r0+2 of x (ox), J (oJ, rows of nv) and J' v (ojd);
    ``sc``: offset of 60 floats of scratch. Returns a task status."""
    oRm = sc
    for a in range(3):
        for b in range(3):
            t = 0.0
            for k in range(3):
                t += fw[out + 3 + 3 * a + k] * fw[pf + 3 * b + k]
            fw[oRm + 3 * a + b] = t
    wx = 0.5 * (fw[oRm + 7] - fw[oRm + 5])
    wy = 0.5 * (fw[oRm + 2] - fw[oRm + 6])
    wz = 0.5 * (fw[oRm + 3] - fw[oRm + 1])
    s = math.sqrt(wx * wx + wy * wy + wz * wz)
    theta = math.atan2(s, 0.5 * (fw[oRm] + fw[oRm + 4] + fw[oRm + 8] - 1.0))
    if theta > math.pi - PI_MARGIN:
        fw[sc] = theta
        return TASK_NEAR_PI
    ratio = theta / s if s > 0.0 else 1.0
    oxv = sc + 9
    fw[oxv] = ratio * wx
    fw[oxv + 1] = ratio * wy
    fw[oxv + 2] = ratio * wz
    th = math.sqrt(fw[oxv] ** 2 + fw[oxv + 1] ** 2 + fw[oxv + 2] ** 2)
    c, c1 = _c_coeffs(th)
    oS = sc + 12
    oS2 = sc + 21
    oLi = sc + 30
    _skew(fw, oxv, oS)
    for a in range(3):
        for b in range(3):
            t = 0.0
            for k in range(3):
                t += fw[oS + 3 * a + k] * fw[oS + 3 * k + b]
            fw[oS2 + 3 * a + b] = t
    for a in range(3):
        for b in range(3):
            fw[oLi + 3 * a + b] = ((1.0 if a == b else 0.0) - 0.5 * fw[oS + 3 * a + b]
                                   + c * fw[oS2 + 3 * a + b])
    oj = out + 12
    ow = sc + 39  # world angular velocity J_w v
    for a in range(3):
        t = 0.0
        for col in range(nv):
            t += fw[oj + (3 + a) * nv + col] * v[col]
        fw[ow + a] = t
    oxd = sc + 42
    for a in range(3):
        fw[oxd + a] = (fw[oLi + 3 * a] * fw[ow] + fw[oLi + 3 * a + 1] * fw[ow + 1]
                       + fw[oLi + 3 * a + 2] * fw[ow + 2])
    oSd = sc + 45
    _skew(fw, oxd, oSd)
    xxd = fw[oxv] * fw[oxd] + fw[oxv + 1] * fw[oxd + 1] + fw[oxv + 2] * fw[oxd + 2]
    oa = oj + 6 * nv
    for a in range(3):
        fw[ox + r0 + a] = fw[oxv + a]
        acc = 0.0
        for b in range(3):
            sds = 0.0
            for k in range(3):
                sds += (fw[oSd + 3 * a + k] * fw[oS + 3 * k + b]
                        + fw[oS + 3 * a + k] * fw[oSd + 3 * k + b])
            rate = -0.5 * fw[oSd + 3 * a + b] + (c1 * xxd) * fw[oS2 + 3 * a + b] + c * sds
            acc += fw[oLi + 3 * a + b] * fw[oa + 3 + b] + rate * fw[ow + b]
        fw[ojd + r0 + a] = acc
        l0 = fw[oLi + 3 * a]
        l1 = fw[oLi + 3 * a + 1]
        l2 = fw[oLi + 3 * a + 2]
        rj = oJ + (r0 + a) * nv
        for col in range(nv):
            fw[rj + col] = (l0 * fw[oj + 3 * nv + col] + l1 * fw[oj + 4 * nv + col]
                            + l2 * fw[oj + 5 * nv + col])
    return TASK_OK


@njit(cache=True)
def eval_task(iw, fw, row, o_frames, q, v, nv, ox, oJ, ojd, sc):  # pragma: no cover - compiled
    """Task coordinates x (k, at ox), J (k x nv, row-major at oJ) and J' v (k, at ojd) of the
    task at iw offset ``row``; ``sc``: offset of 64 floats of scratch. Returns a status."""
    kind = iw[row + TK_TYPE]
    dim = iw[row + TK_DIM]
    pf = iw[row + TK_PF]
    out = 0
    if iw[row + TK_FA] >= 0:
        out = iw[o_frames + iw[row + TK_FA] * FR_W + FR_OUT]
    oj = out + 12
    oa = oj + 6 * nv
    if kind == T_JOINT:
        pi = iw[row + TK_PI]
        for i in range(dim):
            j = iw[pi + i]
            fw[ox + i] = q[j]
            for col in range(nv):
                fw[oJ + i * nv + col] = 0.0
            fw[oJ + i * nv + j] = 1.0
            fw[ojd + i] = 0.0
        return TASK_OK
    if kind == T_POSITION or kind == T_POSE:
        npos = dim if kind == T_POSITION else 3
        for i in range(npos):
            if kind == T_POSITION:
                s0 = fw[pf + 3 * i]
                s1 = fw[pf + 3 * i + 1]
                s2 = fw[pf + 3 * i + 2]
            else:
                s0 = 1.0 if i == 0 else 0.0
                s1 = 1.0 if i == 1 else 0.0
                s2 = 1.0 if i == 2 else 0.0
            fw[ox + i] = s0 * fw[out] + s1 * fw[out + 1] + s2 * fw[out + 2]
            fw[ojd + i] = s0 * fw[oa] + s1 * fw[oa + 1] + s2 * fw[oa + 2]
            rj = oJ + i * nv
            for col in range(nv):
                fw[rj + col] = (s0 * fw[oj + col] + s1 * fw[oj + nv + col]
                                + s2 * fw[oj + 2 * nv + col])
        if kind == T_POSE:
            return _orientation(fw, out, pf, v, nv, ox, oJ, ojd, 3, sc)
        return TASK_OK
    if kind == T_ORIENTATION:
        return _orientation(fw, out, pf, v, nv, ox, oJ, ojd, 0, sc)
    if kind == T_PLANE:
        n0 = fw[pf]
        n1 = fw[pf + 1]
        n2 = fw[pf + 2]
        fw[ox] = (n0 * (fw[out] - fw[pf + 3]) + n1 * (fw[out + 1] - fw[pf + 4])
                  + n2 * (fw[out + 2] - fw[pf + 5]))
        fw[ojd] = n0 * fw[oa] + n1 * fw[oa + 1] + n2 * fw[oa + 2]
        for col in range(nv):
            fw[oJ + col] = n0 * fw[oj + col] + n1 * fw[oj + nv + col] + n2 * fw[oj + 2 * nv + col]
        return TASK_OK
    if kind == T_DISTANCE:
        outb = iw[o_frames + iw[row + TK_FB] * FR_W + FR_OUT]
        ojb = outb + 12
        oab = ojb + 6 * nv
        r0 = fw[out] - fw[outb]
        r1 = fw[out + 1] - fw[outb + 1]
        r2 = fw[out + 2] - fw[outb + 2]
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
            w0 += (fw[oj + col] - fw[ojb + col]) * v[col]
            w1 += (fw[oj + nv + col] - fw[ojb + nv + col]) * v[col]
            w2 += (fw[oj + 2 * nv + col] - fw[ojb + 2 * nv + col]) * v[col]
        uw = u0 * w0 + u1 * w1 + u2 * w2
        ww = w0 * w0 + w1 * w1 + w2 * w2
        ua = (u0 * (fw[oa] - fw[oab]) + u1 * (fw[oa + 1] - fw[oab + 1])
              + u2 * (fw[oa + 2] - fw[oab + 2]))
        fw[ox] = nr - fw[pf]
        fw[ojd] = ua + (ww - uw * uw) / nr
        for col in range(nv):
            fw[oJ + col] = (u0 * (fw[oj + col] - fw[ojb + col])
                            + u1 * (fw[oj + nv + col] - fw[ojb + nv + col])
                            + u2 * (fw[oj + 2 * nv + col] - fw[ojb + 2 * nv + col]))
        return TASK_OK
    if kind == T_AXIS:
        c0 = fw[out + 3] * fw[pf] + fw[out + 4] * fw[pf + 1] + fw[out + 5] * fw[pf + 2]
        c1 = fw[out + 6] * fw[pf] + fw[out + 7] * fw[pf + 1] + fw[out + 8] * fw[pf + 2]
        c2 = fw[out + 9] * fw[pf] + fw[out + 10] * fw[pf + 1] + fw[out + 11] * fw[pf + 2]
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for col in range(nv):
            w0 += fw[oj + 3 * nv + col] * v[col]
            w1 += fw[oj + 4 * nv + col] * v[col]
            w2 += fw[oj + 5 * nv + col] * v[col]
        al0 = fw[oa + 3]
        al1 = fw[oa + 4]
        al2 = fw[oa + 5]
        # alpha x c + w x (w x c)
        wc0 = w1 * c2 - w2 * c1
        wc1 = w2 * c0 - w0 * c2
        wc2 = w0 * c1 - w1 * c0
        g0 = (al1 * c2 - al2 * c1) + (w1 * wc2 - w2 * wc1)
        g1 = (al2 * c0 - al0 * c2) + (w2 * wc0 - w0 * wc2)
        g2 = (al0 * c1 - al1 * c0) + (w0 * wc1 - w1 * wc0)
        for i in range(2):
            b0 = fw[pf + 3 + 3 * i]
            b1 = fw[pf + 4 + 3 * i]
            b2 = fw[pf + 5 + 3 * i]
            fw[ox + i] = b0 * c0 + b1 * c1 + b2 * c2
            fw[ojd + i] = b0 * g0 + b1 * g1 + b2 * g2
            # row i of -B [c]x J_w: -(b_i^T [c]x) = (c x b_i)^T
            e0 = c1 * b2 - c2 * b1
            e1 = c2 * b0 - c0 * b2
            e2 = c0 * b1 - c1 * b0
            rj = oJ + i * nv
            for col in range(nv):
                fw[rj + col] = (e0 * fw[oj + 3 * nv + col] + e1 * fw[oj + 4 * nv + col]
                                + e2 * fw[oj + 5 * nv + col])
        return TASK_OK
    return TASK_OK


# ------------------------------------------------------------------------------------------------
@njit(cache=True)
def eval_reference(iw, fw, o_terms, start, count, t, o_r, o_rd, o_rdd):  # pragma: no cover
    """r, r', r'' (dim each, at fw offsets o_r, o_rd, o_rdd) of the sum of the reference terms
    start..start+count-1 at time t [s]."""
    dim = iw[o_terms + start * RT_W + RT_DIM]
    for i in range(dim):
        fw[o_r + i] = 0.0
        fw[o_rd + i] = 0.0
        fw[o_rdd + i] = 0.0
    for term in range(start, start + count):
        row = o_terms + term * RT_W
        kind = iw[row + RT_TYPE]
        pf = iw[row + RT_PF]
        if kind == R_CONSTANT:
            for i in range(dim):
                fw[o_r + i] += fw[pf + i]
        elif kind == R_SINUSOID:
            for i in range(dim):
                a = fw[pf + dim + i]
                w = fw[pf + 2 * dim + i]
                arg = w * t + fw[pf + 3 * dim + i]
                c = math.cos(arg)
                s = math.sin(arg)
                fw[o_r + i] += fw[pf + i] + a * c
                fw[o_rd + i] += -a * w * s
                fw[o_rdd + i] += -a * w * w * c
        elif kind == R_CIRCLE:
            rad = fw[pf + dim]
            om = fw[pf + dim + 1]
            a = om * t + fw[pf + dim + 2]
            c = math.cos(a)
            s = math.sin(a)
            ou = pf + dim + 3
            ow = ou + dim
            rw = rad * om
            mrww = -rad * om * om
            for i in range(dim):
                u = fw[ou + i]
                w = fw[ow + i]
                fw[o_r + i] += fw[pf + i] + rad * (c * u + s * w)
                fw[o_rd + i] += rw * (-s * u + c * w)
                fw[o_rdd + i] += mrww * (c * u + s * w)
        elif kind == R_RAMP:
            t0 = fw[pf + 2 * dim]
            dur = fw[pf + 2 * dim + 1]
            s = min(max((t - t0) / dur, 0.0), 1.0)
            if s <= 0.0:
                for i in range(dim):
                    fw[o_r + i] += fw[pf + i]
            elif s >= 1.0:
                for i in range(dim):
                    fw[o_r + i] += fw[pf + dim + i]
            else:
                s2 = s * s
                s3 = s2 * s
                p = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
                dp = (30 * s2 - 60 * s3 + 30 * s3 * s) / dur
                ddp = (60 * s - 180 * s2 + 120 * s3) / (dur * dur)
                for i in range(dim):
                    st = fw[pf + i]
                    dd = fw[pf + dim + i] - st
                    fw[o_r + i] += st + p * dd
                    fw[o_rd + i] += dp * dd
                    fw[o_rdd + i] += ddp * dd
        elif kind == R_SPLINE:
            m = iw[row + RT_N]
            if t <= fw[pf]:
                for i in range(dim):
                    fw[o_r + i] += fw[pf + m + i]
            elif t >= fw[pf + m - 1]:
                for i in range(dim):
                    fw[o_r + i] += fw[pf + m + dim + i]
            else:
                k = 0
                while k < m - 2 and t >= fw[pf + k + 1]:
                    k += 1
                dx = t - fw[pf + k]
                oc = pf + m + 2 * dim
                st = (m - 1) * dim
                for i in range(dim):
                    c0 = fw[oc + k * dim + i]
                    c1 = fw[oc + st + k * dim + i]
                    c2 = fw[oc + 2 * st + k * dim + i]
                    c3 = fw[oc + 3 * st + k * dim + i]
                    fw[o_r + i] += ((c0 * dx + c1) * dx + c2) * dx + c3
                    fw[o_rd + i] += (3.0 * c0 * dx + 2.0 * c1) * dx + c2
                    fw[o_rdd + i] += 6.0 * c0 * dx + 2.0 * c1
