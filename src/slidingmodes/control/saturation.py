"""Control bounds: the norm saturation of eq. (6) and the per-actuator clip.

Both return the *applied* command; the controller feeds it back to its estimate of the unknown
dynamics (anti-windup, physics notes A.5).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError


class Saturation(ABC):
    """A map from a requested command to the applied one, ``apply(u) -> (u_applied, active)``."""

    @abstractmethod
    def apply(self, u: FloatArray) -> tuple[FloatArray, bool]:
        """Return the bounded command and whether the bound was active."""


@dataclass(frozen=True)
class NoSaturation(Saturation):
    """No bound."""

    def apply(self, u: FloatArray) -> tuple[FloatArray, bool]:
        return u, False


@dataclass(frozen=True)
class NormSaturation(Saturation):
    """Eq. (6): sat(u) = u if ||u||_2 <= u0 else u0 u / ||u||_2 (direction preserving).

    Args:
        bound: u0 > 0, in the unit of the command (N m for joint torques).
    """

    bound: float

    def __post_init__(self) -> None:
        if not (self.bound > 0) or not math.isfinite(self.bound):
            raise ParameterError("bound", self.bound, "bound > 0 (unit of the command)")

    def apply(self, u: FloatArray) -> tuple[FloatArray, bool]:
        nrm = float(np.sqrt(u @ u))
        if nrm <= self.bound:
            return u, False
        return u * (self.bound / nrm), True


@dataclass(frozen=True)
class ClipSaturation(Saturation):
    """Per-component clip to ``[lower_i, upper_i]`` (a voltage range, a motor current limit).

    Args:
        lower: lower bounds, shape (n_u,) or scalar, unit of the command.
        upper: upper bounds, shape (n_u,) or scalar; ``upper > lower``.
    """

    lower: FloatArray
    upper: FloatArray

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo = np.atleast_1d(np.asarray(lower, dtype=float))
        hi = np.atleast_1d(np.asarray(upper, dtype=float))
        if np.any(hi <= lo) or np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise ParameterError(
                "upper", hi.tolist(), f"upper > lower componentwise (lower = {lo.tolist()})"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def apply(self, u: FloatArray) -> tuple[FloatArray, bool]:
        if u.size == 1 and self.lower.size == 1:  # scalar fast path, same result
            x = float(u[0])
            lo = float(self.lower[0])
            hi = float(self.upper[0])
            if x < lo:
                return np.array([lo]), True
            if x > hi:
                return np.array([hi]), True
            return u, False
        v = np.minimum(np.maximum(u, self.lower), self.upper)
        return v, bool(np.any(v != u))


def symmetric_clip(bound: ArrayLike) -> ClipSaturation:
    """Clip to ``[-bound, bound]``."""
    b = np.atleast_1d(np.asarray(bound, dtype=float))
    if np.any(b <= 0):
        raise ParameterError("bound", b.tolist(), "bound > 0 (unit of the command)")
    return ClipSaturation(-b, b)
