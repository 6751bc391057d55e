"""Limits as manifolds: unilateral objectives enforced at the top of the hierarchy (issue 11).

A limit keeps a scalar task coordinate x(q) (or its rate) on one side of a bound. Its *gap*

    e = s (x - b) <= 0 allowed,            s = +1 for an upper bound, -1 for a lower bound

is negative inside the allowed set. While the limit is released it does nothing. When active it
is a sliding manifold at its boundary with its own reaching law sigma' = -D sigma:

* position type (joint positions, a point on one side of a plane, a minimum distance):
  ``sigma = G e + e'``. On sigma = 0 the gap obeys e' = -G e: the boundary is approached along the
  braking curve e(t) = e_a exp(-G t) and never crossed, a *designed deceleration* instead of a wall.
* velocity type (joint velocities): ``sigma = e = s (x' - b)``; on sigma = 0 the rate sits at its
  bound.

Both manifolds lie the limit's *inset* mu inside the bound (sigma = G (e + mu) + e',
sigma = e + mu; :func:`ride_inset`: mu = delta / D or delta / (G D), so an error on sigma' up to
the hysteresis delta rides inside the bound); the gap e is always measured against the bound.

Mode rule (:func:`~slidingmodes.manifolds.mode_rule.hysteretic_mode`, the one rule of the force
limit, Sec. II-D): ``reached`` = sigma >= 0 (the motion has reached the braking curve) and, for the
position type, e >= -activation (within the activation distance of the boundary); ``push`` =
sigma'_free + D sigma, the rate the levels below would give sigma without the limit above the
limit's own reaching law (the controller computes it: :mod:`slidingmodes.control.limited`). The
limit enters when reached and push >= -delta / 2 and leaves when push <= -delta: it releases when
the motion commanded below no longer presses against it.

Constructors: :func:`joint_position_limits` (URDF bounds with a margin), :func:`joint_velocity_limits`,
:class:`PlaneLimit` (a frame point on one side of a plane), :class:`DistanceLimit` (a minimum
distance between two frames). Each limit is scalar (``dim = 1``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, ControlModel, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ParameterError
from .base import Manifold, ManifoldEval
from .mode_rule import hysteretic_mode
from .tracking import JointTask
from .virtual_constraint import FrameDistance, PointOnPlane

KINDS = ("position", "velocity")
SIDES = ("upper", "lower")
#: priority groups of the limits, highest first: each group with an active limit is one level
#: above the levels (control.limited), so where the active limits cannot all be held the lower
#: groups give way: the safety planes and distances (0), then the joint positions (1), then
#: the joint velocities (2)
PRIORITY_SAFETY, PRIORITY_POSITION, PRIORITY_VELOCITY = 0, 1, 2
PRIORITY_GROUPS = (PRIORITY_SAFETY, PRIORITY_POSITION, PRIORITY_VELOCITY)


@dataclass
class LimitState:
    """Per-run state of a limit: its mode and the last gap and sliding variable."""

    active: bool = False
    e: float = -math.inf
    sigma: float = -math.inf


def _positive(name: str, value: float, unit: str) -> float:
    if not (value > 0) or not math.isfinite(value):
        raise ParameterError(name, value, f"{name} > 0 [{unit}]")
    return float(value)


class UnilateralLimit(Manifold):
    """One limit on a 1-D task coordinate (module docstring).

    Args:
        task: 1-D task map x(q) (a joint, a distance to a plane, a distance between frames).
        bound: the bound b [unit of the task; per second for ``kind = "velocity"``].
        side: ``"upper"`` (x <= b) or ``"lower"`` (x >= b).
        kind: ``"position"`` (sigma = G e + e') or ``"velocity"`` (sigma = e on the rate).
        G: braking-curve slope [1/s] (position type).
        D: the limit's reaching gain [1/s] (sigma' = -D sigma while active).
        activation: activation distance [unit of the task] (position type): the limit can enter
            only within this distance of its bound; velocity type: the velocity margin [unit/s]
            within which it can enter (0: only at the bound; :func:`velocity_activation`).
        delta: hysteresis of the mode rule [unit of sigma per second].
        reach: position type: the braking curve may be entered from sigma >= -reach [unit/s]
            (0: only on it; :func:`braking_gains`); ignored for the velocity type.
        inset: the manifold's own bound lies this far inside ``bound`` [unit of the task;
            per second for the velocity type]: it brakes before the bound with a designed
            margin (:attr:`inset`; None: :func:`ride_inset` of the limit's delta, G and D,
            so an error on sigma' up to delta / 2 rides inside the bound; 0: at the bound).
            The gap (channel ``gap_<name>``) is always measured against ``bound``.
        priority: its priority group (``PRIORITY_GROUPS``; default: joint position 1,
            velocity 2; :class:`PlaneLimit` and :class:`DistanceLimit`: 0).
        name: channel prefix (``active_<name>``, ``gap_<name>``).
    """

    dim = 1

    def __init__(
        self,
        task: TaskMap,
        bound: float,
        *,
        side: str,
        kind: str = "position",
        G: float = 10.0,
        D: float = 100.0,
        activation: float = 0.2,
        delta: float = 0.5,
        reach: float = 0.0,
        priority: int | None = None,
        inset: float | None = None,
        name: str,
    ) -> None:
        if task.dim != 1:
            raise ParameterError("task", task.dim, "a 1-D task map")
        if side not in SIDES:
            raise ParameterError("side", side, f"one of {SIDES}")
        if kind not in KINDS:
            raise ParameterError("kind", kind, f"one of {KINDS}")
        if not math.isfinite(bound):
            raise ParameterError("bound", bound, "a finite bound")
        self.task = task
        self.bound = float(bound)
        self.side = side
        self.sign = 1.0 if side == "upper" else -1.0
        self.kind = kind
        self.G = _positive("G", G, "1/s")
        self.D = _positive("D", D, "1/s")
        if not (activation >= 0) or not math.isfinite(activation):
            raise ParameterError("activation", activation, f"activation >= 0 [{task.unit}]")
        self.activation = float(activation)
        if not (delta >= 0) or not math.isfinite(delta):
            raise ParameterError("delta", delta, "delta >= 0 [unit of sigma per s]")
        self.delta = float(delta)
        if not (reach >= 0):
            raise ParameterError("reach", reach, f"reach >= 0 [{task.unit}/s] (inf: the push "
                                 "alone decides within the activation distance)")
        self.reach = float(reach) if kind == "position" else 0.0
        if priority is None:
            priority = PRIORITY_POSITION if kind == "position" else PRIORITY_VELOCITY
        if priority not in PRIORITY_GROUPS:
            raise ParameterError("priority", priority, f"one of {PRIORITY_GROUPS}")
        self.priority = int(priority)
        if inset is not None and (not (inset >= 0) or not math.isfinite(inset)):
            raise ParameterError("inset", inset, f"inset >= 0 [{task.unit}"
                                 f"{'/s' if kind == 'velocity' else ''}] (none: derived)")
        self._inset = None if inset is None else float(inset)
        self.name = name

    @property
    def inset(self) -> float:
        """How far inside its bound the limit's manifold sits (the ``inset`` argument, else
        :func:`ride_inset` of the current delta, G and D: the gains may be set after
        construction, e.g. by :func:`braking_gains`)."""
        if self._inset is not None:
            return self._inset
        return ride_inset(self.kind, self.delta, self.G, self.D)

    def new_state(self) -> LimitState:
        return LimitState()

    def gap(self, x: float, xdot: float) -> float:
        """e = s (x - b) (position type) or s (x' - b) (velocity type); <= 0 is allowed."""
        val = x if self.kind == "position" else xdot
        return self.sign * (val - self.bound)

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        te = self.task.compute(ctx)
        xdot = float(te.J[0] @ ctx.v)
        e = self.gap(float(te.x[0]), xdot)
        s = self.sign
        mu = self.inset
        if self.kind == "position":
            sigma = self.G * (e + mu) + s * xdot
            J = s * te.J
            drift = np.array([s * float(te.Jdot_v[0]) + self.G * s * xdot])
        else:
            sigma = e + mu
            J = s * te.J
            drift = np.array([s * float(te.Jdot_v[0])])
        state.e = e
        state.sigma = sigma
        return ManifoldEval(np.array([sigma]), J, drift,
                            channels={f"gap_{self.name}": e})

    def reached(self, state: LimitState) -> bool:
        """Position type: the motion is within ``reach`` of its braking curve
        (sigma >= -reach) and within the activation distance; velocity type: the rate is
        within ``activation`` of its bound."""
        if self.kind == "velocity":
            return state.sigma >= -self.activation
        return state.sigma >= -self.reach and state.e >= -self.activation

    def update_mode(self, state: LimitState, push: float) -> bool:
        """Apply the shared hysteretic rule with ``push`` (module docstring); the new mode."""
        state.active = hysteretic_mode(state.active, self.reached(state), push, self.delta)
        return state.active

    def channel_specs(self) -> dict[str, ChannelSpec]:
        unit = self.task.unit if self.kind == "position" else f"{self.task.unit}/s"
        return {
            f"gap_{self.name}": ChannelSpec(unit, f"limit {self.name}: gap s (x - b), <= 0 "
                                            "allowed (measured)"),
            f"active_{self.name}": ChannelSpec("1", f"limit {self.name}: 1 while active"),
        }


def ride_inset(kind: str, delta: float, G: float, D: float) -> float:
    """The designed margin of a limit's manifold inside its bound [unit, or unit/s].

    The sampled law with a one-sample-old estimate leaves an error on sigma' (the estimate's
    lag); against a constant error eps the law sigma' = -D sigma + eps rides at sigma = eps / D,
    i.e. past its manifold by e = eps / D (velocity type, sigma = e) or eps / (G D) (position
    type, sigma = G e + e' with e' = 0). The mode rule already allows the push an error of
    delta / 2 (enter at push >= -delta / 2); the manifold is placed that ride error inside
    the bound, so an error up to delta / 2 rides inside it:

        inset = delta / (2 D)   (velocity),      inset = delta / (2 G D)   (position)."""
    if kind == "velocity":
        return delta / D
    return delta / (G * D)


def _joint_bounds(values: ArrayLike | None, default: FloatArray, name: str) -> FloatArray:
    if values is None:
        return np.asarray(default, dtype=float).copy()
    a = np.asarray(values, dtype=float).ravel()
    if a.size != default.size:
        raise ParameterError(name, a.tolist(), f"{default.size} values (one per joint)")
    return a


def urdf_limits(model: ControlModel) -> dict[str, FloatArray]:
    """The joint limits of a rigid-body model, read from its Pinocchio model (the URDF):
    ``lower`` / ``upper`` positions [rad or m] (nq,), ``velocity`` [rad/s or m/s] (nv,),
    ``effort`` [N m or N] (nv,)."""
    pm = getattr(model, "pin_model", None)
    if pm is None:
        raise ParameterError("limits", type(model).__name__,
                             "a rigid-body (URDF) model for the default limits; give bounds")
    return {
        "lower": np.array(pm.lowerPositionLimit, dtype=float),
        "upper": np.array(pm.upperPositionLimit, dtype=float),
        "velocity": np.array(pm.velocityLimit, dtype=float),
        "effort": np.array(pm.effortLimit, dtype=float),
    }


def joint_position_limits(
    nv: int,
    joints: Sequence[int],
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    margin: float = 0.0,
    unit: str = "rad",
    **kw: Any,
) -> list[UnilateralLimit]:
    """Upper and lower position limits of ``joints``: q_j <= upper_j - margin and
    q_j >= lower_j + margin (lower, upper: (nv,) [rad]; margin [rad]); ``kw``: G, D,
    activation, delta of :class:`UnilateralLimit`. Joints whose bounds are infinite are skipped."""
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    if not (margin >= 0) or not math.isfinite(margin):
        raise ParameterError("margin", margin, "margin >= 0 [rad]")
    out: list[UnilateralLimit] = []
    for j in joints:
        if not 0 <= j < nv:
            raise ParameterError("joints", j, f"joint indices in [0, {nv})")
        if hi[j] - lo[j] <= 2 * margin:
            raise ParameterError("margin", margin, f"margin < half the range of joint {j} "
                                 f"({0.5 * (hi[j] - lo[j]):.4g})")
        tk = JointTask([j], nv, unit=unit)
        if math.isfinite(hi[j]):
            out.append(UnilateralLimit(tk, hi[j] - margin, side="upper", name=f"q{j}_upper",
                                       **kw))
        if math.isfinite(lo[j]):
            out.append(UnilateralLimit(tk, lo[j] + margin, side="lower", name=f"q{j}_lower",
                                       **kw))
    return out


def velocity_activation(effort: ArrayLike, rate_limit: float, P_diag: ArrayLike
                        ) -> tuple[FloatArray, FloatArray]:
    """The reaching gain D_v [1/s] and activation margin m_v [rad/s] of each joint's velocity
    limit under an effort limit tau_max and a torque-rate limit rho (all (nv,) but rho).

    Alone on joint j a torque gives the acceleration P_jj tau (P = M^-1): at most
    a_max = P_jj tau_max, changed at most at j_max = P_jj rho. On the limit's manifold
    sigma' = -D_v sigma the velocity approaches its bound along e(t) = e_a exp(-D_v t) with the
    acceleration D_v |e| and its rate D_v^2 |e|: starting from a_max it needs the jerk D_v a_max,
    so D_v = j_max / a_max = rho / tau_max, and the acceleration a_max meets the manifold's
    D_v |e| at |e| = a_max / D_v: m_v = tau_max^2 P_jj / rho."""
    tm = np.asarray(effort, dtype=float)
    pd = np.asarray(P_diag, dtype=float)
    return rate_limit / tm, tm * tm * pd / rate_limit


@dataclass(frozen=True)
class Braking:
    """A position limit's braking gains (:func:`braking_gains`): G [1/s], D [1/s], reach
    [unit/s], activation [unit]; and what they came from: the coordinate's speed bound v_x
    [unit/s], its available deceleration a_max [unit/s^2] and jerk j_max [unit/s^3]."""

    G: float
    D: float
    reach: float
    activation: float
    v_x: float
    a_max: float
    j_max: float


def braking_gains(J: ArrayLike, P: ArrayLike, bias: ArrayLike, effort: ArrayLike,
                  rate_limit: float, v_bound: ArrayLike, *, G: float, D: float,
                  activation: float) -> Braking:
    """The braking curve of a position limit that the effort, rate and velocity limits allow.

    x: the limit's coordinate, J (nv,) its Jacobian at q_0, P = M^-1 (nv, nv), ``bias`` the
    gravity/bias torque at q_0 (nv,), ``effort`` tau_max (nv,), ``rate_limit`` rho, ``v_bound``
    the joint velocity bounds (nv,). Alone on x, a task force f (tau = J^T f) gives
    x'' = (J P J^T) f; the joints allow |J_j f| <= tau_max_j - |bias_j| and |J_j f'| <= rho:

        a_max = (J P J^T) min_j (tau_max_j - |bias_j|) / |J_j|,
        j_max = (J P J^T) rho / max_j |J_j|,        v_x = sum_j |J_j| v_bound_j

    (a joint: a_max = P_jj (tau_max_j - |g_j|), j_max = P_jj rho, v_x its velocity bound).
    On the braking curve sigma = G e + e' = 0 the deceleration is G |e'| <= G v_x, so G is
    lowered to a_max / v_x where that is less. Entering from sigma = -m with its law
    sigma' = -D sigma, the limit meets the free motion where the free sigma' = G e' + e''
    (G v_x at the speed bound with e'' = 0) equals D m: from m = reach = G v_x / D the
    acceleration is continuous at entry, and the jerk asked there is D G v_x, so
    D = j_max / (G v_x) (capped at the limit's D). On that law e' = v (D exp(-G t) -
    G exp(-D t)) / (D - G), never a deceleration above G v; the gap closes by its integral,
    v_x (1/G + 1/D), the braking distance, and the activation distance is raised to it where
    it is shorter. A coordinate the effort cannot brake (a_max <= 0) or that no joint moves
    keeps G, D and activation, with reach 0 (entry on the braking curve)."""
    Jr = np.asarray(J, dtype=float).ravel()
    aJ = np.abs(Jr)
    nz = aJ > 1e-9 * max(float(aJ.max(initial=0.0)), 1e-300)
    lam = float(Jr @ np.asarray(P, dtype=float) @ Jr)
    spare = np.asarray(effort, dtype=float) - np.abs(np.asarray(bias, dtype=float))
    v_x = float(aJ @ np.asarray(v_bound, dtype=float))
    if not nz.any() or not lam > 0 or not v_x > 0 or not math.isfinite(v_x):
        return Braking(G, D, 0.0, activation, v_x, 0.0, 0.0)
    a_max = lam * float(np.min(spare[nz] / aJ[nz]))
    j_max = lam * float(rate_limit) / float(aJ.max())
    if not a_max > 0:
        return Braking(G, D, 0.0, activation, v_x, a_max, j_max)
    Gb = min(G, a_max / v_x)
    Db = min(D, j_max / (Gb * v_x))
    return Braking(Gb, Db, math.inf, max(activation, v_x * (1.0 / Gb + 1.0 / Db)),
                   v_x, a_max, j_max)


def joint_velocity_limits(
    nv: int, joints: Sequence[int], v_max: ArrayLike, *, scale: float = 1.0, unit: str = "rad",
    D: ArrayLike = 100.0, delta: float = 0.5, activation: ArrayLike = 0.0,
) -> list[UnilateralLimit]:
    """|v_j| <= scale v_max_j for ``joints`` (v_max: (nv,) [rad/s]), two velocity-type limits
    each; D [1/s] and activation [rad/s]: a scalar or one per joint (:func:`velocity_activation`;
    activation 0: the limit enters only at its bound)."""
    vm = np.asarray(v_max, dtype=float)
    Dv = np.broadcast_to(np.asarray(D, dtype=float), (nv,))
    av = np.broadcast_to(np.asarray(activation, dtype=float), (nv,))
    if not (0 < scale <= 1):
        raise ParameterError("velocity_scale", scale, "0 < scale <= 1")
    out: list[UnilateralLimit] = []
    for j in joints:
        if not (vm[j] > 0) or not math.isfinite(vm[j]):
            continue
        tk = JointTask([j], nv, unit=unit)
        b = scale * float(vm[j])
        kw: dict[str, Any] = {"kind": "velocity", "D": float(Dv[j]), "delta": delta,
                              "activation": float(av[j])}
        out.append(UnilateralLimit(tk, b, side="upper", name=f"v{j}_upper", **kw))
        out.append(UnilateralLimit(tk, -b, side="lower", name=f"v{j}_lower", **kw))
    return out


class PlaneLimit(UnilateralLimit):
    """A frame origin kept on the side of a plane its normal points to:
    n . (p - p_0) >= margin [m] (``PointOnPlane`` task; n normalized; world axes).

    Args:
        model: the controller's rigid-body model. frame: frame name. point: p_0 [m] (3,).
        normal: n (3,), pointing into the allowed half-space. margin: [m], >= 0.
        kw: G, D, activation, delta, name of :class:`UnilateralLimit`.
    """

    def __init__(self, model: Any, frame: str, *, point: ArrayLike, normal: ArrayLike,
                 margin: float = 0.0, **kw: Any) -> None:
        if not (margin >= 0) or not math.isfinite(margin):
            raise ParameterError("margin", margin, "margin >= 0 [m]")
        kw.setdefault("name", f"plane_{frame}")
        kw.setdefault("priority", PRIORITY_SAFETY)
        super().__init__(PointOnPlane(model, frame, point=point, normal=normal), float(margin),
                         side="lower", **kw)
        self.frame = frame


class DistanceLimit(UnilateralLimit):
    """A minimum distance between the origins of two frames: |p_a - p_b| >= distance [m]
    (``FrameDistance`` task, whose phi = |p_a - p_b| - distance is kept >= 0).

    Args:
        model: the controller's rigid-body model. frame_a, frame_b: frame names (distinct).
        distance: the minimum distance [m], > 0.
        kw: G, D, activation, delta, name of :class:`UnilateralLimit`.
    """

    def __init__(self, model: Any, frame_a: str, frame_b: str, *, distance: float,
                 **kw: Any) -> None:
        kw.setdefault("name", f"distance_{frame_a}_{frame_b}")
        kw.setdefault("priority", PRIORITY_SAFETY)
        super().__init__(FrameDistance(model, frame_a, frame_b, distance=distance), 0.0,
                         side="lower", **kw)
        self.frames = (frame_a, frame_b)
        self.distance = float(distance)
