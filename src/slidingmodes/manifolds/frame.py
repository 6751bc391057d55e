"""Task maps of a robot frame: position, orientation and full pose (eqs. (25)-(28)).

Each map gives task coordinates x(q), their Jacobian J = dx/dq with respect to the generalized
velocity and the velocity-product term J' v, from the Pinocchio kinematics the controller's
:class:`~slidingmodes.plants.rigid_body.RigidBodyModel` evaluated at the sample (``ctx.model.data``;
frame Jacobians in LOCAL_WORLD_ALIGNED, i.e. world axes at the frame origin, [linear; angular]).
Any of them becomes a manifold sigma = G e + e' with
:class:`~slidingmodes.manifolds.tracking.TrackingManifold`.

* :class:`FramePosition` -- x = S p: the frame origin p in world axes [m], optionally projected on
  ``directions`` S (k x 3), e.g. the two tangent directions and the normal of a surface.
* :class:`FrameOrientation` -- x = log3(R R_0^T) [rad]: the world-frame rotation vector of the
  frame's rotation R relative to a fixed base orientation R_0 (the SO(3) log, ``pin.log3``).
* :class:`FramePose` -- x = [p; log3(R R_0^T)] (6-D).

Orientation coordinates. With the world angular velocity w = J_w v, the log's rate is exactly
x' = Jl^-1(x) w, where Jl^-1 is the inverse of the left Jacobian of SO(3)
(Jl^-1(x) = Jr^-1(x)^T = ``pin.Jlog3(exp3(x))^T``). So J = Jl^-1(x) J_w and
J' v = Jl^-1(x) (J_w' v) + (d/dt Jl^-1(x)) w, computed in closed form (series near x = 0). No
small-angle approximation is made: e' = J v - r' is the exact rate of e = x - r. The one
approximation is in what a time-varying orientation reference means: it is a path r(t) in the
same chart (R_ref(t) = exp3(r(t)) R_0), and the error is the chart difference x - r, which equals
log3(R R_ref^T) to first order and exactly for a constant reference r = 0 (R_ref = R_0). The chart
is singular at |x| = pi; a configuration within ``PI_MARGIN`` of it raises :class:`ModelError`
(choose R_0 near the orientations the task visits, e.g. the initial orientation).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, TaskEval, TaskMap
from ..core.types import FloatArray
from ..errors import ModelError, ParameterError
from ..plants.rigid_body import RigidBodyModel

#: distance [rad] from the chart singularity |x| = pi at which FrameOrientation refuses to work
PI_MARGIN = 1e-3
_SERIES = 0.3  # below this angle [rad] Jl^-1 and its rate use their Taylor series


def skew(x: FloatArray) -> FloatArray:
    """[x]_x, the cross-product matrix of a 3-vector: skew(a) @ b = a x b."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def chart_coefficients(theta: float) -> tuple[float, float]:
    """c(theta) = 1/theta^2 - (1 + cos theta) / (2 theta sin theta) and c'(theta) / theta (scalar
    math only: the compiled engine compiles this same function, ``engine.kinematics``)."""
    if theta < _SERIES:
        t2 = theta * theta
        c = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 / 47900160.0)))
        c1 = 1.0 / 360.0 + t2 * (1.0 / 7560.0 + t2 * (1.0 / 201600.0 + t2 * (1.0 / 5987520.0)))
        return c, c1
    half = 0.5 * theta
    cot = math.cos(half) / math.sin(half)
    csc2 = 1.0 / (math.sin(half) ** 2)
    c = 1.0 / theta**2 - cot / (2.0 * theta)
    dc = -2.0 / theta**3 + cot / (2.0 * theta**2) + csc2 / (4.0 * theta)
    return c, dc / theta


def left_jacobian_inverse(x: FloatArray) -> FloatArray:
    """Jl^-1(x) = I - [x]/2 + c(|x|) [x]^2, shape (3, 3): x' = Jl^-1(x) w for x = log3(R R_0^T)."""
    c, _ = chart_coefficients(float(np.linalg.norm(x)))
    S = skew(x)
    return np.eye(3) - 0.5 * S + c * (S @ S)


def left_jacobian_inverse_rate(x: FloatArray, xd: FloatArray) -> FloatArray:
    """d/dt Jl^-1(x) along x' = xd, shape (3, 3)."""
    c, c1 = chart_coefficients(float(np.linalg.norm(x)))
    S = skew(x)
    Sd = skew(xd)
    return -0.5 * Sd + (c1 * float(x @ xd)) * (S @ S) + c * (Sd @ S + S @ Sd)


