"""The rigid-body step's model terms for a chain of 1-DOF joints, without a Pinocchio call: the
joint placements, the world joint Jacobians, M, b + g and the frames' joints' velocities and bias
accelerations at (q, v), in the kernel (in place of ``crba`` in the world convention plus
``rnea(q, v, 0)``, :class:`~.step.FastStep`).

In the world frame (spatial vectors at the world origin, Pinocchio's ``Convention.WORLD``), from
the model's constants (joint placements, axes, body inertias, armature, gravity), the block does
what Pinocchio's algorithms do:

* forward kinematics: oMi = oM_parent liMi(q_i) (``forwardKinematics``) and the world Jacobian's
  column of each joint, S_i = (p_i x w_i, w_i) with w_i = R_i axis for a revolute joint, (R_i axis,
  0) for a prismatic one (``computeJointJacobians``' ``data.J``);
* the composite-rigid-body algorithm: Y_i = I_i + sum over the children of Y_j (the inertias at
  the world origin add), M[c_j, c_i] = S_j . (Y_i S_i) for every joint j supporting i, plus the
  model's ``armature`` on the diagonal (``crba``);
* the recursive Newton-Euler algorithm at q'' = 0 with the root acceleration -g: v_i = v_p + S_i
  qd_i, a_i = a_p + v_i x (S_i qd_i), f_i = I_i a_i + v_i x* (I_i v_i), then n_{c_i} = S_i . f_i
  and f_p += f_i from the leaves (``rnea(q, v, 0)`` = b + g, ``nonLinearEffects``);
* for the frames' parent joints, v_i and a_i in the joint's own frame (``data.v[i]`` and
  ``data.a_gf[i]``): with the placements and J, the frame block's inputs
  (:func:`~.kinematics.eval_frames`, bound to these outputs by :func:`bind`).

The products are Pinocchio's in another order: the results agree with Pinocchio's to rounding
(~1e-15 relative), not bit for bit; :meth:`~.step.FastStep.verify_binding` compares them with
``computeAllTerms`` once per run, and ``tests/test_engine_rigid_terms.py`` on random states.

Covered models (:func:`supported`): nq = nv, every joint revolute or prismatic about a joint axis
(``JointModelRX`` ... ``JointModelPZ``); any other model keeps Pinocchio's ``crba`` and ``rnea``.

M is written where the step keeps it (``H_F_M``, symmetric). The table (iw at ``H_RIGID``; 0: not
used): nb, fw offsets of the constants, of the scratch, the number of frame joints, fw offsets of
their local v / a (12 each), of n (nv), of J (6 x nv, column-major) and of the universe's
placement; then per body (joint
1..nb) its parent body (-1: the universe), its velocity column, its configuration index, its type
(0 revolute, 1 prismatic) and axis (0, 1, 2); then per frame joint its body (-1: the universe).
Constants per body: mass, lever (3), rotational inertia at the centre of mass (9, row-major), the
joint placement's rotation (9, row-major) and translation (3); then the armature (nv), the model's
gravity (3), the universe's placement (R column-major, p). Scratch per body: v (6), a (6), f (6),
Y (m, h = m c (3), I at the origin (9)), oMi's R (9, column-major) and p (3).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from .layout import H_ADDR_J, H_ADDR_NLE, H_F_M, H_RIGID, JA_A, JA_P, JA_R, JA_V, JA_W
from .memory import ld, st

#: Pinocchio's joint models the block covers: (type, axis)
JOINTS = {"JointModelRX": (0, 0), "JointModelRY": (0, 1), "JointModelRZ": (0, 2),
          "JointModelPX": (1, 0), "JointModelPY": (1, 1), "JointModelPZ": (1, 2)}
BODY_C = 25  # constants per body
BODY_S = 43  # scratch per body
S_Y = 18  # Y in a body's scratch
S_R = 31  # oMi's R (column-major) and p in a body's scratch
ROW = 5  # ints per body
HEAD = 8  # ints before the body rows


def supported(pin_model: Any) -> bool:
    """True when :func:`rigid_terms` covers ``pin_model`` (module docstring)."""
    if int(pin_model.nq) != int(pin_model.nv) or int(pin_model.njoints) < 2:
        return False
    for j in range(1, int(pin_model.njoints)):
        jm = pin_model.joints[j]
        if jm.shortname() not in JOINTS or int(jm.nv) != 1 or int(jm.nq) != 1:
            return False
    return True


def table(pin_model: Any, joints: list[int], i0: int, f0: int) -> tuple[list[int], list[float]]:
    """The ints (at iw offset ``i0``) and floats (at fw offset ``f0``) of the block for
    ``pin_model`` (:func:`supported`) with the frame joints ``joints`` (Pinocchio joint ids)."""
    nb = int(pin_model.njoints) - 1
    nv = int(pin_model.nv)
    nja = len(joints)
    o_const = f0
    o_univ = o_const + BODY_C * nb + nv + 3
    o_scr = o_univ + 12
    o_loc = o_scr + BODY_S * nb
    o_n = o_loc + 12 * nja
    o_J = o_n + nv
    end = o_J + 6 * nv
    ints = [nb, o_const, o_scr, nja, o_loc, o_n, o_J, o_univ]
    for j in range(1, nb + 1):
        jm = pin_model.joints[j]
        kind, axis = JOINTS[jm.shortname()]
        ints += [int(pin_model.parents[j]) - 1, int(jm.idx_v), int(jm.idx_q), kind, axis]
    ints += [int(j) - 1 for j in joints]
    floats: list[float] = []
    for j in range(1, nb + 1):
        inert = pin_model.inertias[j]
        pl = pin_model.jointPlacements[j]
        floats.append(float(inert.mass))
        for x in (inert.lever, inert.inertia, pl.rotation, pl.translation):
            floats += [float(y) for y in np.asarray(x, dtype=float).ravel()]  # row-major
    floats += [float(x) for x in np.asarray(pin_model.armature, dtype=float).ravel()]
    floats += [float(x) for x in np.asarray(pin_model.gravity.linear, dtype=float).ravel()]
    floats += [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]  # the universe at I
    floats += [0.0] * (end - o_scr)
    assert len(floats) == end - f0 and len(ints) == HEAD + ROW * nb + nja
    return ints, floats


def bind(iw: Any, fw: Any, o_joints: int) -> None:
    """Point the program's b + g (``H_ADDR_NLE``), world Jacobians (``H_ADDR_J``) and its frame
    joints' placements, v and a_gf (``JA_*`` of the joint rows at ``o_joints``) at the block's
    outputs in ``fw`` (which must stay this array)."""
    o = int(iw[H_RIGID])
    o_scr, nja, o_loc, o_n, o_J, o_univ = (int(iw[o + i]) for i in (2, 3, 4, 5, 6, 7))
    nb = int(iw[o])
    base = int(fw.__array_interface__["data"][0])
    iw[H_ADDR_NLE] = base + 8 * o_n
    iw[H_ADDR_J] = base + 8 * o_J
    for r in range(nja):
        b = int(iw[o + HEAD + ROW * nb + r])
        o_R = o_univ if b < 0 else o_scr + BODY_S * b + S_R
        row = o_joints + r * JA_W
        iw[row + JA_R] = base + 8 * o_R
        iw[row + JA_P] = base + 8 * (o_R + 9)
        iw[row + JA_V] = base + 8 * (o_loc + 12 * r)
        iw[row + JA_A] = base + 8 * (o_loc + 12 * r + 6)


@njit(cache=True, error_model="numpy", inline="always")
def _cross(ax, ay, az, bx, by, bz):  # pragma: no cover - compiled
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, error_model="numpy", inline="always")
def _apply(fw, oy, lx, ly, lz, wx, wy, wz):  # pragma: no cover - compiled
    """Y (m, h, I_o at ``oy``) times the motion (l, w): (m l - h x w, I_o w + h x l)."""
    m = ld(fw, oy)
    hx = ld(fw, oy + 1)
    hy = ld(fw, oy + 2)
    hz = ld(fw, oy + 3)
    cx, cy, cz = _cross(hx, hy, hz, wx, wy, wz)
    dx, dy, dz = _cross(hx, hy, hz, lx, ly, lz)
    oi = oy + 4
    tx = ld(fw, oi) * wx + ld(fw, oi + 1) * wy + ld(fw, oi + 2) * wz + dx
    ty = ld(fw, oi + 3) * wx + ld(fw, oi + 4) * wy + ld(fw, oi + 5) * wz + dy
    tz = ld(fw, oi + 6) * wx + ld(fw, oi + 7) * wy + ld(fw, oi + 8) * wz + dz
    return m * lx - cx, m * ly - cy, m * lz - cz, tx, ty, tz


@njit(cache=True, error_model="numpy", inline="always")
def _kinematics(iw, fw, q, o, b, oc, osc, oJ):  # pragma: no cover - compiled
    """oMi of body ``b`` (R column-major, p, in its scratch) and its column of J."""
    r = o + HEAD + ROW * b
    par = ld(iw, r)
    col = ld(iw, r + 1)
    kind = ld(iw, r + 3)
    k = ld(iw, r + 4)
    cb = oc + BODY_C * b + 13  # joint placement: R row-major, p
    dR = osc + BODY_S * b + S_R
    pR = ld(iw, o + 7) if par < 0 else osc + BODY_S * par + S_R
    x = ld(q, ld(iw, r + 2))
    # liMi = placement * joint motion: R_l[:, k] = Rpl[:, k]; about axis k the columns i, j turn
    i = (k + 1) % 3
    j = (k + 2) % 3
    c = math.cos(x)  # computed together (one sincos) whatever the joint
    s = math.sin(x)
    if kind == 1:
        c = 1.0
        s = 0.0
    for a in range(3):  # R = R_parent R_l (column-major), p = p_parent + R_parent p_l
        rk = ld(fw, cb + 3 * a + k)
        ri = ld(fw, cb + 3 * a + i)
        rj = ld(fw, cb + 3 * a + j)
        pl = ld(fw, cb + 9 + a) + (rk * x if kind == 1 else 0.0)
        st(fw, dR + 9 + a, pl)  # p_l for now
        st(fw, dR + 3 * k + a, rk)
        st(fw, dR + 3 * i + a, c * ri + s * rj)
        st(fw, dR + 3 * j + a, c * rj - s * ri)
    for e in range(3):  # columns of R_l, then p_l, through the parent's placement
        l0 = ld(fw, dR + 3 * e)
        l1 = ld(fw, dR + 3 * e + 1)
        l2 = ld(fw, dR + 3 * e + 2)
        for a in range(3):
            st(fw, dR + 3 * e + a, ld(fw, pR + a) * l0 + ld(fw, pR + 3 + a) * l1
               + ld(fw, pR + 6 + a) * l2)
    l0 = ld(fw, dR + 9)
    l1 = ld(fw, dR + 10)
    l2 = ld(fw, dR + 11)
    for a in range(3):
        st(fw, dR + 9 + a, ld(fw, pR + 9 + a) + (ld(fw, pR + a) * l0 + ld(fw, pR + 3 + a) * l1
                                                 + ld(fw, pR + 6 + a) * l2))
    ax = ld(fw, dR + 3 * k)
    ay = ld(fw, dR + 3 * k + 1)
    az = ld(fw, dR + 3 * k + 2)
    oj = oJ + 6 * col
    if kind == 0:
        px, py, pz = _cross(ld(fw, dR + 9), ld(fw, dR + 10), ld(fw, dR + 11), ax, ay, az)
        st(fw, oj, px)
        st(fw, oj + 1, py)
        st(fw, oj + 2, pz)
        st(fw, oj + 3, ax)
        st(fw, oj + 4, ay)
        st(fw, oj + 5, az)
    else:
        st(fw, oj, ax)
        st(fw, oj + 1, ay)
        st(fw, oj + 2, az)
        st(fw, oj + 3, 0.0)
        st(fw, oj + 4, 0.0)
        st(fw, oj + 5, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _inertia(fw, cb, sb):  # pragma: no cover - compiled
    """The body's inertia at the world origin: m, h = m c, I_o = R Ic R^T + m (|c|^2 E - c c^T)."""
    oR = sb + S_R
    m = ld(fw, cb)
    lx = ld(fw, cb + 1)
    ly = ld(fw, cb + 2)
    lz = ld(fw, cb + 3)
    cx = ld(fw, oR + 9) + (ld(fw, oR) * lx + ld(fw, oR + 3) * ly + ld(fw, oR + 6) * lz)
    cy = ld(fw, oR + 10) + (ld(fw, oR + 1) * lx + ld(fw, oR + 4) * ly + ld(fw, oR + 7) * lz)
    cz = ld(fw, oR + 11) + (ld(fw, oR + 2) * lx + ld(fw, oR + 5) * ly + ld(fw, oR + 8) * lz)
    oy = sb + S_Y
    st(fw, oy, m)
    st(fw, oy + 1, m * cx)
    st(fw, oy + 2, m * cy)
    st(fw, oy + 3, m * cz)
    cc = cx * cx + cy * cy + cz * cz
    for a in range(3):  # (R Ic)[a, :] then (R Ic R^T)[a, e]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        for e in range(3):
            rae = ld(fw, oR + a + 3 * e)
            t0 += rae * ld(fw, cb + 4 + 3 * e)
            t1 += rae * ld(fw, cb + 5 + 3 * e)
            t2 += rae * ld(fw, cb + 6 + 3 * e)
        ca = cx if a == 0 else (cy if a == 1 else cz)
        for e in range(3):
            ce = cx if e == 0 else (cy if e == 1 else cz)
            x = t0 * ld(fw, oR + e) + t1 * ld(fw, oR + e + 3) + t2 * ld(fw, oR + e + 6)
            x += m * ((cc if a == e else 0.0) - ca * ce)
            st(fw, oy + 4 + 3 * a + e, x)


