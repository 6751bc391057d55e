"""Tracking manifolds sigma = G e + e', e = x(q) - x_ref (physics notes A.1; eqs. (2), (25)).

A :class:`TaskMap` gives the task coordinates x(q), their Jacobian J = dx/dq (with respect to the
generalized velocity) and the velocity-product term J' v. :class:`TrackingManifold` turns any task
map and reference into a manifold: sigma' = J q'' + (G e' + J' v - x_ref''), so its Jacobian is J
and its drift G e' + J' v - x_ref''. Joint tracking is the task map x = q[idx].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, TaskEval, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ParameterError
from ..references import Reference
from .base import Manifold, ManifoldEval, error_rate

ERROR_RATES = ("velocity", "difference")


class JointTask(TaskMap):
    """x = q[indices] for a vector-space joint set; J selects those velocity components.

    Args:
        indices: joint (velocity) indices, each in [0, nv).
        nv: number of generalized velocities of the plant.
        unit: unit of the joint coordinates ("m" for prismatic axes, "rad" for revolute).
    """

    def __init__(self, indices: Sequence[int], nv: int, *, unit: str = "m") -> None:
        idx = [int(i) for i in indices]
        if not idx or any(i < 0 or i >= nv for i in idx) or len(set(idx)) != len(idx):
            raise ParameterError("indices", list(indices), f"distinct joint indices in [0, {nv})")
        self.indices = np.asarray(idx, dtype=int)
        self.dim = len(idx)
        self.unit = unit
        self._J = np.zeros((self.dim, nv))
        self._J[np.arange(self.dim), self.indices] = 1.0
        self._zero = np.zeros(self.dim)

    @property
    def jacobian(self) -> FloatArray:
        """The constant selection matrix J (dim x nv), a read-only view."""
        view = self._J.view()
        view.flags.writeable = False
        return view

    def compute(self, ctx: Context) -> TaskEval:
        return TaskEval(ctx.q[self.indices], self._J, self._zero)


@dataclass
class _TrackingState:
    e_prev: FloatArray | None = None


def gain_vector(G: ArrayLike, dim: int, name: str) -> FloatArray:
    """``G`` as ``dim`` finite gains > 0 [1/s] (a scalar is repeated); :class:`ParameterError`
    naming the parameter ``name`` otherwise."""
    g = np.atleast_1d(np.asarray(G, dtype=float)).ravel()
    if g.size == 1:
        g = np.full(dim, g[0])
    if g.size != dim or np.any(g <= 0) or not np.all(np.isfinite(g)):
        raise ParameterError(name, np.asarray(G).tolist(), f"{dim} finite gains > 0 [1/s]")
    return g


class TrackingManifold(Manifold):
    """sigma = G e + e' with e = task.error(x(q), x_ref(t)) (physics notes A.1).

    Args:
        task: the task map x(q).
        reference: x_ref(t) with its derivatives, same dimension as the task.
        G: manifold slope G = diag(G_i) > 0 [1/s]; scalar or shape (dim,).
        error_rate: ``"velocity"`` (e' = J v - x_ref') or ``"difference"`` (backward difference
            of e over the control period).
        name: used for the recorded channels ``e_<name>_<i>``.
    """

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: ArrayLike,
        *,
        error_rate: str = "velocity",
        name: str = "task",
    ) -> None:
        if reference.dim != task.dim:
            raise ParameterError(
                "reference", reference.dim, f"a reference of dimension {task.dim} (the task's)"
            )
        if error_rate not in ERROR_RATES:
            raise ParameterError("error_rate", error_rate, f"one of {ERROR_RATES}")
        self.task = task
        self.reference = reference
        self.G = gain_vector(G, task.dim, "G")
        self.error_rate = error_rate
        self.name = name
        self.dim = task.dim

    def new_state(self) -> _TrackingState:
        return _TrackingState()

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        te = self.task.compute(ctx)
        r, rd, rdd = self.reference.evaluate(ctx.t)
        e = self.task.error(te.x, r)
        ed = error_rate(e, state.e_prev, te.J, ctx.v, rd, ctx.dt, self.error_rate)
        state.e_prev = e
        sigma = self.G * e + ed
        drift = self.G * ed + te.Jdot_v - rdd
        ch = {f"e_{self.name}_{i}": float(e[i]) for i in range(self.dim)}
        ch.update({f"ref_{self.name}_{i}": float(r[i]) for i in range(self.dim)})
        return ManifoldEval(sigma, te.J, drift, channels=ch)

    def channel_specs(self) -> dict[str, ChannelSpec]:
        u = self.task.unit
        specs = {
            f"e_{self.name}_{i}": ChannelSpec(u, f"tracking error e = x - x_ref of '{self.name}'")
            for i in range(self.dim)
        }
        specs.update(
            {
                f"ref_{self.name}_{i}": ChannelSpec(u, f"reference x_ref of '{self.name}'")
                for i in range(self.dim)
            }
        )
        return specs
