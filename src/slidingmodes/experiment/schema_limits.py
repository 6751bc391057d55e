"""Schema of the ``[limits]`` table of experiment files: limits as manifolds (issue 11).

Joint position, velocity and torque limits default to the robot's URDF (Pinocchio's model:
``lowerPositionLimit``/``upperPositionLimit``, ``velocityLimit``, ``effortLimit``); distance limits
(a frame point on one side of a plane, a minimum distance between two frames) are listed. Every
limit is a unilateral manifold on top of the hierarchy (:mod:`slidingmodes.manifolds.limits`,
:mod:`slidingmodes.control.limited`); ``rate_limit`` bounds the command's rate.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import StrictBool

from .schema_base import Spec, f


class PlaneLimitSpec(Spec):
    """A frame origin kept on the side of a plane its normal points to: n . (p - p_0) >= margin."""

    frame: str = f(..., "1", "frame whose origin is kept on the allowed side")
    point: list[float] | Literal["initial"] = f(..., "m", "a point of the plane (3,), world "
                                                "axes; 'initial': the frame's initial position")
    normal: list[float] = f(..., "1", "plane normal (3,) pointing into the allowed half-space")
    margin: float = f(0.0, "m", "distance kept from the plane", ge=0)
    activation: float = f(0.1, "m", "activation distance", gt=0)
    name: str | None = f(None, "1", "limit name (default plane_<frame>)")


class DistanceLimitSpec(Spec):
    """A minimum distance between the origins of two frames: |p_a - p_b| >= distance."""

    frame_a: str = f(..., "1", "first frame")
    frame_b: str = f(..., "1", "second frame")
    distance: float = f(..., "m", "minimum distance", gt=0)
    activation: float = f(0.1, "m", "activation distance", gt=0)
    name: str | None = f(None, "1", "limit name (default distance_<frame_a>_<frame_b>)")


class LimitsSpec(Spec):
    """The limits of a robot, enforced inside the hierarchy (module docstring)."""

    enabled: StrictBool = f(True, "1", "false: no limits at all (the comparison run)")
    joints: list[int] | Literal["all", "none"] = f(
        "all", "1", "joints with position limits (indices, 'all' or 'none')")
    lower: list[float] | None = f(None, "rad or m", "lower position bounds (default: URDF)")
    upper: list[float] | None = f(None, "rad or m", "upper position bounds (default: URDF)")
    margin: float = f(0.05, "rad or m", "joint positions kept this far inside their bounds",
                      ge=0)
    activation: float = f(0.3, "rad or m", "joint limits: activation distance", gt=0)
    G: float = f(10.0, "1/s", "braking-curve slope of position-type limits (e' = -G e)", gt=0)
    D: float = f(100.0, "1/s", "reaching gain of every limit (sigma' = -D sigma, D T < 2)", gt=0)
    delta: float = f(0.5, "unit of sigma / s", "hysteresis of the mode rule", ge=0)
    velocity: StrictBool = f(True, "1", "joint velocity limits on the position-limited joints")
    velocity_max: list[float] | None = f(None, "rad/s or m/s", "velocity bounds (default: URDF)")
    velocity_scale: float = f(0.95, "1", "velocity limits at this fraction of velocity_max",
                              gt=0, le=1)
    torque: StrictBool = f(True, "1", "torque limits inside the hierarchy")
    torque_max: list[float] | None = f(None, "N m or N", "torque bounds (default: URDF effort)")
    rate_limit: float = f(1000.0, "N m/s", "actuation torque-rate limit per joint (inf: off)",
                          gt=0)
    priority: Literal["strict", "weighted"] = f(
        "strict", "1", "strict: limits on top of the strict hierarchy; weighted: one weighted "
        "least-squares problem (the TSID-style comparison)")
    weights: list[float] | None = f(None, "1", "weighted: the limits', then each level's "
                                    "weight (default 1e4, 1e2, 1, ...)")
    planes: list[PlaneLimitSpec] = f([], "1", "frame points kept on one side of a plane")
    distances: list[DistanceLimitSpec] = f([], "1", "minimum distances between two frames")

    @property
    def rate(self) -> float | None:
        """The rate limit, None when off."""
        return None if math.isinf(self.rate_limit) else self.rate_limit
