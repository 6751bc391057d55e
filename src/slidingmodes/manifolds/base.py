"""The manifold contract: every control objective is a sliding manifold sigma = 0.

A manifold evaluated on a :class:`Context` gives a :class:`ManifoldEval`:

* ``sigma`` -- the sliding variable, shape (k,),
* ``J``     -- its Jacobian with respect to the generalized *velocity* (d sigma / d v), (k, nv),
* ``drift`` -- the known remainder of its derivative: sigma' = J q'' + drift, shape (k,).

With the model's accelerations q'' = P (tau - n) + a0 this gives the paper's projection
sigma' = J P tau + d (eqs. (18)-(20), (26)-(28), (33)-(35)) and the controller does the same
algebra for every objective. Manifolds are constant descriptions; anything that changes during a
run (a force/position mode, the previous error for a difference) lives in the object returned by
:meth:`Manifold.new_state`, which the controller owns.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.model import Context
from ..core.types import ChannelSpec, FloatArray


@dataclass
class ManifoldEval:
    """A manifold evaluated at one sample (see module docstring).

    ``sigma_prev``: sigma_{k-1} under the *current* definition, given only by manifolds whose
    definition changed at this sample (a mode switch); the discrete law then differences it
    instead of the stored value, which avoids a bump in the equivalent-control estimate.
    ``channels``: named scalars to record (errors, modes), documented by ``channel_specs``.
    """

    sigma: FloatArray
    J: FloatArray
    drift: FloatArray
    sigma_prev: FloatArray | None = None
    channels: dict[str, float] = field(default_factory=dict)


class Manifold(ABC):
    """A sliding manifold sigma(q, v, t) = 0 of dimension ``dim``."""

    name: str
    dim: int

    def new_state(self) -> Any:
        """Mutable per-run state (None if the manifold has none)."""
        return None

    def reset(self, ctx: Context, state: Any) -> None:  # noqa: B027 - optional hook
        """Initialize ``state`` from the first sample."""

    @abstractmethod
    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        """sigma, J = d sigma / d v and drift at the sample ``ctx``."""

    def channel_specs(self) -> dict[str, ChannelSpec]:
        """The channels this manifold records in ``ManifoldEval.channels``."""
        return {}


def error_rate(
    e: FloatArray,
    e_prev: FloatArray | None,
    J: FloatArray,
    v: FloatArray,
    rdot: FloatArray,
    dt: float | None,
    mode: str,
) -> FloatArray:
    """The error rate e' for sigma = G e + e'.

    ``mode="velocity"``: e' = J v - r' from the velocity estimate. ``mode="difference"``:
    e' = (e_k - e_{k-1}) / T, the backward difference of the *error* (physics notes B.2: this
    avoids the O(T) bias (T/2) x_ref'' of differencing x against an analytic x_ref').
    """
    if mode == "difference" and dt is not None:
        if e_prev is None:
            return np.zeros_like(e)
        return (e - e_prev) / dt
    return J @ v - rdot
