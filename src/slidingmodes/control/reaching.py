"""Reaching laws Psi(sigma): the closed loop enforces sigma' = -Psi(sigma) (paper eq. (5)).

Every law satisfies sigma^T Psi(sigma) > 0 for sigma != 0 (so v = sigma^T sigma / 2 decreases).
Note the sign: the paper writes Psi = -D sigma in Sec. II-B/II-D, which with sigma' = -Psi is
unstable; the consistent form is Psi = +D sigma (physics notes A.4).

A law is a constant description. Laws whose gain depends on the control period (``SampledLinear``,
D = c / T) are turned into a concrete law by :meth:`ReachingLaw.bind`, which the controller calls
with its period; ``bind`` also validates the discrete-time stability range D*T < 2. A law with
an internal state (``SuperTwisting``: its integral w) keeps it in the controller's per-run
workspace: :meth:`ReachingLaw.new_state` starts it, :meth:`ReachingLaw.psi` evaluates Psi with
it and :meth:`ReachingLaw.advance` gives the state after a committed step (stateless laws: None,
``psi = __call__``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..errors import ParameterError


def _gain(value: ArrayLike, name: str, unit: str) -> FloatArray:
    g = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if g.size == 0 or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ParameterError(name, value, f"finite gains > 0 [{unit}]")
    return g


class ReachingLaw(ABC):
    """Psi(sigma), a map R^k -> R^k with sigma^T Psi(sigma) > 0 for sigma != 0."""

    @abstractmethod
    def __call__(self, sigma: FloatArray) -> FloatArray:
        """Return Psi(sigma), shape (k,), in units of sigma per second."""

    def bind(self, period: float | None) -> ReachingLaw:
        """Return the concrete law used with control period ``period`` [s] (None: continuous).

        Raises :class:`ParameterError` if the law is unstable at that period.
        """
        return self

    def linear_gain(self) -> FloatArray | None:
        """The diagonal D if the law is linear, Psi = D sigma; else None."""
        return None

    def new_state(self) -> Any:
        """The law's per-run state at the start of a run (None: a stateless law)."""
        return None

    def psi(self, sigma: FloatArray, state: Any) -> FloatArray:
        """Psi(sigma) with the law's state of this step."""
        return self(sigma)

    def advance(self, sigma: FloatArray, state: Any, period: float) -> Any:
        """The state after a committed step at sigma (control period ``period`` [s])."""
        return state


@dataclass(frozen=True)
class Linear(ReachingLaw):
    """Psi = D sigma with D = diag(D_i) > 0 [1/s]; sigma(t) = exp(-D t) sigma_0 (physics notes A.3).

    In discrete time (eq. (8)) the loop sigma_{k+1} = (1 - D T) sigma_k is stable for
    0 < D T < 2; :meth:`bind` enforces it.
    """

    D: FloatArray

    def __init__(self, D: ArrayLike) -> None:
        object.__setattr__(self, "D", _gain(D, "D", "1/s"))

    def __call__(self, sigma: FloatArray) -> FloatArray:
        return self.D * sigma

    def bind(self, period: float | None) -> ReachingLaw:
        if period is not None:
            dt = float(np.max(self.D)) * period
            if dt >= 2.0:
                raise ParameterError(
                    "D",
                    float(self.D[0]) if self.D.size == 1 else self.D.tolist(),
                    f"D*T < 2 for the discrete-time law (T = {period:g} s: D < {2 / period:g} 1/s)",
                    hint="lower D or use SampledLinear(c) with 0 < c < 2",
                )
        return self

    def linear_gain(self) -> FloatArray | None:
        return self.D


@dataclass(frozen=True)
class SampledLinear(ReachingLaw):
    """Linear law with the gain scaled to the sampling rate: D = c / T (deadbeat for c = 1).

    With the previous-sample equivalent control (eq. (8)) this gives the O(T^2) boundary layer of
    physics notes B.1. Allowed: 0 < c < 2. Continuous-time use is meaningless (no period) and is
    refused.
    """

    c: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.c < 2.0) or not math.isfinite(self.c):
            raise ParameterError("c", self.c, "0 < c < 2 (D*T = c; c = 1 is deadbeat)")

    def __call__(self, sigma: FloatArray) -> FloatArray:
        raise TypeError("SampledLinear must be bound to a control period first (call .bind(T))")

    def bind(self, period: float | None) -> ReachingLaw:
        if period is None or period <= 0:
            raise ParameterError(
                "period", period, "a control period T > 0 [s]: D = c/T needs a sampled controller"
            )
        return Linear(np.array([self.c / period]))


