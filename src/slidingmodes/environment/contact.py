"""Unilateral spring-damper contacts: the environment as another mechanical system (eq. (1) tau_r).

F_e = k_e (x - x_e) + c_e x'  while x > x_e (and the contact exists), else 0; a unilateral contact
never pulls, so F_e >= 0. The load cell of the PZT experiment and the wall of the bilateral slave
are instances. ``t_on`` lets the environment appear at a given time (the PZT run starts free).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import ParameterError

#: number of slots of a contact in a 1-DOF kernel parameter vector
CONTACT_PARAMS = 5


@nb.njit(cache=True, inline="always")
def contact_force(x: float, v: float, t: float, p: np.ndarray, o: int) -> float:
    """F_e of the contact whose parameters start at ``p[o]``: [enabled, x_e, k_e, c_e, t_on]."""
    if p[o] == 0.0 or t < p[o + 4]:
        return 0.0
    pen = x - p[o + 1]
    if pen <= 0.0:
        return 0.0
    f = p[o + 2] * pen + p[o + 3] * v
    return f if f > 0.0 else 0.0


@dataclass(frozen=True)
class UnilateralSpring:
    """A unilateral spring-damper contact on a 1-DOF coordinate (contact when x > x_e).

    Args:
        x_e: contact position [m].
        k_e: contact stiffness [N/m], >= 0.
        c_e: contact damping [N s/m], >= 0 (acts only while in contact; F_e never < 0).
        t_on: time from which the contact exists [s] (default 0).

    The contact is one-sided: it exists only for x > x_e (a wall on the other side is
    modelled by mirroring the coordinate).
    """

    x_e: float
    k_e: float
    c_e: float = 0.0
    t_on: float = 0.0

    def __post_init__(self) -> None:
        if not (self.k_e >= 0) or not math.isfinite(self.k_e):
            raise ParameterError("k_e", self.k_e, "stiffness k_e >= 0 [N/m]")
        if not (self.c_e >= 0) or not math.isfinite(self.c_e):
            raise ParameterError("c_e", self.c_e, "damping c_e >= 0 [N s/m]")
        if not math.isfinite(self.x_e):
            raise ParameterError("x_e", self.x_e, "a finite contact position [m]")

    def params(self) -> np.ndarray:
        return np.array([1.0, self.x_e, self.k_e, self.c_e, self.t_on])

    def force(self, x: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Vectorized F_e [N] for x [m], v [m/s], t [s] (broadcast together; a scalar for
        scalars): k_e pen + c_e v where pen = x - x_e > 0 and t >= t_on, else 0 (NaN included),
        then max(., 0). Computed in one result array and one mask: a trajectory's columns
        (strided, 628 000 samples a Monte Carlo seed) make no other temporaries of their length."""
        xa, va, ta = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(v, dtype=float),
                                         np.asarray(t, dtype=float))
        f = np.array(xa)  # pen = x - x_e, in place
        f -= self.x_e
        mask = np.empty(f.shape, dtype=bool)
        np.greater(f, 0.0, out=mask)
        np.logical_not(mask, out=mask)  # not pen > 0: 0.0
        np.multiply(f, self.k_e, out=f)
        f += np.multiply(va, self.c_e)
        np.copyto(f, 0.0, where=mask)
        np.greater_equal(ta, self.t_on, out=mask)
        np.logical_not(mask, out=mask)  # not t >= t_on: 0.0
        np.copyto(f, 0.0, where=mask)
        np.maximum(f, 0.0, out=f)
        return f if f.ndim else f[()]


def no_contact_params() -> np.ndarray:
    return np.zeros(CONTACT_PARAMS)
