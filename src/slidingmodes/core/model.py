"""The controller's model of the plant and what the controller knows at one sample.

At each sample a :class:`ControlModel` gives a :class:`ModelState` for the measured ``(q, v)``:

* ``M``  -- nominal inertia M_n(q), shape (nv, nv) [kg, kg m^2],
* ``P``  -- effective inverse inertia, so that the model's accelerations are
  ``q'' = P (tau - n) + a0``: ``P = M^-1`` for an unconstrained plant and ``P = N_phi M^-1``
  (eq. (16)) for a physically constrained one, shape (nv, nv),
* ``n``  -- the known part of the generalized forces (b + g, a nominal stiffness ...), shape (nv,),
  used as feedforward; zeros when nothing is known,
* ``a0`` -- known acceleration offset (the constraint term -J~_phi J_phi' v), shape (nv,).

The model is a constant description; per-sample numbers live in the returned ``ModelState``
(``data`` carries model-specific caches such as a Pinocchio ``Data``). The concrete models live
with the plants (:mod:`slidingmodes.plants.models`, :mod:`slidingmodes.plants.rigid_body`).

A :class:`Context` is one sample as the controller sees it; a :class:`TaskMap` turns it into task
coordinates x(q), their Jacobian J = dx/dq (with respect to the generalized velocity) and J' v.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .types import FloatArray


@dataclass
class ModelState:
    """The model evaluated at one sample (see module docstring for shapes and meaning)."""

    M: FloatArray
    P: FloatArray
    n: FloatArray
    a0: FloatArray
    q: FloatArray
    v: FloatArray
    data: Any = None  # model-specific (a Pinocchio Data, which has no type stubs), or None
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


@dataclass
class Context:
    """What the controller knows at one sample.

    Attributes:
        t: sample time [s].
        dt: control period [s], or None in continuous time.
        q: measured generalized positions, shape (nq,).
        v: velocity estimate, shape (nv,).
        signals: every measured signal by name (forces [N], ...), each an array.
        model: the controller's model evaluated at (q, v).
    """

    t: float
    dt: float | None
    q: FloatArray
    v: FloatArray
    signals: Mapping[str, FloatArray]
    model: ModelState


@dataclass
class TaskEval:
    """Task coordinates at one sample: x (k,), J (k, nv), Jdot_v = J' v (k,)."""

    x: FloatArray
    J: FloatArray
    Jdot_v: FloatArray


class TaskMap(ABC):
    """Task coordinates x(q) in R^dim (joint subset, frame position, orientation ...)."""

    dim: int
    unit: str = "m"

    @abstractmethod
    def compute(self, ctx: Context) -> TaskEval:
        """x, J and J' v at the sample (use ``ctx.model.data`` for kinematics caches)."""

    def error(self, x: FloatArray, r: FloatArray) -> FloatArray:
        """Task error e = x - x_ref (overridden by orientation tasks: the SO(3) log)."""
        return x - r
