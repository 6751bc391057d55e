"""The plant contract: the true physics of a fully actuated mechanical system, eq. (1).

    M(q) q'' + b(q, q') + g(q) = tau - tau_r

A :class:`Plant` is a constant description. Besides q and v it may carry internal states z
(amplifier lag, hysteresis) and its actuators may not accept torques directly (the PZT takes
volts): ``actuator_force(u, z)`` is the generalized force the actuators apply. The controller never
sees a plant; it has its own :class:`~slidingmodes.core.model.ControlModel`, which
``nominal_model()`` builds (optionally with parameter errors).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..core.model import ControlModel
from ..core.types import ChannelSpec, FloatArray


class Plant(ABC):
    """A fully actuated mechanical plant (true dynamics).

    Attributes:
        nq, nv: sizes of q and v. n_u: size of the actuator command. nz: internal states.
    """

    nq: int
    nv: int
    n_u: int
    nz: int = 0
    command_unit: str = "N"

    @abstractmethod
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q), shape (nv, nv)."""

    @abstractmethod
    def bias(self, q: FloatArray, v: FloatArray, z: FloatArray, t: float) -> FloatArray:
        """b(q, v) + g(q) plus friction and any other internal force, shape (nv,)."""

    def actuator_force(self, u: FloatArray, z: FloatArray) -> FloatArray:
        """Generalized force of the actuators for command u (default: u is the torque)."""
        return u

    def internal_derivative(
        self, q: FloatArray, v: FloatArray, z: FloatArray, u: FloatArray, t: float
    ) -> FloatArray:
        """z' (default: no internal states)."""
        return np.zeros(0)

    def acceleration(
        self, q: FloatArray, v: FloatArray, z: FloatArray, tau: FloatArray, t: float
    ) -> FloatArray:
        """q'' for the total generalized force ``tau`` (actuators minus interaction)."""
        return np.asarray(np.linalg.solve(self.mass_matrix(q), tau - self.bias(q, v, z, t)), float)

    @abstractmethod
    def initial_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q0, v0, z0)."""

    @abstractmethod
    def nominal_model(self, **errors: Any) -> ControlModel:
        """The controller's model of this plant (keyword arguments introduce model errors)."""

    def signal_specs(self) -> dict[str, ChannelSpec]:
        """True signals this plant exposes to sensors and trajectories (beyond q, v)."""
        return {}