@njit(cache=True, error_model="numpy", inline="always")
def _forward(iw, fw, v, o, b, oc, osc, oJ, gx, gy, gz):  # pragma: no cover - compiled
    """Body ``b``'s velocity, bias acceleration (root: -g) and force f = I a + v x* (I v)."""
    r = o + HEAD + ROW * b
    par = ld(iw, r)
    col = ld(iw, r + 1)
    sb = osc + BODY_S * b
    oj = oJ + 6 * col
    qd = ld(v, col)
    ux = ld(fw, oj) * qd
    uy = ld(fw, oj + 1) * qd
    uz = ld(fw, oj + 2) * qd
    ox = ld(fw, oj + 3) * qd
    oy = ld(fw, oj + 4) * qd
    oz = ld(fw, oj + 5) * qd
    if par < 0:
        vlx, vly, vlz, wx, wy, wz = ux, uy, uz, ox, oy, oz
        alx, aly, alz, awx, awy, awz = -gx, -gy, -gz, 0.0, 0.0, 0.0
    else:
        sp = osc + BODY_S * par
        vlx = ld(fw, sp) + ux
        vly = ld(fw, sp + 1) + uy
        vlz = ld(fw, sp + 2) + uz
        wx = ld(fw, sp + 3) + ox
        wy = ld(fw, sp + 4) + oy
        wz = ld(fw, sp + 5) + oz
        alx = ld(fw, sp + 6)
        aly = ld(fw, sp + 7)
        alz = ld(fw, sp + 8)
        awx = ld(fw, sp + 9)
        awy = ld(fw, sp + 10)
        awz = ld(fw, sp + 11)
    # a += v x u (motion cross product: (w x u_l + v_l x u_w, w x u_w))
    c1x, c1y, c1z = _cross(wx, wy, wz, ux, uy, uz)
    c2x, c2y, c2z = _cross(vlx, vly, vlz, ox, oy, oz)
    c3x, c3y, c3z = _cross(wx, wy, wz, ox, oy, oz)
    alx += c1x + c2x
    aly += c1y + c2y
    alz += c1z + c2z
    awx += c3x
    awy += c3y
    awz += c3z
    st(fw, sb, vlx)
    st(fw, sb + 1, vly)
    st(fw, sb + 2, vlz)
    st(fw, sb + 3, wx)
    st(fw, sb + 4, wy)
    st(fw, sb + 5, wz)
    st(fw, sb + 6, alx)
    st(fw, sb + 7, aly)
    st(fw, sb + 8, alz)
    st(fw, sb + 9, awx)
    st(fw, sb + 10, awy)
    st(fw, sb + 11, awz)
    # f = I a + v x* (I v), v x* (F, t) = (w x F, w x t + v_l x F)
    fa0, fa1, fa2, fa3, fa4, fa5 = _apply(fw, sb + S_Y, alx, aly, alz, awx, awy, awz)
    h0, h1, h2, h3, h4, h5 = _apply(fw, sb + S_Y, vlx, vly, vlz, wx, wy, wz)
    d1x, d1y, d1z = _cross(wx, wy, wz, h0, h1, h2)
    d2x, d2y, d2z = _cross(wx, wy, wz, h3, h4, h5)
    d3x, d3y, d3z = _cross(vlx, vly, vlz, h0, h1, h2)
    st(fw, sb + 12, fa0 + d1x)
    st(fw, sb + 13, fa1 + d1y)
    st(fw, sb + 14, fa2 + d1z)
    st(fw, sb + 15, fa3 + (d2x + d3x))
    st(fw, sb + 16, fa4 + (d2y + d3y))
    st(fw, sb + 17, fa5 + (d2z + d3z))


