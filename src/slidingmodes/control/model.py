"""The controller's model of the plant: what a real controller knows.

At each sample the model gives a :class:`ModelState` for the measured ``(q, v)``:

* ``M``  -- nominal inertia M_n(q), shape (nv, nv) [kg, kg m^2],
* ``P``  -- effective inverse inertia, so that the model's accelerations are
  ``q'' = P (tau - n) + a0``: ``P = M^-1`` for an unconstrained plant and ``P = N_phi M^-1``
  (eq. (16)) for a physically constrained one, shape (nv, nv),
* ``n``  -- the known part of the generalized forces (b + g, a nominal stiffness ...), shape (nv,),
  used as feedforward; zeros when nothing is known,
* ``a0`` -- known acceleration offset (the constraint term -J~_phi J_phi' v), shape (nv,).

The model is a constant description; per-sample numbers live in the returned ``ModelState``
(``data`` carries model-specific caches such as a Pinocchio ``Data``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError

FloatArray = NDArray[np.float64]


@dataclass
class ModelState:
    """The model evaluated at one sample (see module docstring for shapes and meaning)."""

    M: FloatArray
    P: FloatArray
    n: FloatArray
    a0: FloatArray
    q: FloatArray
    v: FloatArray
    data: Any = None
    cache: dict[Any, Any] = field(default_factory=dict)


class ControlModel(ABC):
    """A nominal dynamic model M_n(q), n_n(q, v) of a fully actuated plant (eq. (1))."""

    nq: int
    nv: int

    @abstractmethod
    def evaluate(self, q: FloatArray, v: FloatArray) -> ModelState:
        """Evaluate the model at the measured configuration and velocity estimate."""

    def difference(self, q1: FloatArray, q0: FloatArray) -> FloatArray:
        """Tangent-space difference q1 - q0 (shape (nv,)); vector spaces subtract."""
        return q1 - q0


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

    K: Any = 0.0
    B: Any = 0.0

    def __call__(self, q: FloatArray, v: FloatArray) -> FloatArray:
        K = np.asarray(self.K, dtype=float)
        B = np.asarray(self.B, dtype=float)
        return (K @ q if K.ndim == 2 else K * q) + (B @ v if B.ndim == 2 else B * v)
