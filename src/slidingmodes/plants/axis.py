"""A 1-DOF axis m x'' + n(x, x', t) = f (physics notes B.2; the master and slave axes of III-E).

The nonlinearity is a sum of common terms, so that the plant compiles (numba):

    n(x, v, t) = b v + k x + a_s sin(x) + F_c tanh(v / v_s) + sum_i A_i sin(w_i t + phi_i)

(the boundary-layer plant of physics notes B.2 is b = 2, a_s = 10, disturbances 2 sin 3t and
cos(7t + 0.5)). A Python callable ``n(x, v, t)`` may be given instead; the simulation then uses the
reference (Python) integrator.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numba as nb
import numpy as np

from ..core.model import ControlModel
from ..core.types import ChannelSpec, FloatArray
from ..environment.contact import CONTACT_PARAMS, contact_force
from ..errors import ParameterError
from .base import Plant
from .models import ConstantInertiaModel, LinearForce

MAX_DISTURBANCES = 4
#: plant parameter layout after the contact slots: m, b, k, a_s, F_c, v_s, then (A, w, phi) x 4
AXIS_PARAMS = 6 + 3 * MAX_DISTURBANCES


@nb.njit(cache=True)
def axis_nonlinearity(x: float, v: float, t: float, p: np.ndarray, o: int) -> float:
    """n(x, v, t) with parameters at p[o:] (see module docstring)."""
    n = p[o + 1] * v + p[o + 2] * x + p[o + 3] * math.sin(x)
    if p[o + 4] != 0.0:
        n += p[o + 4] * math.tanh(v / p[o + 5])
    for i in range(MAX_DISTURBANCES):
        j = o + 6 + 3 * i
        if p[j] != 0.0:
            n += p[j] * math.sin(p[j + 1] * t + p[j + 2])
    return n


@nb.njit(cache=True)
def axis_rhs(t: float, y: np.ndarray, u: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
    """State y = [x, v]; p = [contact (5 slots), axis params]."""
    x = y[0]
    v = y[1]
    o = CONTACT_PARAMS
    fe = contact_force(x, v, t, p, 0)
    dy[0] = v
    dy[1] = (u[0] - axis_nonlinearity(x, v, t, p, o) - fe) / p[o]


class Axis1D(Plant):
    """m x'' + n(x, x', t) = f - F_e.

    Args:
        mass: m [kg] > 0.
        damping: viscous b [N s/m]. stiffness: k [N/m]. sin_gain: a_s [N] (term a_s sin x).
        coulomb: F_c [N], smoothed by tanh(v / v_s) with v_s = ``coulomb_speed`` [m/s].
        disturbances: up to 4 (A [N], w [rad/s], phi [rad]) terms A sin(w t + phi).
        n: a Python callable n(x, v, t) [N] replacing the terms above (reference integrator).
        x0, v0: initial position [m] and velocity [m/s].
    """

    nq = nv = n_u = 1
    nz = 0

    def __init__(
        self,
        mass: float,
        *,
        damping: float = 0.0,
        stiffness: float = 0.0,
        sin_gain: float = 0.0,
        coulomb: float = 0.0,
        coulomb_speed: float = 1e-4,
        disturbances: Sequence[tuple[float, float, float]] = (),
        n: Callable[[float, float, float], float] | None = None,
        x0: float = 0.0,
        v0: float = 0.0,
    ) -> None:
        if not (mass > 0) or not math.isfinite(mass):
            raise ParameterError("mass", mass, "mass m > 0 [kg]")
        if damping < 0:
            raise ParameterError("damping", damping, "damping b >= 0 [N s/m]")
        if stiffness < 0:
            raise ParameterError("stiffness", stiffness, "stiffness k >= 0 [N/m]")
        if coulomb < 0 or coulomb_speed <= 0:
            raise ParameterError("coulomb", coulomb, "F_c >= 0 [N] with coulomb_speed > 0 [m/s]")
        if len(disturbances) > MAX_DISTURBANCES:
            raise ParameterError(
                "disturbances", len(disturbances), f"at most {MAX_DISTURBANCES} terms"
            )
        self.mass = float(mass)
        self.damping = float(damping)
        self.stiffness = float(stiffness)
        self.sin_gain = float(sin_gain)
        self.coulomb = float(coulomb)
        self.coulomb_speed = float(coulomb_speed)
        self.disturbances = [tuple(map(float, d)) for d in disturbances]
        self.n = n
        self.x0 = float(x0)
        self.v0 = float(v0)

    def kernel_params(self) -> np.ndarray:
        p = np.zeros(AXIS_PARAMS)
        p[:6] = [self.mass, self.damping, self.stiffness, self.sin_gain, self.coulomb,
                 self.coulomb_speed]
        for i, (a, w, ph) in enumerate(self.disturbances):
            p[6 + 3 * i : 9 + 3 * i] = (a, w, ph)
        return p

    @property
    def compiled(self) -> bool:
        return self.n is None

    def nonlinearity(self, x: float, v: float, t: float) -> float:
        """n(x, v, t) [N]."""
        if self.n is not None:
            return float(self.n(x, v, t))
        p = np.concatenate([np.zeros(CONTACT_PARAMS), self.kernel_params()])
        return float(axis_nonlinearity(x, v, t, p, CONTACT_PARAMS))

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return np.array([[self.mass]])

    def bias(self, q: FloatArray, v: FloatArray, z: FloatArray, t: float) -> FloatArray:
        return np.array([self.nonlinearity(float(q[0]), float(v[0]), t)])

    def initial_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        return np.array([self.x0]), np.array([self.v0]), np.zeros(0)

    def nominal_model(self, *, mass_scale: float = 1.0, **errors: Any) -> ControlModel:
        """Model with nominal mass ``mass_scale * m`` and no known forces."""
        if errors:
            raise ParameterError("errors", sorted(errors), "only mass_scale")
        if not (mass_scale > 0):
            raise ParameterError("mass_scale", mass_scale, "mass_scale > 0")
        return ConstantInertiaModel(self.mass * mass_scale, LinearForce())

    def signal_specs(self) -> dict[str, ChannelSpec]:
        return {
            "x": ChannelSpec("m", "axis position x (true)"),
            "v": ChannelSpec("m/s", "axis velocity x' (true)"),
        }
