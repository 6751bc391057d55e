"""Nominal models with constant inertia: the controller's model of a prismatic axis or a stack.

The contract (:class:`~slidingmodes.core.model.ControlModel`, :class:`ModelState`) is in
:mod:`slidingmodes.core.model`; the rigid-body model is :class:`~.rigid_body.RigidBodyModel`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import ControlModel, ModelState
from ..core.types import FloatArray
from ..errors import ParameterError


class ConstantInertiaModel(ControlModel):
    """A model with constant inertia M_n and an optional known force n_n(q, v).

    Args:
        M: nominal inertia [kg], scalar or shape (nv, nv), symmetric positive definite.
        known_force: callable ``(q, v) -> n`` [N] (e.g. a nominal stiffness ``k_n q``), or None.
    """

    def __init__(
        self,
        M: ArrayLike,
        known_force: Callable[[FloatArray, FloatArray], FloatArray] | None = None,
    ) -> None:
        Mm = np.atleast_2d(np.asarray(M, dtype=float))
        if Mm.shape[0] != Mm.shape[1]:
            raise ParameterError("M", Mm.shape, "a square inertia matrix (nv, nv)")
        if not np.allclose(Mm, Mm.T) or np.any(np.linalg.eigvalsh(Mm) <= 0):
            raise ParameterError("M", Mm.tolist(), "a symmetric positive definite inertia [kg]")
        self.M = Mm
        self.Minv = np.linalg.inv(Mm)
        self.nq = self.nv = Mm.shape[0]
        self.known_force = known_force
        self._zero = np.zeros(self.nv)

    def evaluate(self, q: FloatArray, v: FloatArray) -> ModelState:
        n = self._zero if self.known_force is None else np.asarray(self.known_force(q, v), float)
        return ModelState(self.M, self.Minv, n, self._zero, q, v)


@dataclass(frozen=True)
class LinearForce:
    """A known linear force n(q, v) = K q + B v (nominal stiffness and damping).

    Args:
        K: stiffness [N/m], scalar or (nv, nv). B: damping [N s/m], scalar or (nv, nv).
    """

    K: ArrayLike = 0.0
    B: ArrayLike = 0.0

    def __call__(self, q: FloatArray, v: FloatArray) -> FloatArray:
        K = np.asarray(self.K, dtype=float)
        B = np.asarray(self.B, dtype=float)
        out: FloatArray = (K @ q if K.ndim == 2 else K * q) + (B @ v if B.ndim == 2 else B * v)
        return out
