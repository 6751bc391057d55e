"""Actuation of a physically constrained plant with passive joints (physics notes §E.4).

On a closed chain any generalized force tau in R^n is equivalent to tau' = tau + J_phi^T mu: the
constraint force J_phi^T mu is absorbed by the multipliers and does not change q''
(N_phi^T J_phi^T = 0, eq. (16)). Choosing

    mu = -(S_p J_phi^T)^-1 S_p tau           (S_p selects the passive joints)

makes the passive components of tau' zero, and the motors apply

    tau_a = S_a tau' = S_a (I - J_phi^T (S_p J_phi^T)^-1 S_p) tau        [N m], shape (n_a,).

For a Cartesian force F at a point with Jacobian J_P this is tau_a = J_r^T F with
J_r = J_P S = dP/dq_a, S = [I; -J_p^-1 J_a] (the nonlinear force-torque map of the x-y master).

The map depends on the configuration. :class:`ConstrainedActuation` takes it from the
``ModelState`` passed as ``state`` or, when none is passed (the controller's default call), from
the ``last_state`` of its :class:`~slidingmodes.plants.five_bar.ConstrainedRigidBodyModel`: the
controller evaluates its model just before it maps the torque, in every step. Before the model's
first evaluation the map uses the model's configuration ``q_ref`` given at construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import ModelState
from ..core.types import FloatArray
from ..errors import ParameterError
from ..plants.five_bar import (
    ConstrainedRigidBodyModel,
    actuated_basis,
    constraint_terms,
)
from .actuation import Actuation
from .saturation import ClipSaturation, NoSaturation, Saturation


class ConstrainedActuation(Actuation):
    """tau (nv,) -> tau_a = S_a tau' (n_a,) [N m] with a bound on tau_a (module docstring).

    Args:
        model: the controller's constrained model (its evaluated states give J_phi).
        actuated: velocity indices of the actuated joints; the others are passive. Their number
            must equal nv - m (m = constraint dimension) so that S_p J_phi^T is square.
        saturation: bound on tau_a, e.g. ``symmetric_clip(2.0)`` (|tau_a,i| <= 2 N m, the
            motors' limit) or ``NormSaturation`` (eq. (6)).
        q_ref: configuration [rad] used when the map is needed before the model's first
            evaluation (a non-zero initial torque at the controller's reset); None: such a call
            raises :class:`ParameterError`.
    """

    def __init__(
        self,
        model: ConstrainedRigidBodyModel,
        actuated: Sequence[int],
        saturation: Saturation | None = None,
        *,
        q_ref: ArrayLike | None = None,
    ) -> None:
        if not isinstance(model, ConstrainedRigidBodyModel):
            raise ParameterError("model", type(model).__name__, "a ConstrainedRigidBodyModel")
        act = tuple(int(i) for i in actuated)
        nv = model.nv
        if len(set(act)) != len(act) or any(i < 0 or i >= nv for i in act):
            raise ParameterError("actuated", list(actuated), f"distinct joint indices in [0, {nv})")
        passive = tuple(i for i in range(nv) if i not in act)
        if len(passive) != model.m:
            raise ParameterError(
                "actuated", list(act),
                f"{nv - model.m} actuated joints: the {model.m} passive ones must match the "
                f"constraint dimension m = {model.m}",
            )
        self.model = model
        self.actuated = act
        self.passive = passive
        self.n_a = len(act)
        self.saturation = saturation or NoSaturation()
        self._q_ref = None if q_ref is None else np.asarray(q_ref, dtype=float)

    # -- the configuration-dependent maps ---------------------------------------------------
    def _state(self, state: object) -> ModelState:
        if isinstance(state, ModelState):
            return state
        ms = self.model.last_state
        if ms is None:
            q = self._q_ref
            if q is None:
                raise ParameterError(
                    "q_ref", None,
                    "a configuration for the actuation map before the model's first evaluation",
                )
            ms = self.model.evaluate(q, np.zeros(self.model.nv))
        return ms

    def passive_free(self, tau: FloatArray, state: object = None) -> FloatArray:
        """tau' = tau + J_phi^T mu with zero passive components (nv,)."""
        J = constraint_terms(self._state(state)).J
        Jp_T = J[:, list(self.passive)].T  # S_p J_phi^T, (n_p, m)
        mu = -np.linalg.solve(Jp_T, np.asarray(tau, dtype=float)[list(self.passive)])
        return np.asarray(tau + J.T @ mu, dtype=float)

    def basis(self, state: object = None) -> FloatArray:
        """S (nv, n_a) with consistent velocities v = S v_a."""
        return actuated_basis(constraint_terms(self._state(state)).J, self.actuated, self.passive)

    def reduced_jacobian(self, J_x: FloatArray, state: object = None) -> FloatArray:
        """J_r = J_x S: the Jacobian of a task with respect to the actuated joints (k, n_a)."""
        return np.asarray(J_x @ self.basis(state), dtype=float)

    def torques_for_force(self, J_x: FloatArray, F: ArrayLike, state: object = None) -> FloatArray:
        """tau_a = J_r^T F for a force F at a point with Jacobian J_x (physics notes §E.4)."""
        return np.asarray(self.reduced_jacobian(J_x, state).T @ np.asarray(F, dtype=float))

    # -- Actuation contract -----------------------------------------------------------------------
    def command(self, tau: FloatArray, state: object = None) -> FloatArray:
        tau = np.asarray(tau, dtype=float)
        if not np.any(tau):
            return np.zeros(self.n_a)
        return self.passive_free(tau, state)[list(self.actuated)]

    def applied_force(self, u: FloatArray, state: object = None) -> FloatArray:
        """S_a^T tau_a: the generalized force of the motors (zeros on the passive joints)."""
        out = np.zeros(self.model.nv)
        out[list(self.actuated)] = u
        return out

    def describe(self) -> dict[str, Any]:
        return {"actuated": list(self.actuated), "passive": list(self.passive),
                "saturation": type(self.saturation).__name__}


class TeleoperatorActuation(Actuation):
    """tau (6,) -> u = [tau_a (2) of the five-bar (passive-joint actuation, tau_a = J_r^T F),
    f_s_x, f_s_y] with a per-command bound: a symmetric clip to ``bounds`` (4,) [N m, N m, N, N]
    or the given ``saturation``."""

    def __init__(self, master: ConstrainedActuation, bounds: FloatArray | None = None, *,
                 saturation: Saturation | None = None) -> None:
        self.master = master
        self.nm = master.model.nv
        if saturation is None:
            if bounds is None:
                raise ParameterError("bounds", None, "the command bounds (4,) or a saturation")
            b = np.asarray(bounds, dtype=float)
            saturation = ClipSaturation(-b, b)
        self.saturation = saturation

    def command(self, tau: FloatArray, state: object = None) -> FloatArray:
        return np.concatenate([self.master.command(tau[: self.nm]), tau[self.nm :]])

    def applied_force(self, u: FloatArray, state: object = None) -> FloatArray:
        na = self.master.n_a
        return np.concatenate([self.master.applied_force(u[:na]), u[na:]])