@dataclass(frozen=True)
class FiniteTime(ReachingLaw):
    """Finite-time law, vector form: Psi = rho v^delta sigma / (sigma^T sigma) = (rho/2) v^(delta-1) sigma.

    v = sigma^T sigma / 2, so v' = -rho v^delta and the manifold is reached at
    t_reach = v_0^(1-delta) / (rho (1 - delta)) (physics notes A.3). Allowed 1/2 <= delta < 1;
    delta = 1/2 is the unit-vector relay (rho / sqrt 2) sigma / ||sigma||. Psi(0) = 0.

    Args:
        rho: gain [(unit of sigma)^(2 - 2 delta) / s].
        delta: exponent, 1/2 <= delta < 1.
    """

    rho: float
    delta: float = 0.5

    def __post_init__(self) -> None:
        if not (self.rho > 0) or not math.isfinite(self.rho):
            raise ParameterError("rho", self.rho, "rho > 0")
        if not (0.5 <= self.delta < 1.0):
            raise ParameterError(
                "delta", self.delta, "1/2 <= delta < 1 (delta = 1 is the linear law D = rho/2)"
            )

    def __call__(self, sigma: FloatArray) -> FloatArray:
        ss = float(sigma @ sigma)
        if ss == 0.0:
            return np.zeros_like(sigma)
        v = 0.5 * ss
        return (self.rho * v**self.delta / ss) * sigma

    def reaching_time(self, sigma0: ArrayLike) -> float:
        """The analytic reaching time from sigma0 [s]."""
        s0 = np.asarray(sigma0, dtype=float)
        v0 = 0.5 * float(s0 @ s0)
        return v0 ** (1.0 - self.delta) / (self.rho * (1.0 - self.delta))


@dataclass(frozen=True)
class Relay(ReachingLaw):
    """Per-component relay Psi = K sign(sigma), K = diag > 0 [unit of sigma / s].

    Reaches in t_i = |sigma_i(0)| / K_i and chatters; in discrete time the layer is O(T).
    """

    K: FloatArray

    def __init__(self, K: ArrayLike) -> None:
        object.__setattr__(self, "K", _gain(K, "K", "unit of sigma / s"))

    def __call__(self, sigma: FloatArray) -> FloatArray:
        return self.K * np.sign(sigma)


@dataclass(frozen=True)
class BoundaryLayerRelay(ReachingLaw):
    """Relay smoothed inside a boundary layer: Psi = K sat(sigma / phi), componentwise.

    Args:
        K: relay gain [unit of sigma / s], > 0.
        phi: layer half-width [unit of sigma], > 0. Inside the layer the law is linear with
            D = K / phi.
    """

    K: FloatArray
    phi: FloatArray

    def __init__(self, K: ArrayLike, phi: ArrayLike) -> None:
        object.__setattr__(self, "K", _gain(K, "K", "unit of sigma / s"))
        object.__setattr__(self, "phi", _gain(phi, "phi", "unit of sigma"))

    def __call__(self, sigma: FloatArray) -> FloatArray:
        return self.K * np.clip(sigma / self.phi, -1.0, 1.0)


@dataclass(frozen=True)
class SuperTwisting(ReachingLaw):
    """Super-twisting law, per component: Psi = k1 |sigma|^(1/2) sign(sigma) + w, w' = k2 sign(sigma).

    With sigma' = -Psi + delta(t), |delta'| <= L < k2 and k1 large enough (e.g. Levant's
    k1 = 1.5 sqrt(L), k2 = 1.1 L), sigma and sigma' reach zero in finite time (a second-order
    sliding mode: no chattering in sigma', continuous Psi). Discrete time (the only form the
    controller runs): w_{k+1} = w_k + T k2 sign(sigma_k), w_0 = 0, so the sampled accuracy is
    sigma = O(T^2), sigma' = O(T). Psi(0) = w.

    Args:
        k1: gain of the square-root term [(unit of sigma)^(1/2) / s], > 0.
        k2: gain of the integral term [unit of sigma / s^2], > 0.
    """

    k1: FloatArray
    k2: FloatArray

    def __init__(self, k1: ArrayLike, k2: ArrayLike) -> None:
        object.__setattr__(self, "k1", _gain(k1, "k1", "(unit of sigma)^(1/2) / s"))
        object.__setattr__(self, "k2", _gain(k2, "k2", "unit of sigma / s^2"))

    def __call__(self, sigma: FloatArray) -> FloatArray:
        """Psi with the integral state w = 0 (the first sample of a run)."""
        return self.psi(sigma, None)

    def bind(self, period: float | None) -> ReachingLaw:
        if period is None:
            raise ParameterError(
                "period", period, "a control period T > 0 [s]: the super-twisting integral w is "
                "advanced with T (continuous-time controllers are not supported)"
            )
        return self

    def psi(self, sigma: FloatArray, state: Any) -> FloatArray:
        w = 0.0 if state is None else state
        return np.asarray(self.k1 * np.sqrt(np.abs(sigma)) * np.sign(sigma) + w, dtype=float)

    def advance(self, sigma: FloatArray, state: Any, period: float) -> Any:
        w = 0.0 if state is None else state
        return w + period * self.k2 * np.sign(sigma)


def make_law(kind: str, **kw: float) -> ReachingLaw:
    """Build a reaching law by name: ``linear`` (D), ``sampled`` (c), ``finite_time`` (rho, delta),
    ``relay`` (K), ``boundary_layer`` (K, phi), ``super_twisting`` (k1, k2)."""
    from ..errors import UnknownNameError

    table: dict[str, type[ReachingLaw]] = {
        "linear": Linear,
        "sampled": SampledLinear,
        "finite_time": FiniteTime,
        "relay": Relay,
        "boundary_layer": BoundaryLayerRelay,
        "super_twisting": SuperTwisting,
    }
    if kind not in table:
        raise UnknownNameError("reaching law", kind, table)
    return table[kind](**kw)
