"""The sliding-mode controller: one structure for every objective.

At each sample the controller

1. reads the measurement (never the simulator's state) and estimates the velocity,
2. evaluates its model (M_n, P, known forces n, a0) and every manifold of every level,
3. obtains each level's disturbance d from its :mod:`estimator <slidingmodes.control.estimators>`,
4. asks each level for sigma' = -Psi(sigma) and solves the strict hierarchy
   (:func:`~slidingmodes.control.hierarchy.solve_hierarchy`),
5. maps the torque to the actuator command with its bounds (eq. (6) or a clip) and remembers the
   *applied* torque for the next estimate (anti-windup).

Discrete time (``period = T``) realizes eq. (8) in its incremental form: with a linear law and the
previous-sample estimate, for one level f_k = f_{k-1} - Lambda [(sigma_k - sigma_{k-1})/T + D sigma_k].
Continuous time (``period=None``) evaluates the same algebra inside the simulator's integrator, with
the estimators' continuous forms.

Faults (defined behaviour, never a NaN command): if any measured signal is NaN or infinite, the
controller holds its last valid command, leaves its estimates untouched and reports ``fault = 1``;
if the computed command is not finite (a singular model), it holds the last command and reports
``fault = 2``. Each kind of fault is also announced once with a :class:`FaultWarning`.

This module is the reference and the readable definition of the step. The compiled engine
(:mod:`slidingmodes.engine`) reproduces it; which one a run uses is chosen where the run is
assembled (:func:`slidingmodes.engine.simulate`), which reads the controller's ``engine``
setting, a plain string: ``"auto"`` (default: the compiled step when it supports the
controller), ``"compiled"`` (required: a :class:`ParameterError` names the unsupported part) or
``"reference"`` (always this Python step).
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, ControlModel, ModelState
from ..core.types import ChannelSpec, FloatArray, Measurement
from ..errors import FaultWarning, ParameterError, RankLossWarning
from ..manifolds.base import Manifold, ManifoldEval
from .actuation import Actuation, DirectActuation
from .estimators import Estimator, ExactModel, LevelTerms
from .hierarchy import HierarchySolution, solve_hierarchy
from .reaching import ReachingLaw


class ControlOutput:
    """The command for the actuators (held by the ZOH) and the channels to record.

    ``channels`` maps channel names to values. A compiled step gives them as ``keys`` (the same
    tuple object at every step of a run) and ``values`` (an array in that order) and builds the
    dictionary only when asked, so that a recorder can copy ``values`` as they are.
    """

    __slots__ = ("_channels", "keys", "u", "values")

    def __init__(
        self,
        u: FloatArray,
        channels: dict[str, float] | None = None,
        *,
        keys: tuple[str, ...] | None = None,
        values: FloatArray | None = None,
    ) -> None:
        if channels is None and (keys is None or values is None):
            raise ValueError("ControlOutput needs channels, or keys and values")
        self.u = u
        self._channels = channels
        self.keys = keys
        self.values = values

    @property
    def channels(self) -> dict[str, float]:
        if self._channels is None:
            self._channels = dict(zip(self.keys or (), (self.values if self.values is not None
                                                        else np.zeros(0)).tolist()))
        return self._channels


@dataclass
class Level:
    """One priority level: manifolds stacked into one sigma, enforced with one reaching law.

    Args:
        name: level name, used in channels (``sigma_<name>``, ``rank_loss_<name>``).
        manifolds: the objectives of this level, stacked in order.
        law: reaching law Psi acting on the stacked sigma (gains per component or scalar).
    """

    name: str
    manifolds: Sequence[Manifold]
    law: ReachingLaw

    @property
    def dim(self) -> int:
        return sum(m.dim for m in self.manifolds)


@dataclass
class _Workspace:
    """Everything that changes during a run (the controller object itself is constant)."""

    manifold_states: list[list[Any]]
    est_state: dict[Any, Any]
    tau_prev: FloatArray
    u_prev: FloatArray
    q_prev: FloatArray | None = None
    t_prev: float | None = None
    v_prev: FloatArray | None = None
    sigma_prev: list[Any] = field(default_factory=list)
    last_channels: dict[str, float] = field(default_factory=dict)
    rank_loss: list[int] = field(default_factory=list)
    law_states: list[Any] = field(default_factory=list)
    warned: set[str] = field(default_factory=set)
    first: bool = True


def _finite(signals: Mapping[str, FloatArray]) -> bool:
    for val in signals.values():
        if val.size == 1:
            if not math.isfinite(val.flat[0]):
                return False
        elif not np.isfinite(val).all():
            return False
    return True


ENGINES = ("auto", "compiled", "reference")


class SlidingModeController:
    """Sliding-mode controller over priority levels (see module docstring).

    Args:
        model: the controller's model (nominal M_n, known forces, constraints).
        levels: priority levels, highest first; the lowest may be a posture.
        estimator: how d is obtained (ExactModel, EquivalentControlEstimate, DisturbanceObserver).
        actuation: torque-to-command map with its bounds (default: u = tau, unbounded).
        period: control period T [s]; None for continuous-time control.
        position_signal: name of the measured generalized positions (shape (nq,)).
        velocity_signal: name of a measured velocity; None: backward difference of positions.
        command_names: channel names of the command components (default ``u_0 ...``).
        rank_tol, damping: rank-loss threshold and damping of the hierarchy (relative).
        engine: ``"auto"``, ``"compiled"`` or ``"reference"``: the step a run assembled by
            :func:`slidingmodes.engine.simulate` uses (module docstring).
    """

    def __init__(
        self,
        model: ControlModel,
        levels: Sequence[Level],
        *,
        estimator: Estimator | None = None,
        actuation: Actuation | None = None,
        period: float | None,
        position_signal: str = "q",
        velocity_signal: str | None = None,
        command_names: Sequence[str] | None = None,
        torque_names: Sequence[str] | None = None,
        rank_tol: float = 1e-8,
        damping: float = 1e-4,
        initial_velocity: ArrayLike | None = None,
        engine: str = "auto",
    ) -> None:
        if engine not in ENGINES:
            raise ParameterError("engine", engine, f"one of {ENGINES}")
        if period is not None and (not (period > 0) or not math.isfinite(period)):
            raise ParameterError("T", period, "a control period T > 0 [s]")
        if not levels:
            raise ParameterError("levels", [], "at least one level")
        if period is None and velocity_signal is None:
            raise ParameterError(
                "velocity_signal", None, "a measured velocity for continuous-time control"
            )
        self.model = model
        self.levels = list(levels)
        self.period = period
        self.laws: list[ReachingLaw] = [lv.law.bind(period) for lv in self.levels]
        self.estimator = estimator or ExactModel()
        self.estimator.check(period)
        self.actuation = actuation or DirectActuation()
        self.position_signal = position_signal
        self.velocity_signal = velocity_signal
        self.rank_tol = rank_tol
        self.damping = damping
        self.nv = model.nv
        self.level_dims = [lv.dim for lv in self.levels]
        free = self.nv  # directions left by the levels above; the lowest level may exceed them
        for i, lv in enumerate(self.levels[:-1]):
            if lv.dim > free:
                raise ParameterError(
                    f"levels[{i}] ('{lv.name}')", lv.dim,
                    f"a level dimension <= {free}, the directions the levels above leave free "
                    f"(nv = {self.nv}); only the lowest level (a posture) may have more",
                )
            free -= lv.dim
        names = [m.name for lv in self.levels for m in lv.manifolds]
        self._tau_names = (
            list(torque_names) if torque_names else [f"tau_{i}" for i in range(self.nv)]
        )
        self._cmd_names = list(command_names) if command_names else None
        self._initial_velocity = (
            np.zeros(self.nv) if initial_velocity is None else np.asarray(initial_velocity, float)
        )
        self._manifold_names = names
        self._sigma_names: list[list[str]] = []
        for lv, k in zip(self.levels, self.level_dims):
            if k == 1:
                self._sigma_names.append([f"sigma_{lv.name}"])
            else:
                self._sigma_names.append([f"sigma_{lv.name}_{i}" for i in range(k)])
        self._ws: _Workspace | None = None
        self.engine = engine

    def copy_with(self, *, actuation: Actuation | None = None,
                  engine: str | None = None) -> SlidingModeController:
        """A copy of this controller (same model, levels, laws and estimator) that has not been
        reset, with ``actuation`` and ``engine`` replaced when given (the linear analysis runs the
        reference step without the actuator bound)."""
        if engine is not None and engine not in ENGINES:
            raise ParameterError("engine", engine, f"one of {ENGINES}")
        c = copy.copy(self)
        c._ws = None
        if actuation is not None:
            c.actuation = actuation
        if engine is not None:
            c.engine = engine
        return c

    # ------------------------------------------------------------------------------------
    @property
    def torque_names(self) -> list[str]:
        """Channel names of the applied generalized forces."""
        return list(self._tau_names)

    @property
    def initial_velocity(self) -> FloatArray:
        """Velocity estimate used at the first sample when velocities are differenced."""
        return self._initial_velocity.copy()

    @property
    def sigma_names(self) -> list[list[str]]:
        """Per level, the channel names of its sliding variables."""
        return [list(names) for names in self._sigma_names]

    def command_names(self, n_u: int) -> list[str]:
        if self._cmd_names is not None:
            return self._cmd_names
        return [f"u_{i}" for i in range(n_u)]

    def channel_specs(self, n_u: int | None = None, command_unit: str = "") -> dict[str, ChannelSpec]:
        """Every channel the controller records, with unit and meaning."""
        specs: dict[str, ChannelSpec] = {}
        for lv, names in zip(self.levels, self._sigma_names):
            for nm in names:
                specs[nm] = ChannelSpec("(sigma)", f"sliding variable of level '{lv.name}'")
            specs[f"rank_loss_{lv.name}"] = ChannelSpec(
                "1", f"directions lost by level '{lv.name}' (damped inverse)"
            )
            for m in lv.manifolds:
                specs.update(m.channel_specs())
        n_u = self.nv if n_u is None else n_u
        for nm in self.command_names(n_u):
            specs[nm] = ChannelSpec(command_unit, "applied actuator command (after the bound)")
            specs[f"{nm}_req"] = ChannelSpec(command_unit, "requested command (before the bound)")
        for nm in self._tau_names:
            specs[nm] = ChannelSpec("N or N m", "applied generalized force (nominal actuators)")
        specs["saturated"] = ChannelSpec("1", "1 when the actuator bound was active")
        specs["fault"] = ChannelSpec(
            "1", "0 ok; 1 non-finite measurement (command held); 2 non-finite command (held)"
        )
        return specs

    # ------------------------------------------------------------------------------------
    def reset(self, measurement: Measurement, tau_init: ArrayLike | None = None) -> None:
        """Start a run. ``tau_init``: generalized force applied before the first sample
        (e.g. the PZT's k_u u_p(0)); it seeds the equivalent-control estimate."""
        tau0 = np.zeros(self.nv) if tau_init is None else np.asarray(tau_init, dtype=float)
        u0 = self.actuation.command(tau0)
        self._ws = _Workspace(
            manifold_states=[[m.new_state() for m in lv.manifolds] for lv in self.levels],
            est_state=self.estimator.new_state(),
            tau_prev=tau0.copy(),
            u_prev=np.asarray(u0, dtype=float).copy(),
            sigma_prev=[None] * len(self.levels),
            rank_loss=[0] * len(self.levels),
            law_states=[law.new_state() for law in self.laws],
        )
        q = np.asarray(measurement.signals[self.position_signal], dtype=float)
        v = self._initial_velocity if self.velocity_signal is None else np.asarray(
            measurement.signals[self.velocity_signal], dtype=float
        )
        ms = self.model.evaluate(q, v)
        ctx = Context(measurement.t, self.period, q, v, measurement.signals, ms)
        for lv, sts in zip(self.levels, self._ws.manifold_states):
            for m, st in zip(lv.manifolds, sts):
                m.reset(ctx, st)

    @property
    def workspace(self) -> _Workspace:
        if self._ws is None:
            raise RuntimeError("call reset() before step()")
        return self._ws

    # ------------------------------------------------------------------------------------
    def _velocity(self, ws: _Workspace, q: FloatArray, sig: Mapping[str, FloatArray], dt: float):
        if self.velocity_signal is not None:
            return np.asarray(sig[self.velocity_signal], dtype=float)
        if ws.q_prev is None:
            return self._initial_velocity
        return self.model.difference(q, ws.q_prev) / dt

    def _evaluate_levels(
        self, ctx: Context, ws: _Workspace
    ) -> tuple[list[FloatArray], list[FloatArray], list[LevelTerms], dict[str, float]]:
        ms = ctx.model
        sigmas: list[FloatArray] = []
        Js: list[FloatArray] = []
        terms: list[LevelTerms] = []
        channels: dict[str, float] = {}
        for li, (lv, sts) in enumerate(zip(self.levels, ws.manifold_states)):
            evs: list[ManifoldEval] = [m.evaluate(ctx, st) for m, st in zip(lv.manifolds, sts)]
            if len(evs) == 1:
                ev = evs[0]
                sigma, J, drift = ev.sigma, ev.J, ev.drift
                override = ev.sigma_prev
                channels.update(ev.channels)
            else:
                sigma = np.concatenate([e.sigma for e in evs])
                J = np.vstack([e.J for e in evs])
                drift = np.concatenate([e.drift for e in evs])
                override = None
                if any(e.sigma_prev is not None for e in evs):
                    stored = ws.sigma_prev[li]
                    parts = []
                    o = 0
                    for e in evs:
                        if e.sigma_prev is not None:
                            parts.append(e.sigma_prev)
                        elif stored is not None:
                            parts.append(stored[o : o + e.sigma.size])
                        else:
                            parts.append(e.sigma)
                        o += e.sigma.size
                    override = np.concatenate(parts)
                for e in evs:
                    channels.update(e.channels)
            JP = J @ ms.P
            sprev = override if override is not None else ws.sigma_prev[li]
            terms.append(LevelTerms(sigma, sprev, JP, drift, J @ ms.a0, JP @ ms.n))
            sigmas.append(sigma)
            Js.append(J)
            for nm, val in zip(self._sigma_names[li], sigma):
                channels[nm] = float(val)
        return sigmas, Js, terms, channels

    def _solve(
        self, ms: ModelState, sigmas: list[FloatArray], Js: list[FloatArray],
        ds: list[FloatArray], law_states: list[Any],
    ) -> HierarchySolution:
        targets = [-d - law.psi(s, st) for d, law, s, st in zip(ds, self.laws, sigmas, law_states)]
        return solve_hierarchy(
            ms.P, Js, targets, rank_tol=self.rank_tol, damping=self.damping, projector=False
        )

    def _solve_step(
        self, ctx: Context, ws: _Workspace, joint: dict[Any, Any], sigmas: list[FloatArray],
        Js: list[FloatArray], ds: list[FloatArray], channels: dict[str, float],
    ) -> HierarchySolution:
        """The discrete step's hierarchy solve (a hook: :mod:`.limited` puts its limits and
        torque bounds here; ``joint``: the estimator's joint-level terms of this step)."""
        return self._solve(ctx.model, sigmas, Js, ds, ws.law_states)

    def _report_rank(self, ws: _Workspace, sol: HierarchySolution, channels: dict[str, float]):
        for li, (lv, ls) in enumerate(zip(self.levels, sol.levels)):
            channels[f"rank_loss_{lv.name}"] = float(ls.rank_loss)
            if ls.rank_loss != ws.rank_loss[li]:
                if ls.rank_loss > 0:
                    warnings.warn(
                        f"level '{lv.name}' lost {ls.rank_loss} of {lv.dim} directions "
                        f"(eigenvalue ratio {ls.min_eig_ratio:.2e}); solved with a damped inverse, "
                        "higher levels unaffected",
                        RankLossWarning,
                        stacklevel=3,
                    )
                ws.rank_loss[li] = ls.rank_loss

    def _fault(self, ws: _Workspace, kind: int, message: str) -> ControlOutput:
        key = f"fault{kind}"
        if key not in ws.warned:
            warnings.warn(message, FaultWarning, stacklevel=3)
            ws.warned.add(key)
        return ControlOutput(ws.u_prev.copy(), self.held_channels(ws, kind))

    def held_channels(self, ws: _Workspace, kind: int) -> dict[str, float]:
        """Channels of a faulty step: those of the last valid step (at the first step: the held
        initial command), with ``fault`` set."""
        ch = dict(ws.last_channels)
        if not ch:
            self._command_channels(ch, ws.u_prev, ws.u_prev, ws.tau_prev, False)
        ch["fault"] = float(kind)
        return ch

    def _command_channels(
        self, channels: dict[str, float], u_req: FloatArray, u: FloatArray, tau: FloatArray, sat: bool
    ) -> None:
        for nm, a, b in zip(self.command_names(u.size), u, u_req):
            channels[nm] = float(a)
            channels[f"{nm}_req"] = float(b)
        for nm, val in zip(self._tau_names, tau):
            channels[nm] = float(val)
        channels["saturated"] = float(sat)

    def applied(self, u: ArrayLike) -> None:
        """Tell the controller that the actuators got ``u`` over the last period instead of its
        own last command (an outer rate limiter, a robot that held a command): the next step's
        estimate uses the generalized force ``u`` produces (eq. (7) needs the applied force)."""
        ws = self.workspace
        ua = np.asarray(u, dtype=float).reshape(ws.u_prev.shape)
        ws.u_prev = ua.copy()
        ws.tau_prev = np.asarray(self.actuation.applied_force(ua), dtype=float).copy()

    # ------------------------------------------------------------------------------------
    def step(self, measurement: Measurement) -> ControlOutput:
        """One discrete-time control step at the sample ``measurement`` (period T)."""
        ws = self.workspace
        T = self.period
        if T is None:
            raise RuntimeError("step() is the discrete-time law; this controller is continuous")
        sig = measurement.signals
        if not _finite(sig):
            return self._fault(ws, 1, f"non-finite measurement at t = {measurement.t:.6g} s: "
                               "holding the last valid command")
        t = measurement.t
        dt = T if ws.t_prev is None else max(t - ws.t_prev, T)
        q = np.asarray(sig[self.position_signal], dtype=float)
        v = self._velocity(ws, q, sig, dt)
        ms = self.model.evaluate(q, v)
        ctx = Context(t, dt, q, v, sig, ms)
        sigmas, Js, terms, channels = self._evaluate_levels(ctx, ws)
        joint = self.estimator.joint_update(ws.est_state, ms, ws.tau_prev, dt, ws.first)
        updates: dict[Any, Any] = dict(joint)
        ds = []
        for li, lt in enumerate(terms):
            d, upd = self.estimator.level_disturbance(li, lt, ws.est_state, joint, ws.tau_prev, dt)
            ds.append(d)
            updates.update(upd)
        sol = self._solve_step(ctx, ws, joint, sigmas, Js, ds, channels)
        u_req = self.actuation.command(sol.tau, ms)
        u, tau_applied, sat = self.actuation.apply(sol.tau, ms)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(tau_applied))):
            return self._fault(ws, 2, f"non-finite command at t = {t:.6g} s (singular model?): "
                               "holding the last valid command")
        self._report_rank(ws, sol, channels)
        self._command_channels(channels, u_req, u, tau_applied, sat)
        channels["fault"] = 0.0
        # commit
        ws.est_state.update(updates)
        ws.tau_prev = tau_applied
        ws.u_prev = u
        ws.q_prev = q
        ws.t_prev = t
        ws.v_prev = v
        ws.sigma_prev = list(sigmas)
        ws.law_states = [law.advance(s, st, T)
                         for law, s, st in zip(self.laws, sigmas, ws.law_states)]
        ws.last_channels = channels
        ws.first = False
        return ControlOutput(u, channels)

    # ------------------------------------------------------------------------------------
    # continuous time
    def _continuous_eval(self, measurement: Measurement):
        ws = self.workspace
        sig = measurement.signals
        q = np.asarray(sig[self.position_signal], dtype=float)
        if self.velocity_signal is None:  # refused in __init__ for continuous controllers
            raise RuntimeError("continuous-time control needs a measured velocity signal")
        v = np.asarray(sig[self.velocity_signal], dtype=float)
        ms = self.model.evaluate(q, v)
        ctx = Context(measurement.t, None, q, v, sig, ms)
        sigmas, Js, terms, channels = self._evaluate_levels(ctx, ws)
        return ms, sigmas, Js, terms, channels

    def continuous_init(self, measurement: Measurement, tau_init: ArrayLike | None = None):
        """Initial observer state for continuous-time control."""
        self.reset(measurement, tau_init)
        ms, _, _, terms, _ = self._continuous_eval(measurement)
        return self.estimator.continuous_init(terms, ms, self.workspace.tau_prev, self.level_dims)

    def continuous_output(
        self, measurement: Measurement, z: FloatArray
    ) -> tuple[FloatArray, FloatArray, dict[str, float]]:
        """Command, observer-state derivative and channels at an instant (continuous time)."""
        ws = self.workspace
        if not _finite(measurement.signals):
            out = self._fault(ws, 1, "non-finite measurement: holding the last valid command")
            return out.u, np.zeros_like(z), out.channels
        ms, sigmas, Js, terms, channels = self._continuous_eval(measurement)
        ds = self.estimator.continuous_disturbances(terms, ms, z, self.level_dims)
        sol = self._solve(ms, sigmas, Js, ds, ws.law_states)
        u_req = self.actuation.command(sol.tau, ms)
        u, tau_applied, sat = self.actuation.apply(sol.tau, ms)
        if not np.all(np.isfinite(u)):
            out = self._fault(ws, 2, "non-finite command: holding the last valid command")
            return out.u, np.zeros_like(z), out.channels
        zdot = self.estimator.continuous_derivative(terms, ms, z, tau_applied, self.level_dims)
        self._report_rank(ws, sol, channels)
        self._command_channels(channels, u_req, u, tau_applied, sat)
        channels["fault"] = 0.0
        ws.u_prev = u
        ws.last_channels = channels
        return u, zdot, channels
