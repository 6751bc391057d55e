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
#: :meth:`UnilateralSpring.force` of columns this long or longer computes in place
FORCE_IN_PLACE_MIN = 1024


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
        """Vectorized F_e [N] for arrays of x [m], v [m/s], t [s]."""
        xa, va, ta = np.asarray(x), np.asarray(v), np.asarray(t)
        if (xa.ndim == 1 and xa.shape == va.shape == ta.shape and xa.size >= FORCE_IN_PLACE_MIN
                and xa.dtype == va.dtype == ta.dtype == np.float64):
            return self._force_in_place(xa, va, ta)
        pen = np.asarray(x) - self.x_e
        f = np.where(pen > 0, self.k_e * pen + self.c_e * np.asarray(v), 0.0)
        f = np.where(np.asarray(t) >= self.t_on, f, 0.0)
        return np.maximum(f, 0.0)

    def _force_in_place(self, x: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        """:meth:`force` of equal-length 1-D float64 arrays (a trajectory's columns): the same
        operations on each sample (k_e pen + c_e v, the two masks to 0.0, the max with 0.0) in
        one result array and one mask, without the temporaries of the broadcasting form."""
        f = x - self.x_e  # pen
        mask = np.greater(f, 0.0)
        np.logical_not(mask, out=mask)  # not pen > 0 (NaN included): 0.0
        np.multiply(f, self.k_e, out=f)
        f += np.multiply(v, self.c_e)
        np.copyto(f, 0.0, where=mask)
        np.greater_equal(t, self.t_on, out=mask)
        np.logical_not(mask, out=mask)  # not t >= t_on: 0.0
        np.copyto(f, 0.0, where=mask)
        return np.maximum(f, 0.0, out=f)


def no_contact_params() -> np.ndarray:
    return np.zeros(CONTACT_PARAMS)
