"""Virtual constraints phi(q) = 0 (Sec. III-B, eqs. (17)-(24); physics notes E.2).

A constraint is a :class:`~slidingmodes.manifolds.tracking.TaskMap` whose reference is zero: its
"task coordinates" are phi(q) (m,), its Jacobian J_phi = d phi / dq (m, nv) and its velocity
product J_phi' v. :func:`virtual_constraint` turns one into the manifold
sigma_phi = G_phi phi + phi' (eq. (17)); the controller enforces sigma_phi' = -D_phi sigma_phi with
the torque J_phi^T f_phi of eq. (23), and with the exact model phi follows
phi'' + (G_phi + D_phi) phi' + G_phi D_phi phi = 0 (eq. (22)), i.e.
phi(t) = phi_0 e^(-G t) + sigma_0 (e^(-D t) - e^(-G t)) / (G - D) per component (physics notes E.5).
Lower priority levels act in its null space (N_phi^T tau_0 cannot move phi).

Built-in constraints (frame kinematics from the controller's ``RigidBodyModel``, world axes):

* :class:`PointOnPlane` -- phi = n . (p - p_0) [m]: a frame origin on a plane.
* :class:`FrameDistance` -- phi = |p_a - p_b| - d [m]: a fixed distance between two frame origins.
* :class:`AxisAlignment` -- phi = B^T (R a) [1]: a frame axis a (frame coordinates) kept along a
  world direction u; B = [b_1 b_2] spans the plane orthogonal to u, so phi (2,) are the
  components of the rotated axis off u (phi = 0 with R a = +u or -u; from within 90 degrees of
  +u the closed loop converges to +u).
* :class:`ConstraintFunction` -- a user-supplied phi(q) with its Jacobian; J_phi' v by a central
  finite difference along v unless given.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, TaskEval, TaskMap
from ..core.types import FloatArray
from ..errors import ModelError, ParameterError
from ..plants.rigid_body import RigidBodyModel
from ..references import Constant
from .frame import skew
from .tracking import TrackingManifold

#: step [rad or m] along the unit velocity direction of the central difference for J' v
FD_STEP = 6e-6


def _unit(vec: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(vec, dtype=float).reshape(-1)
    n = float(np.linalg.norm(a)) if a.size == 3 else 0.0
    if a.size != 3 or not (n > 0) or not math.isfinite(n):
        raise ParameterError(name, np.asarray(vec).tolist(), "a nonzero finite 3-vector")
    return a / n


def _point(vec: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(vec, dtype=float).reshape(-1)
    if a.size != 3 or not np.all(np.isfinite(a)):
        raise ParameterError(name, np.asarray(vec).tolist(), "a finite point [m], shape (3,)")
    return a


def orthonormal_complement(u: FloatArray) -> FloatArray:
    """Two unit vectors (rows, shape (2, 3)) orthogonal to the unit vector u and to each other."""
    k = int(np.argmin(np.abs(u)))
    e = np.zeros(3)
    e[k] = 1.0
    b1 = np.cross(u, e)
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(u, b1)
    return np.vstack([b1, b2])


class PointOnPlane(TaskMap):
    """phi = n . (p - p_0) [m]: the origin of ``frame`` on the plane through ``point`` with
    normal ``normal`` (normalized here), world axes.

    Args:
        model: the controller's rigid-body model. frame: frame name.
        point: a point p_0 of the plane [m], (3,). normal: plane normal, (3,).
    """

    unit = "m"
    dim = 1

    def __init__(self, model: RigidBodyModel, frame: str, *, point: ArrayLike, normal: ArrayLike) -> None:
        self.model = model
        self.frame = frame
        self.fid = model.frame_id(frame)
        self.point = _point(point, "point")
        self.normal = _unit(normal, "normal")

    def compute(self, ctx: Context) -> TaskEval:
        ms = ctx.model
        n = self.normal
        p = self.model.frame_position(ms, self.fid)
        J = self.model.frame_jacobian(ms, self.fid)[:3]
        a = self.model.frame_bias_acceleration(ms, self.fid)[:3]
        return TaskEval(np.array([n @ (p - self.point)]), (n @ J)[None, :], np.array([n @ a]))


class FrameDistance(TaskMap):
    """phi = |p_a - p_b| - distance [m] between the origins of two frames.

    With r = p_a - p_b, u = r / |r| and w = r': J = u^T (J_a - J_b) and
    J' v = u^T (a_a - a_b) + (|w|^2 - (u . w)^2) / |r|. The gradient is undefined where the two
    origins coincide; there :meth:`compute` raises :class:`ModelError`.

    Args:
        model: the controller's rigid-body model. frame_a, frame_b: frame names (distinct).
        distance: the distance to keep [m], > 0.
    """

    unit = "m"
    dim = 1

    def __init__(self, model: RigidBodyModel, frame_a: str, frame_b: str, *, distance: float) -> None:
        if frame_a == frame_b:
            raise ParameterError("frame_b", frame_b, f"a frame other than frame_a = '{frame_a}'")
        if not (distance > 0) or not math.isfinite(distance):
            raise ParameterError("distance", distance, "a distance > 0 [m]")
        self.model = model
        self.frames = (frame_a, frame_b)
        self.fids = (model.frame_id(frame_a), model.frame_id(frame_b))
        self.distance = float(distance)

    def compute(self, ctx: Context) -> TaskEval:
        ms = ctx.model
        fa, fb = self.fids
        r = self.model.frame_position(ms, fa) - self.model.frame_position(ms, fb)
        nr = float(np.linalg.norm(r))
        if nr < 1e-12:
            raise ModelError(
                f"frames '{self.frames[0]}' and '{self.frames[1]}' coincide: the distance "
                "constraint has no gradient there"
            )
        u = r / nr
        Jr = self.model.frame_jacobian(ms, fa)[:3] - self.model.frame_jacobian(ms, fb)[:3]
        ar = (
            self.model.frame_bias_acceleration(ms, fa)[:3]
            - self.model.frame_bias_acceleration(ms, fb)[:3]
        )
        w = Jr @ ctx.v
        uw = float(u @ w)
        jdv = float(u @ ar) + (float(w @ w) - uw * uw) / nr
        return TaskEval(np.array([nr - self.distance]), (u @ Jr)[None, :], np.array([jdv]))


class AxisAlignment(TaskMap):
    """phi = B^T (R a) [1]: the frame axis a kept along the world direction u (module docstring).

    With c = R a and w = J_w v: c' = w x c, so J = -B^T [c]_x J_w and
    J' v = B^T ((J_w' v) x c + w x (w x c)).

    Args:
        model: the controller's rigid-body model. frame: frame name.
        axis: the axis a in frame coordinates, (3,) (normalized here), e.g. (0, 0, 1).
        direction: the world direction u, (3,) (normalized here).
    """

    unit = "1"
    dim = 2

    def __init__(self, model: RigidBodyModel, frame: str, *, axis: ArrayLike, direction: ArrayLike) -> None:
        self.model = model
        self.frame = frame
        self.fid = model.frame_id(frame)
        self.axis = _unit(axis, "axis")
        self.direction = _unit(direction, "direction")
        self.B = orthonormal_complement(self.direction)

    def compute(self, ctx: Context) -> TaskEval:
        ms = ctx.model
        c = self.model.frame_rotation(ms, self.fid) @ self.axis
        Jw = self.model.frame_jacobian(ms, self.fid)[3:]
        alpha = self.model.frame_bias_acceleration(ms, self.fid)[3:]
        w = Jw @ ctx.v
        B = self.B
        J = -B @ skew(c) @ Jw
        jdv = B @ (np.cross(alpha, c) + np.cross(w, np.cross(w, c)))
        return TaskEval(B @ c, J, jdv)


class ConstraintFunction(TaskMap):
    """A user-supplied constraint phi(q) = 0 with its Jacobian.

    J' v is ``jdot_v(q, v)`` if given, else the central difference
    (J(q (+) h v) - J(q (-) h v)) v / (2 h) with h = ``FD_STEP`` / |v| (relative error about
    1e-10 for smooth phi). Shapes are checked once at construction on ``q_check``: a wrong shape
    or a non-finite value raises :class:`ParameterError` before anything runs.

    Args:
        phi: ``phi(q) -> (m,)`` [unit].
        jacobian: ``jacobian(q) -> (m, nv)``, d phi / dq with respect to the generalized velocity.
        nv: number of generalized velocities.
        q_check: a configuration (nq,) on which the shapes are checked.
        jdot_v: optional ``jdot_v(q, v) -> (m,)``, the exact J' v.
        integrate: ``integrate(q, dq) -> q`` for the finite difference on a configuration
            manifold (e.g. ``pinocchio.integrate``); default q + dq (requires nq = nv).
        unit: unit of phi (for channel documentation).
    """

    def __init__(
        self,
        phi: Callable[[FloatArray], ArrayLike],
        jacobian: Callable[[FloatArray], ArrayLike],
        *,
        nv: int,
        q_check: ArrayLike,
        jdot_v: Callable[[FloatArray, FloatArray], ArrayLike] | None = None,
        integrate: Callable[[FloatArray, FloatArray], ArrayLike] | None = None,
        unit: str = "m",
    ) -> None:
        q0 = np.asarray(q_check, dtype=float).reshape(-1)
        if integrate is None and q0.size != nv:
            raise ParameterError(
                "integrate", None, f"a configuration integrator: nq = {q0.size} != nv = {nv}"
            )
        self.phi = phi
        self.jacobian = jacobian
        self.jdot_v = jdot_v
        self.integrate = integrate
        self.nv = int(nv)
        self.unit = unit
        val = np.asarray(phi(q0), dtype=float)
        if val.ndim != 1 or val.size == 0 or not np.all(np.isfinite(val)):
            raise ParameterError("phi", val.shape, "phi(q) returning a finite vector (m,)")
        self.dim = val.size
        J = np.asarray(jacobian(q0), dtype=float)
        if J.shape != (self.dim, self.nv) or not np.all(np.isfinite(J)):
            raise ParameterError(
                "jacobian", J.shape, f"jacobian(q) of shape (m, nv) = ({self.dim}, {self.nv})"
            )
        if jdot_v is not None:
            jd = np.asarray(jdot_v(q0, np.zeros(self.nv)), dtype=float)
            if jd.shape != (self.dim,):
                raise ParameterError("jdot_v", jd.shape, f"jdot_v(q, v) of shape ({self.dim},)")

    def _step(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        if self.integrate is None:
            return q + dq
        return np.asarray(self.integrate(q, dq), dtype=float)

    def compute(self, ctx: Context) -> TaskEval:
        q, v = ctx.q, ctx.v
        x = np.asarray(self.phi(q), dtype=float).reshape(self.dim)
        J = np.asarray(self.jacobian(q), dtype=float).reshape(self.dim, self.nv)
        if self.jdot_v is not None:
            jdv = np.asarray(self.jdot_v(q, v), dtype=float).reshape(self.dim)
        else:
            nv_ = float(np.linalg.norm(v))
            if nv_ == 0.0:
                jdv = np.zeros(self.dim)
            else:
                h = FD_STEP / nv_
                Jp = np.asarray(self.jacobian(self._step(q, h * v)), dtype=float)
                Jm = np.asarray(self.jacobian(self._step(q, -h * v)), dtype=float)
                jdv = ((Jp - Jm) @ v) / (2.0 * h)
        return TaskEval(x, J, jdv)


def virtual_constraint(
    constraint: TaskMap, G: ArrayLike, *, name: str = "phi", error_rate: str = "velocity"
) -> TrackingManifold:
    """The manifold sigma_phi = G_phi phi + phi' of a constraint map (eq. (17)), reference 0.

    Args:
        constraint: a constraint map phi(q) (this module's classes or any TaskMap).
        G: G_phi > 0 [1/s], scalar or (m,).
        name: channel name (``e_<name>_i`` records phi_i).
        error_rate: ``"velocity"`` (phi' = J_phi v) or ``"difference"``.
    """
    return TrackingManifold(
        constraint, Constant(np.zeros(constraint.dim)), G, error_rate=error_rate, name=name
    )
