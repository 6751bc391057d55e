"""Interaction at task level: motion modified by contact forces (Sec. II-C, eq. (12)).

A task x(q) (k,) tracks x_ref with sigma = xi - xi_ref_F, xi = G x + x', where the paper's
modified reference xi_ref_F = xi_ref - Gamma g - theta takes one of three forms:

1. compliant motion (:class:`CompliantMotion`):  sigma = G e + e' + Gamma g;
   on sigma = 0 the task yields to the force: G e + e' = -Gamma g (quasi-static e = -Gamma g / G);
2. force tracking (:class:`ForceTracking`): on the force axes, theta from a force manifold
   sigma_F = g - f_ref with its own gain, theta = theta_eq - eta_F D_F sigma_F,
   theta_eq = G e - x_ref' (the value that makes sigma_F' = 0 on sigma = 0), so that
   sigma_i = x_i' + eta_F D_F (g_i - f_ref)   (admittance-type force manifold, physics notes C.2);
   with a contact of stiffness k along the axis, on sigma = 0 the force error decays as
   (g - f_ref)' = -k eta_F D_F (g - f_ref);
3. both (:class:`CompliantForceTracking`): force tracking on the force axes, compliance on others.

Here e = x - x_ref, g = force_map @ F_e (k,) is the measured force the robot exerts on the
environment in task axes (``ctx.signals[force_signal]``, world axes (3,)), Gamma = diag >= 0
[(m/s)/N] is non-zero only on the compliant axes, and ``admittance`` = eta_F D_F [m/(N s)] per force
axis. A force axis must be oriented so that pressing increases both x_i and g_i (e.g. the inward
normal -n of a table). J is the task's J in every mode; the drift is G e' + J'v - x_ref'' on
position axes and J'v - eta_F D_F f_ref' on force axes. The force rates g' are unknown to the
manifold and left to the estimator (eq. (8)'s previous-sample estimate measures them), except
with ``contact_stiffness`` k_hat (per task axis): then, while g_i > 0, the rate model
g_i' = k_hat_i x_i' of an elastic contact adds Gamma_i k_hat_i x_i' to a position axis' drift and
eta_F D_F k_hat_i x_i' to a force axis' drift in contact (exact for a spring contact along the
axis, which makes the exact-model closed loops analytic).

Switching rule (free motion and contact with the same controller, one mode per manifold):

* free -> contact when a force axis measures g_i >= ``f_on`` and some f_ref > 0 (contact detected);
* contact -> free when every f_ref <= 0 (a commanded release), or when every force axis measured
  g_i <= ``f_off`` continuously for ``lost_time`` seconds (contact lost: back to the position
  reference; while the contact is only briefly lost the force manifold itself moves the frame
  back toward the surface, at x_i' = eta_F D_F f_ref).

In free mode every axis tracks its position reference (with its compliance); in contact mode the
force axes follow their force manifold and the others stay as in free mode. At a switch, the
manifold also reports sigma_{k-1} under the new definition (``ManifoldEval.sigma_prev``), so the
equivalent-control estimate sees no bump.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ParameterError
from ..references import Constant, Reference
from .base import Manifold, ManifoldEval, error_rate
from .tracking import ERROR_RATES, gain_vector


@dataclass(frozen=True)
class ContactSwitch:
    """The free/contact switching rule (module docstring).

    Args:
        f_on: contact-detection threshold on the measured force [N], > 0.
        f_off: force at or below which the contact counts as lost [N], 0 <= f_off < f_on.
        lost_time: how long the contact must stay lost before free motion resumes [s], >= 0
            (``math.inf``: never on loss, only on release).
    """

    f_on: float = 1.0
    f_off: float = 0.0
    lost_time: float = 0.1

    def __post_init__(self) -> None:
        if not (self.f_on > 0) or not math.isfinite(self.f_on):
            raise ParameterError("f_on", self.f_on, "a detection threshold f_on > 0 [N]")
        if not (0 <= self.f_off < self.f_on):
            raise ParameterError("f_off", self.f_off, f"0 <= f_off < f_on = {self.f_on:g} N")
        if not (self.lost_time >= 0):
            raise ParameterError("lost_time", self.lost_time, "lost_time >= 0 [s] (inf: never)")


@dataclass
class _InteractionState:
    mode: int = 0
    e_prev: FloatArray | None = None
    sigma_pos_prev: FloatArray | None = None
    sigma_force_prev: FloatArray | None = None
    lost_since: float | None = None


def _nonneg_vector(x: ArrayLike | None, dim: int, name: str, unit: str) -> FloatArray:
    if x is None:
        return np.zeros(dim)
    a = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
    if a.size == 1:
        a = np.full(dim, a[0])
    if a.size != dim or np.any(a < 0) or not np.all(np.isfinite(a)):
        raise ParameterError(name, np.asarray(x).tolist(), f"{dim} finite values >= 0 [{unit}]")
    return a


class InteractionManifold(Manifold):
    """Task tracking modified by the interaction force (module docstring).

    Args:
        task: the task map x(q) (k,), e.g. a ``FramePosition`` with surface-aligned directions.
        reference: x_ref(t) (k,) [unit of the task].
        G: manifold slope G > 0 [1/s], scalar or (k,).
        force_signal: measured force the robot exerts on the environment, world axes (3,) [N].
        force_map: (k, 3) map from that force to task axes, g = force_map @ F_e; default the
            task's ``directions`` (a projected ``FramePosition``) or the identity for a 3-D task.
        compliance: Gamma >= 0 [(m/s)/N], scalar or (k,); None: no compliance.
        force_axes: task axes under force tracking in contact (indices into x).
        force_reference: f_ref(t) [N], dimension len(force_axes); a constant or a Reference.
        admittance: eta_F D_F > 0 [m/(N s)], scalar or per force axis. In discrete time keep
            k_contact * admittance * T <~ 0.5 (physics notes C.3).
        contact_stiffness: k_hat >= 0 [N/m] of the force-rate model, scalar or (k,) per task
            axis (None: the force rates are left to the estimator).
        switch: the switching rule (:class:`ContactSwitch`).
        error_rate: ``"velocity"`` or ``"difference"`` (as for TrackingManifold).
        name: channel prefix.
    """

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: ArrayLike,
        *,
        force_signal: str = "F_e",
        force_map: ArrayLike | None = None,
        compliance: ArrayLike | None = None,
        force_axes: Sequence[int] = (),
        force_reference: float | ArrayLike | Reference | None = None,
        admittance: ArrayLike | None = None,
        contact_stiffness: ArrayLike | None = None,
        switch: ContactSwitch | None = None,
        error_rate: str = "velocity",
        name: str = "contact",
    ) -> None:
        k = task.dim
        if reference.dim != k:
            raise ParameterError("reference", reference.dim, f"a reference of dimension {k}")
        if error_rate not in ERROR_RATES:
            raise ParameterError("error_rate", error_rate, f"one of {ERROR_RATES}")
        self.task = task
        self.reference = reference
        self.G = gain_vector(G, k, "G")
        self.force_signal = force_signal
        if force_map is None:
            dirs = getattr(task, "directions", None)
            if dirs is not None:
                fm = np.asarray(dirs, dtype=float)
            elif k == 3:
                fm = np.eye(3)
            else:
                raise ParameterError("force_map", None, f"a ({k}, 3) map from F_e to task axes")
        else:
            fm = np.asarray(force_map, dtype=float)
        if fm.shape != (k, 3) or not np.all(np.isfinite(fm)):
            raise ParameterError("force_map", fm.tolist(), f"a finite ({k}, 3) matrix")
        self.force_map = fm
        self.compliance = _nonneg_vector(compliance, k, "compliance", "(m/s)/N")
        axes = [int(i) for i in force_axes]
        if len(set(axes)) != len(axes) or any(i < 0 or i >= k for i in axes):
            raise ParameterError("force_axes", list(force_axes), f"distinct task axes in [0, {k})")
        self.force_axes = np.asarray(axes, dtype=int)
        nf = len(axes)
        if nf:
            if force_reference is None:
                raise ParameterError("force_reference", None, f"a force reference [N] of dim {nf}")
            self.force_reference: Reference | None = (
                force_reference
                if isinstance(force_reference, Reference)
                else Constant(np.broadcast_to(np.asarray(force_reference, float), (nf,)))
            )
            if self.force_reference.dim != nf:
                raise ParameterError("force_reference", self.force_reference.dim,
                                     f"a force reference of dimension {nf} (one per force axis)")
            if admittance is None:
                raise ParameterError("admittance", None, "eta_F D_F > 0 [m/(N s)] per force axis")
            self.admittance = gain_vector(admittance, nf, "admittance")
        else:
            self.force_reference = None
            self.admittance = np.zeros(0)
        self.contact_stiffness = (
            None if contact_stiffness is None
            else _nonneg_vector(contact_stiffness, k, "contact_stiffness", "N/m")
        )
        self.switch = switch or ContactSwitch()
        self.error_rate = error_rate
        self.name = name
        self.dim = k

    def new_state(self) -> _InteractionState:
        return _InteractionState()

    # -------------------------------------------------------------------------------------
    def _update_mode(self, st: _InteractionState, t: float, gf: FloatArray, fr: FloatArray) -> None:
        sw = self.switch
        if st.mode == 0:
            if np.any(gf >= sw.f_on) and np.any(fr > 0):
                st.mode = 1
                st.lost_since = None
            return
        if np.all(fr <= 0):
            st.mode = 0
            return
        if np.all(gf <= sw.f_off):
            if st.lost_since is None:
                st.lost_since = t
            if t - st.lost_since >= sw.lost_time:
                st.mode = 0
                st.lost_since = None
        else:
            st.lost_since = None

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        st: _InteractionState = state
        te = self.task.compute(ctx)
        r, rd, rdd = self.reference.evaluate(ctx.t)
        e = self.task.error(te.x, r)
        ed = error_rate(e, st.e_prev, te.J, ctx.v, rd, ctx.dt, self.error_rate)
        st.e_prev = e
        F = np.asarray(ctx.signals[self.force_signal], dtype=float).reshape(3)
        g = self.force_map @ F
        sigma_pos = self.G * e + ed + self.compliance * g
        drift = self.G * ed + te.Jdot_v - rdd
        xdot = ed + rd  # task velocity x'
        rate = (
            None if self.contact_stiffness is None
            else np.where(g > 0, self.contact_stiffness * xdot, 0.0)  # modelled g'
        )
        if rate is not None:
            drift = drift + self.compliance * rate
        channels = {f"e_{self.name}_{i}": float(e[i]) for i in range(self.dim)}
        channels.update({f"ref_{self.name}_{i}": float(r[i]) for i in range(self.dim)})
        channels.update({f"g_{self.name}_{i}": float(g[i]) for i in range(self.dim)})
        sigma_prev = st.sigma_pos_prev
        sigma = sigma_pos
        fa = self.force_axes
        if fa.size and self.force_reference is not None:
            fr, frd, _ = self.force_reference.evaluate(ctx.t)
            gf = g[fa]
            self._update_mode(st, ctx.t, gf, fr)
            sigma_force = sigma_pos.copy()
            sigma_force[fa] = xdot[fa] + self.admittance * (gf - fr)
            if st.mode == 1:
                sigma = sigma_force
                drift = drift.copy()
                fdrift = te.Jdot_v[fa] - self.admittance * frd
                if rate is not None:
                    fdrift = fdrift + self.admittance * rate[fa]
                drift[fa] = fdrift
                sigma_prev = st.sigma_force_prev
            st.sigma_force_prev = sigma_force
            for j in range(fa.size):
                channels[f"f_ref_{self.name}_{j}"] = float(fr[j])
            channels[f"contact_{self.name}"] = float(st.mode)
        st.sigma_pos_prev = sigma_pos
        return ManifoldEval(
            sigma,
            te.J,
            drift,
            sigma_prev=None if sigma_prev is None else sigma_prev.copy(),
            channels=channels,
        )

    def channel_specs(self) -> dict[str, ChannelSpec]:
        u = self.task.unit
        specs: dict[str, ChannelSpec] = {}
        for i in range(self.dim):
            specs[f"e_{self.name}_{i}"] = ChannelSpec(u, f"task error x - x_ref, axis {i}")
            specs[f"ref_{self.name}_{i}"] = ChannelSpec(u, f"position reference x_ref, axis {i}")
            specs[f"g_{self.name}_{i}"] = ChannelSpec("N", f"measured force in task axis {i}")
        for j in range(self.force_axes.size):
            specs[f"f_ref_{self.name}_{j}"] = ChannelSpec(
                "N", f"force reference of force axis {int(self.force_axes[j])}"
            )
        if self.force_axes.size:
            specs[f"contact_{self.name}"] = ChannelSpec("1", "mode: 0 free motion, 1 contact")
        return specs


class CompliantMotion(InteractionManifold):
    """Case 1 of eq. (12): sigma = G e + e' + Gamma g (module docstring)."""

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: ArrayLike,
        *,
        compliance: ArrayLike,
        force_signal: str = "F_e",
        force_map: ArrayLike | None = None,
        error_rate: str = "velocity",
        name: str = "compliant",
    ) -> None:
        super().__init__(task, reference, G, force_signal=force_signal, force_map=force_map,
                         compliance=compliance, error_rate=error_rate, name=name)


