"""The human operator of a bilateral system: an impedance holding the handle (Sec. III-E).

The operator is modelled as a spring-damper (the paper's Z_m = C_m + Q_m s, physics notes D.2,
used as the *operator's* impedance) between the handle and the point the operator intends to be
at, x_h(t), which the controller never sees:

    F_h = C_h (x_h(t) - x) + B_h (x_h'(t) - x')          (force of the operator on the handle)

x is the handle position [m] (the master position in 1-DOF, the five-bar tip in 2-D), positive
toward the environment. The intended path is a :class:`HarmonicPath`, per axis

    x_h,i(t) = c_i + a_i sin(omega t) + b_i cos(omega t)

which covers the paper's runs: the 1-DOF stroke 4 mm (1 - cos(2 pi t / 20)) (c = 4 mm,
b = -4 mm) and the 4 mm circle P_0 + 4 mm (sin wt, 1 - cos wt). The impedance is isotropic (the
same C_h, B_h on every axis). A compiled twin (:func:`operator_force`) serves the worlds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError

#: parameter slots of one operator axis in a compiled kernel: [C_h, B_h, omega, c, a, b]
OPERATOR_PARAMS = 6


@nb.njit(cache=True)
def operator_force(t: float, x: float, v: float, p: np.ndarray, o: int) -> float:
    """F_h [N] on one axis for handle position x [m] and velocity v [m/s]; parameters at p[o:]."""
    w = p[o + 2]
    s = math.sin(w * t)
    c = math.cos(w * t)
    xh = p[o + 3] + p[o + 4] * s + p[o + 5] * c
    vh = w * (p[o + 4] * c - p[o + 5] * s)
    return p[o] * (xh - x) + p[o + 1] * (vh - v)


def _vec(x: ArrayLike, name: str) -> FloatArray:
    a = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ParameterError(name, x, "finite numbers [m]")
    return a


@dataclass(frozen=True)
class HarmonicPath:
    """The operator's intended path x_h(t) = c + a sin(omega t) + b cos(omega t), per axis.

    Args:
        center: c [m], shape (k,).
        sin_amplitude: a [m], shape (k,) or scalar.
        cos_amplitude: b [m], shape (k,) or scalar.
        omega: angular rate [rad/s], >= 0.
    """

    center: FloatArray
    sin_amplitude: FloatArray
    cos_amplitude: FloatArray
    omega: float

    def __init__(
        self, center: ArrayLike, sin_amplitude: ArrayLike, cos_amplitude: ArrayLike, omega: float
    ) -> None:
        c = _vec(center, "center")
        a = _vec(sin_amplitude, "sin_amplitude")
        b = _vec(cos_amplitude, "cos_amplitude")
        k = max(c.size, a.size, b.size)
        for name, arr in (("center", c), ("sin_amplitude", a), ("cos_amplitude", b)):
            if arr.size not in (1, k):
                raise ParameterError(name, arr.tolist(), f"a scalar or {k} values (one per axis)")
        if not (omega >= 0) or not math.isfinite(omega):
            raise ParameterError("omega", omega, "omega >= 0 [rad/s]")
        object.__setattr__(self, "center", np.broadcast_to(c, (k,)).copy())
        object.__setattr__(self, "sin_amplitude", np.broadcast_to(a, (k,)).copy())
        object.__setattr__(self, "cos_amplitude", np.broadcast_to(b, (k,)).copy())
        object.__setattr__(self, "omega", float(omega))

    @classmethod
    def stroke(cls, amplitude: float, period: float, start: float = 0.0) -> HarmonicPath:
        """1-DOF back-and-forth stroke x_h = start + amplitude (1 - cos(2 pi t / period)).

        Args:
            amplitude: half the stroke [m] (peak excursion 2 amplitude). period: [s] > 0.
        """
        if not (period > 0):
            raise ParameterError("period", period, "period > 0 [s]")
        return cls([start + amplitude], [0.0], [-amplitude], 2.0 * math.pi / period)

    @classmethod
    def circle(cls, start: ArrayLike, radius: float, period: float) -> HarmonicPath:
        """2-D circle from ``start`` [m] (shape (2,)): x_h = start + r (sin wt, 1 - cos wt)."""
        p0 = _vec(start, "start")
        if p0.size != 2:
            raise ParameterError("start", p0.tolist(), "a 2-D point [m]")
        if not (period > 0):
            raise ParameterError("period", period, "period > 0 [s]")
        if not (radius >= 0):
            raise ParameterError("radius", radius, "radius >= 0 [m]")
        return cls(p0 + np.array([0.0, radius]), [radius, 0.0], [0.0, -radius], 2.0 * math.pi / period)

    @property
    def dim(self) -> int:
        return self.center.size

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """x_h [m] and x_h' [m/s] at times t [s]: shapes (m, k) for t of shape (m,)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        s = np.sin(self.omega * tt)
        c = np.cos(self.omega * tt)
        a, b = self.sin_amplitude, self.cos_amplitude
        return self.center + a * s + b * c, self.omega * (a * c - b * s)


@dataclass(frozen=True)
class Operator:
    """An operator holding the handle with impedance C_h + B_h s along ``path`` (module docstring).

    Args:
        stiffness: C_h [N/m] > 0 (paper: C_m = 5000).
        damping: B_h [N s/m] > 0 (paper: Q_m = 25).
        path: the intended path x_h(t), unknown to the controller.
    """

    stiffness: float
    damping: float
    path: HarmonicPath

    def __post_init__(self) -> None:
        if not (self.stiffness > 0) or not math.isfinite(self.stiffness):
            raise ParameterError("C_h", self.stiffness, "operator stiffness C_h > 0 [N/m]")
        if not (self.damping > 0) or not math.isfinite(self.damping):
            raise ParameterError("B_h", self.damping, "operator damping B_h > 0 [N s/m]")

    @property
    def dim(self) -> int:
        return self.path.dim

    def force(self, t: ArrayLike, x: ArrayLike, v: ArrayLike) -> FloatArray:
        """F_h [N], shape (m, k), for times t (m,), handle positions x and velocities v (m, k)."""
        xh, vh = self.path.evaluate(t)
        xa = np.asarray(x, dtype=float).reshape(xh.shape)
        va = np.asarray(v, dtype=float).reshape(vh.shape)
        return self.stiffness * (xh - xa) + self.damping * (vh - va)

    def kernel_params(self, axis: int = 0) -> FloatArray:
        """The compiled kernel's slots for one axis (see :data:`OPERATOR_PARAMS`)."""
        pa = self.path
        return np.array([self.stiffness, self.damping, pa.omega, pa.center[axis],
                         pa.sin_amplitude[axis], pa.cos_amplitude[axis]])