@njit(cache=True, error_model="numpy", inline="always")
def _backward(iw, fw, o, b, osc, oJ, oM, on, nv):  # pragma: no cover - compiled
    """n and M's entries of body ``b`` (its composite inertia complete), then its force and
    composite inertia added to its parent's."""
    r = o + HEAD + ROW * b
    par = ld(iw, r)
    col = ld(iw, r + 1)
    sb = osc + BODY_S * b
    oj = oJ + 6 * col
    s0 = ld(fw, oj)
    s1 = ld(fw, oj + 1)
    s2 = ld(fw, oj + 2)
    s3 = ld(fw, oj + 3)
    s4 = ld(fw, oj + 4)
    s5 = ld(fw, oj + 5)
    st(fw, on + col, s0 * ld(fw, sb + 12) + s1 * ld(fw, sb + 13) + s2 * ld(fw, sb + 14)
       + s3 * ld(fw, sb + 15) + s4 * ld(fw, sb + 16) + s5 * ld(fw, sb + 17))
    y0, y1, y2, y3, y4, y5 = _apply(fw, sb + S_Y, s0, s1, s2, s3, s4, s5)
    j = b
    while j >= 0:
        rj = o + HEAD + ROW * j
        cj = ld(iw, rj + 1)
        ojj = oJ + 6 * cj
        x = (ld(fw, ojj) * y0 + ld(fw, ojj + 1) * y1 + ld(fw, ojj + 2) * y2
             + ld(fw, ojj + 3) * y3 + ld(fw, ojj + 4) * y4 + ld(fw, ojj + 5) * y5)
        st(fw, oM + col * nv + cj, x)
        st(fw, oM + cj * nv + col, x)
        j = ld(iw, rj)
    if par >= 0:
        sp = osc + BODY_S * par
        for i in range(12, S_R):
            st(fw, sp + i, ld(fw, sp + i) + ld(fw, sb + i))


