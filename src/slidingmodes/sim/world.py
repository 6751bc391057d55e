"""Worlds: what the simulator integrates (plant + environment), the simulation's truth.

A :class:`World` has a state vector y, its derivative for a held command u, and the true signals
sensors read (positions, velocities, contact forces), computed vectorized over many instants.
Only the simulator touches a world; the controller sees sensor samples.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..core.types import ChannelSpec, FloatArray
from ..environment.contact import UnilateralSpring, no_contact_params
from ..errors import ParameterError
from ..plants.axis import Axis1D
from ..plants.base import Plant
from ..plants.piezo import PiezoStack
from .integrators import RHS_AXIS, RHS_PZT, compiled_rhs, rk4_compiled, rk4_reference


class World(ABC):
    """The simulated physics (see module docstring)."""

    n_state: int
    n_u: int

    @abstractmethod
    def initial_state(self) -> FloatArray:
        """y(0)."""

    @abstractmethod
    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        """y' for the held command u (reference path)."""

    @abstractmethod
    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        """True signals at instants t (m,) for states Y (m, n_state); arrays of shape (m,) or
        (m, k) per signal."""

    @abstractmethod
    def signal_specs(self) -> dict[str, ChannelSpec]:
        """Unit and meaning of each scalar signal (vector signals: ``name_i``)."""

    def compiled_kernel(self) -> tuple[int, FloatArray] | None:
        """(identifier of a compiled rhs in :mod:`.integrators`, its parameters), or None."""
        return None

    def probe_states(self) -> list[tuple[str, float, FloatArray]]:
        """States ``(where, t, y)`` at which the world's fastest modes live, for the check of
        the integration step (:mod:`.stability`): by default the initial state."""
        return [("the initial state", 0.0, self.initial_state())]

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        """True signals at one instant (what sensors read); override for speed."""
        return {k: v[0] for k, v in self.signals(np.array([t]), y[None, :]).items()}

    def integrate(
        self,
        y: FloatArray,
        t: float,
        u: FloatArray,
        h: float,
        n: int,
        record: FloatArray | None = None,
        *,
        compiled: bool = True,
    ) -> FloatArray:
        """n RK4 steps of size h from (t, y) with u held (ZOH)."""
        fast = self.compiled_kernel() if compiled else None
        if fast is None:
            return rk4_reference(self.derivative, y, t, u, h, n, record)
        kind, p = fast
        rec = record if record is not None else _NO_RECORD
        return rk4_compiled(kind, y, t, u, h, n, p, rec, record is not None)


_NO_RECORD = np.zeros((1, 1))


class OneDofWorld(World):
    """A 1-DOF plant (:class:`Axis1D` or :class:`PiezoStack`) with an optional unilateral
    contact, state y = [x, v, z...]. Signals: the plant's (x, v, ...) and ``F_e`` [N]."""

    def __init__(self, plant: Axis1D | PiezoStack, contact: UnilateralSpring | None = None):
        if not isinstance(plant, (Axis1D, PiezoStack)):
            raise ParameterError("plant", type(plant).__name__, "an Axis1D or a PiezoStack")
        self.plant = plant
        self.contact = contact
        self.n_state = 2 + plant.nz
        self.n_u = 1
        cp = contact.params() if contact is not None else no_contact_params()
        self._p = np.concatenate([cp, plant.kernel_params()])
        self._kind = RHS_PZT if isinstance(plant, PiezoStack) else RHS_AXIS
        self._compiled = plant.compiled
        self._is_pzt = isinstance(plant, PiezoStack)

    def initial_state(self) -> FloatArray:
        q, v, z = self.plant.initial_state()
        return np.concatenate([q, v, z])

    def compiled_kernel(self) -> tuple[int, FloatArray] | None:
        return (self._kind, self._p) if self._compiled else None

    def probe_states(self) -> list[tuple[str, float, FloatArray]]:
        """The initial state and, with a contact, the state just inside it (its stiffness
        over the mass is the fastest mode of a stiff load cell)."""
        out = super().probe_states()
        c = self.contact
        if c is not None:
            y = self.initial_state()
            y[0] = c.x_e + 1e-4 * max(abs(c.x_e), 1e-6)
            y[1] = 0.0
            out.append(("in contact", max(c.t_on, 0.0), y))
        return out

    def contact_force(self, t: FloatArray, x: FloatArray, v: FloatArray) -> FloatArray:
        if self.contact is None:
            return np.zeros_like(np.asarray(x, dtype=float))
        return self.contact.force(x, v, t)

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        if self._compiled:
            dy = np.empty(self.n_state)
            compiled_rhs(self._kind, t, y, u, self._p, dy)
            return dy
        pl: Plant = self.plant
        q, v, z = y[:1], y[1:2], y[2:]
        fe = float(self.contact_force(np.array(t), y[0], y[1])) if self.contact else 0.0
        tau = pl.actuator_force(u, z) - fe
        a = pl.acceleration(q, v, z, tau, t)
        return np.concatenate([v, a, pl.internal_derivative(q, v, z, u, t)])

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        x = float(y[0])
        v = float(y[1])
        fe = 0.0
        c = self.contact
        if c is not None and t >= c.t_on and x > c.x_e:
            fe = max(c.k_e * (x - c.x_e) + c.c_e * v, 0.0)
        out = {"x": np.array([x]), "v": np.array([v]), "F_e": np.array([fe])}
        if self._is_pzt:
            out["u_p"] = y[2:3].copy()
            out["h"] = y[3:4].copy()
        return out

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        Y = np.atleast_2d(Y)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = {"x": Y[:, 0], "v": Y[:, 1], "F_e": self.contact_force(t, Y[:, 0], Y[:, 1])}
        if isinstance(self.plant, PiezoStack):
            out["u_p"] = Y[:, 2]
            out["h"] = Y[:, 3]
        return out

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs = dict(self.plant.signal_specs())
        specs["F_e"] = ChannelSpec("N", "contact force F_e (true)")
        return specs
