"""Contact of a robot frame with a flat surface (a table or a wall), for multibody worlds.

Only the description lives here; worlds (the Pinocchio one, the MuJoCo backend) realize it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError


@dataclass(frozen=True)
class Table:
    """A flat unilateral surface: the plane {p : n . (p - point) = 0}, the robot side n . (p - point) > 0.

    The analytic contact model is a spring-damper on the penetration depth
    delta = -n . (p - point) > 0 (eq. (1) tau_r = J^T F, F = (K_P delta + K_D delta') n, never
    pulling) plus optional viscous tangential friction.

    Args:
        point: a point of the surface [m], shape (3,).
        normal: outward normal (pointing to the robot side), shape (3,), normalized here.
        stiffness: K_P [N/m] > 0. damping: K_D [N s/m] >= 0.
        tangential_damping: viscous friction coefficient along the surface [N s/m] >= 0.
        friction: Coulomb friction coefficient (used by backends with a friction model) >= 0.
    """

    point: FloatArray
    normal: FloatArray
    stiffness: float
    damping: float = 0.0
    tangential_damping: float = 0.0
    friction: float = 0.0

    def __init__(
        self,
        point: ArrayLike,
        normal: ArrayLike = (0.0, 0.0, 1.0),
        *,
        stiffness: float,
        damping: float = 0.0,
        tangential_damping: float = 0.0,
        friction: float = 0.0,
    ) -> None:
        pt = np.asarray(point, dtype=float).reshape(3)
        n = np.asarray(normal, dtype=float).reshape(3)
        nn = float(np.linalg.norm(n))
        if not (nn > 0) or not math.isfinite(nn):
            raise ParameterError("normal", n.tolist(), "a nonzero normal vector")
        for name, val in (("stiffness", stiffness),):
            if not (val > 0) or not math.isfinite(val):
                raise ParameterError(name, val, f"{name} > 0 [N/m]")
        for name, val in (
            ("damping", damping),
            ("tangential_damping", tangential_damping),
            ("friction", friction),
        ):
            if not (val >= 0) or not math.isfinite(val):
                raise ParameterError(name, val, f"{name} >= 0")
        object.__setattr__(self, "point", pt)
        object.__setattr__(self, "normal", n / nn)
        object.__setattr__(self, "stiffness", float(stiffness))
        object.__setattr__(self, "damping", float(damping))
        object.__setattr__(self, "tangential_damping", float(tangential_damping))
        object.__setattr__(self, "friction", float(friction))

    def penetration(self, p: FloatArray) -> float:
        """delta = -n . (p - point) [m] (> 0 in contact)."""
        return float(-self.normal @ (np.asarray(p, dtype=float) - self.point))