@njit(cache=True, error_model="numpy", inline="always")
def _local(fw, oR, s, d):  # pragma: no cover - compiled
    """The motion (l, w) at ``s`` (world, at the origin) in the frame (R, p at ``oR``):
    (R^T (l + w x p), R^T w), written at ``d``."""
    wx = ld(fw, s + 3)
    wy = ld(fw, s + 4)
    wz = ld(fw, s + 5)
    ex, ey, ez = _cross(wx, wy, wz, ld(fw, oR + 9), ld(fw, oR + 10), ld(fw, oR + 11))
    lx = ld(fw, s) + ex
    ly = ld(fw, s + 1) + ey
    lz = ld(fw, s + 2) + ez
    for a in range(3):
        r0 = ld(fw, oR + 3 * a)
        r1 = ld(fw, oR + 3 * a + 1)
        r2 = ld(fw, oR + 3 * a + 2)
        st(fw, d + a, r0 * lx + r1 * ly + r2 * lz)
        st(fw, d + 3 + a, r0 * wx + r1 * wy + r2 * wz)


@njit(cache=True, error_model="numpy", inline="always")
def rigid_terms(iw, fw, q, v, nv):  # pragma: no cover - compiled
    """The placements, J, M (at ``H_F_M``), n = b + g and the frame joints' local v and a_gf of
    the table at ``H_RIGID`` (module docstring), at (q, v)."""
    o = ld(iw, H_RIGID)
    nb = ld(iw, o)
    oc = ld(iw, o + 1)
    osc = ld(iw, o + 2)
    nja = ld(iw, o + 3)
    oloc = ld(iw, o + 4)
    on = ld(iw, o + 5)
    oJ = ld(iw, o + 6)
    oM = ld(iw, H_F_M)
    og = oc + BODY_C * nb + nv
    gx = ld(fw, og)
    gy = ld(fw, og + 1)
    gz = ld(fw, og + 2)
    for b in range(nb):
        _kinematics(iw, fw, q, o, b, oc, osc, oJ)
        _inertia(fw, oc + BODY_C * b, osc + BODY_S * b)
        _forward(iw, fw, v, o, b, oc, osc, oJ, gx, gy, gz)
    for i in range(nv * nv):
        st(fw, oM + i, 0.0)
    for b in range(nb - 1, -1, -1):
        _backward(iw, fw, o, b, osc, oJ, oM, on, nv)
    oarm = oc + BODY_C * nb
    for i in range(nv):
        st(fw, oM + i * nv + i, ld(fw, oM + i * nv + i) + ld(fw, oarm + i))
    ob = o + HEAD + ROW * nb
    for r in range(nja):  # the frame joints' v and a_gf in their own frames
        b = ld(iw, ob + r)
        ol = oloc + 12 * r
        if b < 0:  # the universe: at rest, a_gf = -g
            for i in range(12):
                st(fw, ol + i, 0.0)
            st(fw, ol + 6, -gx)
            st(fw, ol + 7, -gy)
            st(fw, ol + 8, -gz)
            continue
        sb = osc + BODY_S * b
        _local(fw, sb + S_R, sb, ol)
        _local(fw, sb + S_R, sb + 6, ol + 6)