def _rotation(R: ArrayLike, name: str) -> FloatArray:
    Rm = np.asarray(R, dtype=float)
    if Rm.shape != (3, 3) or not np.all(np.isfinite(Rm)):
        raise ParameterError(name, np.asarray(R).tolist(), "a 3 x 3 rotation matrix")
    if np.abs(Rm.T @ Rm - np.eye(3)).max() > 1e-9 or np.linalg.det(Rm) < 0:
        raise ParameterError(
            name, Rm.tolist(), "a rotation matrix (orthonormal to 1e-9, det +1)",
            hint="orthonormalize it, e.g. with pinocchio.exp3(pinocchio.log3(R))",
        )
    return Rm


def _directions(directions: ArrayLike | None) -> FloatArray | None:
    if directions is None:
        return None
    S = np.atleast_2d(np.asarray(directions, dtype=float))
    if S.ndim != 2 or S.shape[1] != 3 or not 1 <= S.shape[0] <= 3 or not np.all(np.isfinite(S)):
        raise ParameterError("directions", np.asarray(directions).tolist(),
                             "1 to 3 world directions, shape (k, 3)")
    if np.linalg.matrix_rank(S, tol=1e-9) < S.shape[0]:
        raise ParameterError("directions", S.tolist(), "linearly independent directions")
    return S


class FramePosition(TaskMap):
    """x = S p: the origin of a frame in world axes [m], optionally projected (module docstring).

    Args:
        model: the controller's rigid-body model (``RigidBodyModel``).
        frame: frame name (:class:`UnknownNameError` lists the frames if unknown).
        directions: world directions S, shape (k, 3), k = 1..3, linearly independent (unit rows
            make x the coordinates along them); None: the full position, S = I.
    """

    unit = "m"

    def __init__(self, model: RigidBodyModel, frame: str, *, directions: ArrayLike | None = None) -> None:
        self.model = model
        self.frame = frame
        self.fid = model.frame_id(frame)
        self.directions = _directions(directions)
        self.dim = 3 if self.directions is None else self.directions.shape[0]

    def compute(self, ctx: Context) -> TaskEval:
        ms = ctx.model
        p = self.model.frame_position(ms, self.fid)
        J = self.model.frame_jacobian(ms, self.fid)[:3]
        a = self.model.frame_bias_acceleration(ms, self.fid)[:3]
        S = self.directions
        if S is None:
            return TaskEval(p, J.copy(), a.copy())
        return TaskEval(S @ p, S @ J, S @ a)


class FrameOrientation(TaskMap):
    """x = log3(R R_0^T) [rad], the frame's world rotation vector from R_0 (module docstring).

    Args:
        model: the controller's rigid-body model.
        frame: frame name.
        base_rotation: R_0, the chart origin (rotation matrix world <- frame), shape (3, 3).
            A constant reference x_ref = 0 holds the frame at R_0.
    """

    unit = "rad"
    dim = 3

    def __init__(self, model: RigidBodyModel, frame: str, *, base_rotation: ArrayLike) -> None:
        self.model = model
        self.frame = frame
        self.fid = model.frame_id(frame)
        self.base_rotation = _rotation(base_rotation, "base_rotation")
        import pinocchio as pin  # lazily: importing this module must not need Pinocchio

        self._log3 = pin.log3

    def compute(self, ctx: Context) -> TaskEval:
        ms = ctx.model
        R = self.model.frame_rotation(ms, self.fid)
        x = np.asarray(self._log3(R @ self.base_rotation.T), dtype=float)
        theta = float(np.linalg.norm(x))
        if theta > math.pi - PI_MARGIN:
            raise ModelError(
                f"frame '{self.frame}' is {theta:.4f} rad from the orientation chart origin "
                "base_rotation; the SO(3) log chart is singular at pi rad: choose a base_rotation "
                "close to the orientations the task visits"
            )
        J6 = self.model.frame_jacobian(ms, self.fid)
        a6 = self.model.frame_bias_acceleration(ms, self.fid)
        Jw = J6[3:]
        w = Jw @ ctx.v
        Li = left_jacobian_inverse(x)
        xd = Li @ w
        Jdv = Li @ a6[3:] + left_jacobian_inverse_rate(x, xd) @ w
        return TaskEval(x, Li @ Jw, Jdv)


class FramePose(TaskMap):
    """x = [p; log3(R R_0^T)] (6-D: [m] then [rad]), a position and an orientation stacked.

    Args:
        model: the controller's rigid-body model.
        frame: frame name.
        base_rotation: R_0 of the orientation part, shape (3, 3).
    """

    unit = "m, rad"
    dim = 6

    def __init__(self, model: RigidBodyModel, frame: str, *, base_rotation: ArrayLike) -> None:
        self.position = FramePosition(model, frame)
        self.orientation = FrameOrientation(model, frame, base_rotation=base_rotation)
        self.frame = frame

    def compute(self, ctx: Context) -> TaskEval:
        a = self.position.compute(ctx)
        b = self.orientation.compute(ctx)
        return TaskEval(
            np.concatenate([a.x, b.x]), np.vstack([a.J, b.J]), np.concatenate([a.Jdot_v, b.Jdot_v])
        )
