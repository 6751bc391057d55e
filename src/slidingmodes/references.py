"""Reference signals x_ref(t) with their first two time derivatives.

A reference is a constant description; ``evaluate(t)`` returns ``(r, r_dot, r_ddot)``, each of
shape ``(dim,)``. The manifolds use ``r`` and ``r_dot`` in xi_ref = G x_ref + x_ref' and
``r_ddot`` in its derivative.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .core.types import FloatArray
from .errors import ParameterError


class Reference(ABC):
    """A smooth reference trajectory of dimension ``dim``."""

    dim: int

    @abstractmethod
    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``(r, r_dot, r_ddot)`` at time ``t`` [s], each of shape ``(dim,)``."""

    def __call__(self, t: float) -> FloatArray:
        return self.evaluate(t)[0]

    def sample(self, times: ArrayLike) -> FloatArray:
        """r at many instants, shape (m, dim) (vectorized where the reference allows)."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        return np.array([self.evaluate(float(t))[0] for t in ts]).reshape(ts.size, self.dim)

    def __add__(self, other: Reference) -> Reference:
        return SumReference((self, other))


def _vec(x: ArrayLike, name: str) -> FloatArray:
    a = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, x, "finite numbers")
    return a


@dataclass(frozen=True)
class Constant(Reference):
    """r(t) = value."""

    value: FloatArray

    def __init__(self, value: ArrayLike) -> None:
        object.__setattr__(self, "value", _vec(value, "value"))

    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.value.size

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.zeros_like(self.value)
        return self.value.copy(), z, z.copy()


#: a Sinusoid sampled at this many instants or more keeps its last sampling (parameters, instants,
#: values) and returns a copy of those values when sampled again with equal parameters at equal
#: instants: a Monte Carlo's seeds all sample the same reference at the same instants (628 318 of
#: them, ~7 ms of ``np.cos`` a seed, against ~1.5 ms for the comparison and the copy)
SAMPLE_REUSE_MIN = 10000
_LAST_SINUSOID_SAMPLE: list[tuple[Any, FloatArray, FloatArray] | None] = [None]


@dataclass(frozen=True)
class Sinusoid(Reference):
    """r(t) = offset + amplitude * cos(omega t + phase), componentwise.

    Args:
        offset: value around which the reference oscillates [unit of r], shape (dim,).
        amplitude: amplitude [unit of r], shape (dim,).
        omega: angular frequency [rad/s], shape (dim,) or scalar.
        phase: phase [rad], shape (dim,) or scalar.
    """

    offset: FloatArray
    amplitude: FloatArray
    omega: FloatArray
    phase: FloatArray

    def __init__(
        self, offset: ArrayLike, amplitude: ArrayLike, omega: ArrayLike, phase: ArrayLike = 0.0
    ) -> None:
        off = _vec(offset, "offset")
        amp = _vec(amplitude, "amplitude")
        om = _vec(omega, "omega")
        ph = _vec(phase, "phase")
        n = max(off.size, amp.size, om.size, ph.size)
        object.__setattr__(self, "offset", np.broadcast_to(off, (n,)).copy())
        object.__setattr__(self, "amplitude", np.broadcast_to(amp, (n,)).copy())
        object.__setattr__(self, "omega", np.broadcast_to(om, (n,)).copy())
        object.__setattr__(self, "phase", np.broadcast_to(ph, (n,)).copy())

    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.offset.size

    def sample(self, times: ArrayLike) -> FloatArray:
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        if ts.ndim != 1 or ts.size < SAMPLE_REUSE_MIN:
            return self._sample(ts)
        key = (self.offset.tobytes(), self.amplitude.tobytes(), self.omega.tobytes(),
               self.phase.tobytes())
        last = _LAST_SINUSOID_SAMPLE[0]  # one tuple, replaced whole (threads see one or another)
        if last is not None and last[0] == key and np.array_equal(last[1], ts):
            return np.array(last[2])
        out = self._sample(ts)
        _LAST_SINUSOID_SAMPLE[0] = (key, ts.copy(), out.copy())
        return out

    def _sample(self, ts: FloatArray) -> FloatArray:
        return self.offset + self.amplitude * np.cos(self.omega * ts[:, None] + self.phase)

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self.offset.size == 1:  # scalar fast path, same values
            w1 = float(self.omega[0])
            a1 = float(self.amplitude[0])
            arg1 = w1 * t + float(self.phase[0])
            c1 = math.cos(arg1)
            s1 = math.sin(arg1)
            return (
                np.array([float(self.offset[0]) + a1 * c1]),
                np.array([-a1 * w1 * s1]),
                np.array([-a1 * w1 * w1 * c1]),
            )
        arg = self.omega * t + self.phase
        c = np.cos(arg)
        s = np.sin(arg)
        a = self.amplitude
        w = self.omega
        return self.offset + a * c, -a * w * s, -a * w * w * c


@dataclass(frozen=True)
class SumReference(Reference):
    """The sum of references of the same dimension."""

    parts: tuple[Reference, ...]

    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.parts[0].dim

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        r, rd, rdd = self.parts[0].evaluate(t)
        r, rd, rdd = r.copy(), rd.copy(), rdd.copy()
        for p in self.parts[1:]:
            a, b, c = p.evaluate(t)
            r += a
            rd += b
            rdd += c
        return r, rd, rdd


@dataclass(frozen=True)
class Circle(Reference):
    """A circle in a plane: r(t) = center + radius (cos(omega t + phase) u + sin(omega t + phase) w).

    ``u`` and ``w`` are orthonormal directions spanning the plane (default x and y of a 2-D or
    3-D space).

    Args:
        center: centre of the circle [m], shape (dim,), dim 2 or 3.
        radius: radius [m].
        omega: angular rate [rad/s].
    """

    center: FloatArray
    radius: float
    omega: float
    phase: float
    u: FloatArray
    w: FloatArray

    def __init__(
        self,
        center: ArrayLike,
        radius: float,
        omega: float,
        *,
        phase: float = 0.0,
        u: ArrayLike | None = None,
        w: ArrayLike | None = None,
    ) -> None:
        c = _vec(center, "center")
        if radius < 0:
            raise ParameterError("radius", radius, "radius >= 0 [m]")
        uu = np.zeros_like(c) if u is None else _vec(u, "u")
        ww = np.zeros_like(c) if w is None else _vec(w, "w")
        if u is None:
            uu[0] = 1.0
        if w is None:
            ww[1] = 1.0
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", float(radius))
        object.__setattr__(self, "omega", float(omega))
        object.__setattr__(self, "phase", float(phase))
        object.__setattr__(self, "u", uu / np.linalg.norm(uu))
        object.__setattr__(self, "w", ww / np.linalg.norm(ww))

    @property
    def dim(self) -> int:  # type: ignore[override]
        return self.center.size

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = self.omega * t + self.phase
        c, s = math.cos(a), math.sin(a)
        r, w = self.radius, self.omega
        p = self.center + r * (c * self.u + s * self.w)
        v = r * w * (-s * self.u + c * self.w)
        acc = -r * w * w * (c * self.u + s * self.w)
        return p, v, acc


class Waypoints(Reference):
    """Smooth interpolation through waypoints (C2 cubic spline, zero end velocities).

    Before the first time the reference holds the first point; after the last it holds the last.

    Args:
        times: strictly increasing times [s], shape (m,), m >= 2.
        points: waypoints, shape (m, dim) [unit of r].
    """

    def __init__(self, times: Sequence[float], points: ArrayLike) -> None:
        from scipy.interpolate import CubicSpline

        tt = np.asarray(times, dtype=float)
        pp = np.asarray(points, dtype=float)
        if pp.ndim == 1:
            pp = pp[:, None]
        if tt.ndim != 1 or tt.size < 2 or np.any(np.diff(tt) <= 0):
            raise ParameterError("times", list(times), "at least 2 strictly increasing times [s]")
        if pp.shape[0] != tt.size:
            raise ParameterError(
                "points", pp.shape, f"one waypoint per time: shape ({tt.size}, dim)"
            )
        self.times = tt
        self.points = pp
        self.dim = pp.shape[1]
        self._spline = CubicSpline(tt, pp, axis=0, bc_type="clamped")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)

    @property
    def coefficients(self) -> FloatArray:
        """The clamped cubic spline's polynomial coefficients, shape (4, m - 1, dim): on
        [times[i], times[i+1]], p(t) = sum_k c[k, i] (t - times[i])^(3 - k) (a read-only copy)."""
        c = np.array(self._spline.c, dtype=float)
        c.flags.writeable = False
        return c

    @property
    def breakpoints(self) -> FloatArray:
        """The spline's breakpoints (the waypoint times), a read-only copy."""
        x = np.array(self._spline.x, dtype=float)
        x.flags.writeable = False
        return x

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        if t <= self.times[0]:
            z = np.zeros(self.dim)
            return self.points[0].copy(), z, z.copy()
        if t >= self.times[-1]:
            z = np.zeros(self.dim)
            return self.points[-1].copy(), z, z.copy()
        return (
            np.asarray(self._spline(t), dtype=float),
            np.asarray(self._d1(t), dtype=float),
            np.asarray(self._d2(t), dtype=float),
        )


class Ramp(Reference):
    """A smooth (quintic) transition from ``start`` to ``end`` over ``[t0, t0 + duration]``."""

    def __init__(self, start: ArrayLike, end: ArrayLike, t0: float, duration: float) -> None:
        if duration <= 0:
            raise ParameterError("duration", duration, "duration > 0 [s]")
        self.start = _vec(start, "start")
        self.end = _vec(end, "end")
        self.t0 = float(t0)
        self.duration = float(duration)
        self.dim = self.start.size

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = min(max((t - self.t0) / self.duration, 0.0), 1.0)
        d = self.end - self.start
        if s <= 0.0 or s >= 1.0:
            z = np.zeros(self.dim)
            return (self.start if s <= 0 else self.end).copy(), z, z.copy()
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.duration
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / self.duration**2
        return self.start + p * d, dp * d, ddp * d
