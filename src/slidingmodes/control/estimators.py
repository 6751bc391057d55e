"""The unknown part of the dynamics: how the controller obtains d in sigma' = J P tau + d.

For a level with stacked sigma, Jacobian J and known drift, the model gives
``d_model = -J P n + J a0 + drift`` (n: known forces, a0: known constraint acceleration). What is
not in the model (friction, hysteresis, contact forces, mass error) is handled by an estimator:

* :class:`ExactModel` -- d = d_model: the model is taken as complete (analytic tests, or a plant
  whose model is exact).
* :class:`NoEstimate` -- d = 0: the reaching law alone (the pure relay of physics notes B.2).
* :class:`EquivalentControlEstimate` -- the low-pass equivalent-control estimate of physics notes
  A.6, ``f_eq_hat = g/(s+g) [f - Lambda s sigma]``, written in acceleration units per level:
  ``d_hat = d_ff + g/(s+g) [sigma' - J P tau - d_ff]``. With ``g = inf`` in discrete time this is
  the previous-sample estimate of eq. (8) (physics notes A.8):
  ``d_hat(k) = d_ff(k) + (sigma_k - sigma_{k-1})/T - J P tau_{k-1} - d_ff(k-1)``, which for a 1-DOF
  plant is exactly the mean equivalent control over the last period. ``d_ff`` is the feedforward
  part: ``-J P n`` (the nominal forces) and, with ``include_drift=True``, also the known drift
  (then the estimator only filters the unknown disturbance: the task-level disturbance observer).
* :class:`DisturbanceObserver` -- the joint-level disturbance observer of eq. (7) / physics notes
  A.7: ``tau_dis_hat = g/(s+g) [tau - M_n s v]`` estimates ``n + tau_r + (M - M_n) q''`` and each
  level uses ``d_hat = -J P tau_dis_hat + J a0 + drift``.

The applied (saturated) torque is what enters every estimate (anti-windup, physics notes A.5).

Estimators are constant descriptions; their per-run numbers live in a state dict created by
``new_state``. Discrete updates are returned, not applied, so that the controller can commit them
only when the whole step is finite (a fault never corrupts the estimate).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.model import ModelState
from ..core.types import FloatArray
from ..errors import ParameterError


@dataclass
class LevelTerms:
    """Per-level quantities an estimator needs at one sample.

    ``sigma`` (k,), ``sigma_prev`` (k,) (sigma_{k-1} under the current definition, or None on the
    first sample), ``JP`` = J P (k, nv), ``drift`` (k,), ``Ja0`` = J a0 (k,), ``JPn`` = J P n (k,).
    """

    sigma: FloatArray
    sigma_prev: FloatArray | None
    JP: FloatArray
    drift: FloatArray
    Ja0: FloatArray
    JPn: FloatArray


class Estimator(ABC):
    """Strategy for the disturbance d of each level (see module docstring)."""

    def check(self, period: float | None) -> None:  # noqa: B027 - optional hook
        """Validate the estimator for a control period (None: continuous time)."""

    def new_state(self) -> dict[Any, Any]:
        return {}

    # ---- discrete time -------------------------------------------------------------------
    def joint_update(
        self, state: dict[Any, Any], ms: ModelState, tau_prev: FloatArray, dt: float, first: bool
    ) -> dict[Any, Any]:
        """Joint-level work at the start of a step; returns state updates (not yet applied)."""
        return {}

    @abstractmethod
    def level_disturbance(
        self,
        i: int,
        lt: LevelTerms,
        state: dict[Any, Any],
        joint: dict[Any, Any],
        tau_prev: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, dict[Any, Any]]:
        """Return ``(d_hat, updates)`` for level ``i``."""

    # ---- continuous time -----------------------------------------------------------------
    def continuous_init(
        self, level_terms: list[LevelTerms], ms: ModelState, tau0: FloatArray, level_dims: list[int]
    ) -> FloatArray:
        return np.zeros(0)

    def continuous_disturbances(
        self, level_terms: list[LevelTerms], ms: ModelState, z: FloatArray, level_dims: list[int]
    ) -> list[FloatArray]:
        raise NotImplementedError(f"{type(self).__name__} has no continuous-time form")

    def continuous_derivative(
        self,
        level_terms: list[LevelTerms],
        ms: ModelState,
        z: FloatArray,
        tau: FloatArray,
        level_dims: list[int],
    ) -> FloatArray:
        return np.zeros(0)


def _filter_coefficient(g: float, dt: float) -> float:
    """a = 1 - exp(-g T) of the discrete first-order filter (1 for g = inf)."""
    return 1.0 if math.isinf(g) else 1.0 - math.exp(-g * dt)


def _check_gain(g: float, period: float | None, name: str = "g") -> None:
    if not (g > 0) or math.isnan(g):
        raise ParameterError(name, g, "g > 0 [rad/s] (inf: previous-sample estimate)")
    if math.isinf(g) and period is None:
        raise ParameterError(name, g, "a finite g > 0 [rad/s] in continuous time")


@dataclass(frozen=True)
class ExactModel(Estimator):
    """d = -J P n + J a0 + drift from the model alone (the model is taken as exact)."""

    def level_disturbance(
        self,
        i: int,
        lt: LevelTerms,
        state: dict[Any, Any],
        joint: dict[Any, Any],
        tau_prev: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, dict[Any, Any]]:
        return -lt.JPn + lt.Ja0 + lt.drift, {}

    def continuous_disturbances(
        self, level_terms: list[LevelTerms], ms: ModelState, z: FloatArray, level_dims: list[int]
    ) -> list[FloatArray]:
        return [-lt.JPn + lt.Ja0 + lt.drift for lt in level_terms]


@dataclass(frozen=True)
class NoEstimate(Estimator):
    """d_hat = 0: the reaching law alone (with a relay law, the pure relay tau = -M K sign sigma)."""

    def level_disturbance(
        self,
        i: int,
        lt: LevelTerms,
        state: dict[Any, Any],
        joint: dict[Any, Any],
        tau_prev: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, dict[Any, Any]]:
        return np.zeros_like(lt.sigma), {}

    def continuous_disturbances(
        self, level_terms: list[LevelTerms], ms: ModelState, z: FloatArray, level_dims: list[int]
    ) -> list[FloatArray]:
        return [np.zeros_like(lt.sigma) for lt in level_terms]


@dataclass(frozen=True)
class EquivalentControlEstimate(Estimator):
    """Low-pass equivalent-control estimate per level (physics notes A.6, A.8).

    Args:
        g: filter bandwidth [rad/s]; ``math.inf`` (default) gives the previous-sample estimate of
            eq. (8) (discrete time only).
        feedforward: use the model's known forces n as feedforward (physics notes C.2: the
            nominal stiffness k_n x); the filter then only sees what the model lacks.
        include_drift: also feed the known drift and J a0 forward (task-level disturbance
            observer): the reference-driven part of d is then not delayed by the filter.
    """

    g: float = math.inf
    feedforward: bool = True
    include_drift: bool = False

    def check(self, period: float | None) -> None:
        _check_gain(self.g, period)

    def _ff(self, lt: LevelTerms) -> FloatArray:
        d = -lt.JPn if self.feedforward else np.zeros_like(lt.sigma)
        if self.include_drift:
            d = d + lt.Ja0 + lt.drift
        return d

    def level_disturbance(
        self,
        i: int,
        lt: LevelTerms,
        state: dict[Any, Any],
        joint: dict[Any, Any],
        tau_prev: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, dict[Any, Any]]:
        ff = self._ff(lt)
        ff_prev = state.get(("ff", i), ff)
        dsig = 0.0 if lt.sigma_prev is None else (lt.sigma - lt.sigma_prev) / dt
        raw = dsig - lt.JP @ tau_prev - ff_prev
        du_prev = state.get(("du", i))
        if du_prev is None or math.isinf(self.g):
            du = raw
        else:
            du = du_prev + _filter_coefficient(self.g, dt) * (raw - du_prev)
        return ff + du, {("ff", i): ff, ("du", i): du}

    # continuous: d_u = g (sigma - z1) - z2,  z1' = g (sigma - z1),  z2' = g (J P tau + ff - z2)
    def _split(self, z: FloatArray, level_dims: list[int]) -> list[tuple[FloatArray, FloatArray]]:
        out = []
        o = 0
        for k in level_dims:
            out.append((z[o : o + k], z[o + k : o + 2 * k]))
            o += 2 * k
        return out

    def continuous_init(
        self, level_terms: list[LevelTerms], ms: ModelState, tau0: FloatArray, level_dims: list[int]
    ) -> FloatArray:
        parts = []
        for lt in level_terms:
            parts += [lt.sigma, lt.JP @ tau0 + self._ff(lt)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def continuous_disturbances(
        self, level_terms: list[LevelTerms], ms: ModelState, z: FloatArray, level_dims: list[int]
    ) -> list[FloatArray]:
        out = []
        for lt, (z1, z2) in zip(level_terms, self._split(z, level_dims)):
            out.append(self._ff(lt) + self.g * (lt.sigma - z1) - z2)
        return out

    def continuous_derivative(
        self,
        level_terms: list[LevelTerms],
        ms: ModelState,
        z: FloatArray,
        tau: FloatArray,
        level_dims: list[int],
    ) -> FloatArray:
        parts = []
        for lt, (z1, z2) in zip(level_terms, self._split(z, level_dims)):
            parts += [self.g * (lt.sigma - z1), self.g * (lt.JP @ tau + self._ff(lt) - z2)]
        return np.concatenate(parts) if parts else np.zeros(0)


def TaskDisturbanceObserver(g: float, *, feedforward: bool = True) -> EquivalentControlEstimate:
    """The task-level disturbance observer: the equivalent-control estimate with the known drift
    fed forward, so only the unknown disturbance is filtered."""
    return EquivalentControlEstimate(g=g, feedforward=feedforward, include_drift=True)


@dataclass(frozen=True)
class DisturbanceObserver(Estimator):
    """Joint-level disturbance observer, eq. (7) corrected (physics notes A.7).

    tau_dis_hat = g/(s+g) [tau - M_n s v] estimates n + tau_r + (M - M_n) q''. Discrete form with
    a = 1 - exp(-g T): tau_dis(k) = tau_dis(k-1) + a [tau_{k-1} - M_n (v_k - v_{k-1})/T - tau_dis(k-1)].
    Continuous form without differentiation: tau_dis_hat = z - g M_n v, z' = g (tau + g M_n v - z).

    Args:
        g: observer bandwidth [rad/s] (``inf``: previous-sample, discrete only).
        feedforward: estimate only what the model's known forces n leave over.
    """

    g: float
    feedforward: bool = True

    def check(self, period: float | None) -> None:
        _check_gain(self.g, period)

    def joint_update(
        self, state: dict[Any, Any], ms: ModelState, tau_prev: FloatArray, dt: float, first: bool
    ) -> dict[str, Any]:
        n_ff = ms.n if self.feedforward else np.zeros_like(ms.n)
        v_prev = state.get("v_prev")
        n_prev = state.get("n_prev", n_ff)
        acc = np.zeros_like(ms.v) if (first or v_prev is None) else (ms.v - v_prev) / dt
        raw = tau_prev - n_prev - ms.M @ acc
        z = state.get("z")
        z = raw if (z is None or math.isinf(self.g)) else z + _filter_coefficient(
            self.g, dt
        ) * (raw - z)
        return {"z": z, "v_prev": ms.v.copy(), "n_prev": n_ff, "tau_dis": n_ff + z}

    def level_disturbance(
        self,
        i: int,
        lt: LevelTerms,
        state: dict[Any, Any],
        joint: dict[Any, Any],
        tau_prev: FloatArray,
        dt: float,
    ) -> tuple[FloatArray, dict[Any, Any]]:
        return -lt.JP @ joint["tau_dis"] + lt.Ja0 + lt.drift, {}

    def continuous_init(
        self, level_terms: list[LevelTerms], ms: ModelState, tau0: FloatArray, level_dims: list[int]
    ) -> FloatArray:
        n_ff = ms.n if self.feedforward else np.zeros_like(ms.n)
        return np.asarray(tau0 - n_ff + self.g * (ms.M @ ms.v), dtype=float)

    def _tau_dis(self, ms: ModelState, z: FloatArray) -> FloatArray:
        n_ff = ms.n if self.feedforward else np.zeros_like(ms.n)
        return np.asarray(n_ff + z - self.g * (ms.M @ ms.v), dtype=float)

    def continuous_disturbances(
        self, level_terms: list[LevelTerms], ms: ModelState, z: FloatArray, level_dims: list[int]
    ) -> list[FloatArray]:
        td = self._tau_dis(ms, z)
        return [-lt.JP @ td + lt.Ja0 + lt.drift for lt in level_terms]

    def continuous_derivative(
        self,
        level_terms: list[LevelTerms],
        ms: ModelState,
        z: FloatArray,
        tau: FloatArray,
        level_dims: list[int],
    ) -> FloatArray:
        n_ff = ms.n if self.feedforward else np.zeros_like(ms.n)
        return np.asarray(self.g * (tau - n_ff + self.g * (ms.M @ ms.v) - z), dtype=float)

    def estimate(self, ms: ModelState, z: FloatArray) -> FloatArray:
        """tau_dis_hat for continuous state ``z`` (for inspection and tests)."""
        return self._tau_dis(ms, z)
