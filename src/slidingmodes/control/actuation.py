"""Actuation: from the generalized force tau the controller wants to the actuator command u.

The controller computes tau in R^nv. An :class:`Actuation` maps it to the command the plant
accepts (N m for motors, V for the PZT amplifier), applies the actuator limits there, and maps the
applied command back to the generalized force actually applied, which the estimators use.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError
from .saturation import NoSaturation, Saturation


class Actuation(ABC):
    """tau (nv) -> command u (n_u) with limits -> applied tau (nv)."""

    saturation: Saturation

    @abstractmethod
    def command(self, tau: FloatArray, state: object = None) -> FloatArray:
        """Unbounded command for the requested generalized force."""

    @abstractmethod
    def applied_force(self, u: FloatArray, state: object = None) -> FloatArray:
        """Generalized force the (nominal) actuators apply for command ``u``."""

    def apply(self, tau: FloatArray, state: object = None) -> tuple[FloatArray, FloatArray, bool]:
        """Return ``(u_applied, tau_applied, saturated)``."""
        u = self.command(tau, state)
        ua, active = self.saturation.apply(u)
        return ua, self.applied_force(ua, state), active


@dataclass(frozen=True)
class DirectActuation(Actuation):
    """u = tau (joint torques or forces), with an optional bound (norm eq. (6) or clip)."""

    saturation: Saturation = field(default_factory=NoSaturation)

    def command(self, tau: FloatArray, state: object = None) -> FloatArray:
        return tau

    def applied_force(self, u: FloatArray, state: object = None) -> FloatArray:
        return u


@dataclass(frozen=True)
class GainActuation(Actuation):
    """u = tau / gain componentwise (e.g. PZT: gain k_u in N/V, u in V), bounds applied on u.

    Args:
        gain: nominal input gain, shape (nv,) or scalar [unit of tau per unit of u], nonzero.
        saturation: bounds in the command's unit (e.g. ClipSaturation(-30, 150) V).
    """

    gain: FloatArray
    saturation: Saturation

    def __init__(self, gain: ArrayLike, saturation: Saturation | None = None) -> None:
        g = np.atleast_1d(np.asarray(gain, dtype=float))
        if np.any(g == 0) or not np.all(np.isfinite(g)):
            raise ParameterError("gain", g.tolist(), "finite, nonzero input gains")
        object.__setattr__(self, "gain", g)
        object.__setattr__(self, "saturation", saturation or NoSaturation())

    def command(self, tau: FloatArray, state: object = None) -> FloatArray:
        return tau / self.gain

    def applied_force(self, u: FloatArray, state: object = None) -> FloatArray:
        return u * self.gain