class ForceTracking(InteractionManifold):
    """Case 2 of eq. (12): force manifolds on ``force_axes`` in contact, position elsewhere."""

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: ArrayLike,
        *,
        force_axes: Sequence[int],
        force_reference: float | ArrayLike | Reference,
        admittance: ArrayLike,
        contact_stiffness: ArrayLike | None = None,
        switch: ContactSwitch | None = None,
        force_signal: str = "F_e",
        force_map: ArrayLike | None = None,
        error_rate: str = "velocity",
        name: str = "force",
    ) -> None:
        if not force_axes:
            raise ParameterError("force_axes", list(force_axes), "at least one force axis")
        super().__init__(task, reference, G, force_signal=force_signal, force_map=force_map,
                         force_axes=force_axes, force_reference=force_reference,
                         admittance=admittance, contact_stiffness=contact_stiffness,
                         switch=switch, error_rate=error_rate, name=name)


class CompliantForceTracking(InteractionManifold):
    """Case 3 of eq. (12): force tracking on ``force_axes`` and compliance Gamma on the others."""

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: ArrayLike,
        *,
        compliance: ArrayLike,
        force_axes: Sequence[int],
        force_reference: float | ArrayLike | Reference,
        admittance: ArrayLike,
        contact_stiffness: ArrayLike | None = None,
        switch: ContactSwitch | None = None,
        force_signal: str = "F_e",
        force_map: ArrayLike | None = None,
        error_rate: str = "velocity",
        name: str = "contact",
    ) -> None:
        if not force_axes:
            raise ParameterError("force_axes", list(force_axes), "at least one force axis")
        super().__init__(task, reference, G, force_signal=force_signal, force_map=force_map,
                         compliance=compliance, force_axes=force_axes,
                         force_reference=force_reference, admittance=admittance,
                         contact_stiffness=contact_stiffness, switch=switch,
                         error_rate=error_rate, name=name)
