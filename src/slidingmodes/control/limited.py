"""Limits inside the strict hierarchy: unilateral manifolds on top, torque bounds inside the solve.

:class:`LimitedController` is the sliding-mode controller of :mod:`.controller` with

1. **limits** (:mod:`slidingmodes.manifolds.limits`) -- scalar unilateral manifolds. At each
   sample the hierarchy is first solved *without* them (tau_free, the motion the levels command).
   For every limit a motion gives ``sigma' = J P tau + d`` (d from the estimator, as for any
   level) and ``push = sigma' + D sigma``: a released limit is pressed by the motion with the
   limits active so far; an active one is released when the motion without it (the other active
   limits kept; checked only when tau_free already moves away) no longer presses. Each of these
   motions is the one the torque box (2.) lets through, tau_free too: a torque change the rate
   limit does not allow cannot release a limit, nor keep one released while the motion the
   actuators can give drives through its bound. The shared
   hysteretic mode rule (:func:`~slidingmodes.manifolds.mode_rule.hysteretic_mode`) decides.
   The active ones are stacked into one level above all others, each asking
   ``sigma' = -d - D sigma`` (its own reaching law), and the hierarchy is solved again: the levels
   below act only in the null space the active limits leave (eq. (36), N^T of the limit rows).
2. **torque bounds** -- per joint, the box ``lo <= tau_k <= hi`` with
   ``lo = max(-tau_max, tau_{k-1} - rho T)``, ``hi = min(tau_max, tau_{k-1} + rho T)``: the URDF
   effort limit and the actuation rate limit rho [N m/s] (the Franka interface: 1000 N m/s).
   They are handled inside the hierarchy, not by a clip after it (saturation in the null space,
   :func:`solve_bounded`): the hierarchy is solved for the increment tau - tau_{k-1}, level by
   level; while levels 1..k leave the box, the joint furthest outside is fixed at its bound and
   levels 1..k are solved again with the remaining joints only (reduced inverse inertia
   ``P_f = S P S^T`` and Jacobians ``J_f = J P S^T P_f^-1``, so that ``J_f P_f = J P S^T``).
   A lower level's demand therefore never takes authority from a level above it: every level
   sees the authority left to it, a level that lost directions reports them
   (``rank_loss_<level>``), and ``limit_loss_<level>`` = |J P (tau - tau_free)| is how much of
   its requested sigma' the limits and bounds took.

3. **inequalities** -- where a limit level lost directions, the active limits that the solved
   motion moves away from their bound faster than their law (push <= -delta) are set aside for
   the step and the hierarchy is solved again (:meth:`LimitedController._set_aside`).

Because the command may change by at most rho T per sample, no activation or release of a limit
makes it jump. The estimators supported are those with a joint-level (stateless per level) d:
:class:`~.estimators.ExactModel`, :class:`~.estimators.NoEstimate` and the disturbance observer
:class:`~.estimators.DisturbanceObserver`; discrete time only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, ControlModel, ModelState
from ..core.types import ChannelSpec, FloatArray, Measurement
from ..errors import ParameterError
from ..manifolds.limits import LimitState, UnilateralLimit
from .controller import Level, SlidingModeController
from .estimators import DisturbanceObserver, ExactModel, LevelTerms, NoEstimate
from .hierarchy import HierarchySolution, LevelSolution, solve_hierarchy

#: relative tolerance of the torque box (a torque this far inside its bound counts as inside)
BOX_TOL = 1e-9
#: rank threshold of a level solved on the joints left free by the torque box: directions that
#: only weak inertial coupling through the fixed joints could serve count as lost (damped)
REDUCED_RANK_TOL = 1e-3
#: the rate box is this much (relative) inside rho T, so rounding never shows a rate above rho
RATE_TOL = 1e-9
#: "strict": the limits on top of a strict hierarchy; "weighted": one weighted least-squares
#: problem (the TSID-style comparison, :func:`solve_weighted`)
PRIORITIES = ("strict", "weighted")


@dataclass
class BoundedSolution:
    """A hierarchy solved inside a torque box: the solution and the joints fixed at a bound."""

    solution: HierarchySolution
    fixed: list[int] = field(default_factory=list)


def _solve_reduced(
    P: FloatArray, Js: list[FloatArray], targets: list[FloatArray], fixed: list[int],
    tau_fix: FloatArray, rank_tol: float, damping: float,
) -> HierarchySolution:
    """The hierarchy with the joints ``fixed`` held at ``tau_fix`` and the others free
    (reduced inverse inertia P_f = S P S^T, J_f = J P S^T P_f^-1, module docstring)."""
    nv = P.shape[0]
    if not fixed:
        return solve_hierarchy(P, Js, targets, rank_tol=rank_tol, damping=damping,
                               projector=False)
    free = np.array([i for i in range(nv) if i not in fixed], dtype=int)
    if free.size == 0:
        return HierarchySolution(tau_fix.copy(), [LevelSolution(np.zeros(J.shape[0]),
                                 np.zeros(nv), J.shape[0], 0.0) for J in Js], None)
    Pf = P[np.ix_(free, free)]
    Pf_inv = np.linalg.inv(Pf)
    JPs = [J @ P for J in Js]
    Jf = [JP[:, free] @ Pf_inv for JP in JPs]
    tf = [t - JP @ tau_fix for t, JP in zip(targets, JPs)]
    red = solve_hierarchy(Pf, Jf, tf, rank_tol=max(rank_tol, REDUCED_RANK_TOL),
                          damping=max(damping, REDUCED_RANK_TOL), projector=False)
    tau = tau_fix.copy()
    tau[free] += red.tau
    levels = []
    for ls in red.levels:
        full = np.zeros(nv)
        full[free] = ls.tau
        levels.append(LevelSolution(ls.f, full, ls.rank_loss, ls.min_eig_ratio))
    return HierarchySolution(tau, levels, None)


def solve_bounded(
    P: FloatArray,
    Js: list[FloatArray],
    targets: list[FloatArray],
    lo: FloatArray,
    hi: FloatArray,
    *,
    tau_ref: FloatArray | None = None,
    rank_tol: float = 1e-8,
    damping: float = 1e-4,
) -> BoundedSolution:
    """The strict hierarchy (:func:`.hierarchy.solve_hierarchy`) with the torque in the box
    [lo, hi] (nv,), solved for the increment dtau = tau - tau_ref (``tau_ref``: the previous
    torque; None: zero), level by level: levels 1..k are solved on the joints still free, and
    while tau_ref + dtau_{1..k} leaves the box the joint furthest outside (relative to the box
    width) is fixed at its bound and levels 1..k are solved again; then level k + 1 is added.
    In increments a partial solution is meaningful (what levels 1..k need changed, the rest of
    the torque kept), so a level's demand never takes authority from a level above it: where
    the joints fixed for level k would cost levels 1..k-1 directions (their summed rank loss
    rises), those joints are freed again, levels 1..k-1 keep their solution and level k's
    increment is scaled by the largest alpha in [0, 1] that stays in the box; level k and the
    levels below it then report every direction lost. The levels below see what is left, and
    their rank loss reports what they lost. Where nothing is
    bounded the result is the hierarchy's own solution (the increment form changes only the
    minimum-norm choice in directions no level asks for)."""
    nv = P.shape[0]
    ref = np.zeros(nv) if tau_ref is None else np.asarray(tau_ref, dtype=float)
    t_inc = [t - J @ (P @ ref) for J, t in zip(Js, targets)]
    dlo, dhi = lo - ref, hi - ref
    fixed: list[int] = []
    d_fix = np.zeros(nv)
    width = np.maximum(hi - lo, 1e-12)
    bounded = np.isfinite(width)  # a joint with an unbounded side is never outside its box
    sol = HierarchySolution(np.zeros(nv), [], None)
    for k in range(1, len(Js) + 1):
        prev, n_prev = sol, len(fixed)
        above = sum(ls.rank_loss for ls in prev.levels)
        while True:
            sol = _solve_reduced(P, Js[:k], t_inc[:k], fixed, d_fix, rank_tol, damping)
            if k > 1 and sum(ls.rank_loss for ls in sol.levels[:k - 1]) > above:
                # the joints level k pushed out of the box would cost a level above it
                # directions: keep levels 1..k-1 and scale level k into the box
                for j in fixed[n_prev:]:
                    d_fix[j] = 0.0
                del fixed[n_prev:]
                return _scaled(P, Js, t_inc, k, prev, fixed, d_fix, dlo, dhi, ref, rank_tol,
                               damping)
            dtau = sol.tau
            over = np.maximum(dtau - dhi, dlo - dtau)
            over[fixed] = -np.inf
            ratio = np.full(nv, -np.inf)
            np.divide(over, width, out=ratio, where=bounded)
            j = int(np.argmax(ratio))
            if len(fixed) == nv or not over[j] > BOX_TOL * max(1.0, abs(hi[j]), abs(lo[j])):
                break
            fixed.append(j)
            d_fix[j] = min(max(dtau[j], dlo[j]), dhi[j])
    tau = ref + sol.tau
    return BoundedSolution(HierarchySolution(tau, sol.levels, None), fixed)


def _scaled(
    P: FloatArray, Js: list[FloatArray], t_inc: list[FloatArray], k: int,
    prev: HierarchySolution, fixed: list[int], d_fix: FloatArray, dlo: FloatArray,
    dhi: FloatArray, ref: FloatArray, rank_tol: float, damping: float,
) -> BoundedSolution:
    """Levels 1..k-1 as solved (``prev``, on the joints ``fixed`` at ``d_fix``) and level k's
    increment on the same joints scaled by the largest alpha in [0, 1] that keeps the torque in
    its box; level k and the levels below report every direction lost (solve_bounded)."""
    full = _solve_reduced(P, Js[:k], t_inc[:k], fixed, d_fix, rank_tol, damping)
    step = full.tau - prev.tau
    alpha = 1.0
    for c in range(P.shape[0]):
        x = float(step[c])
        if x > 0.0:
            alpha = min(alpha, (dhi[c] - prev.tau[c]) / x)
        elif x < 0.0:
            alpha = min(alpha, (dlo[c] - prev.tau[c]) / x)
    alpha = max(alpha, 0.0)
    nv = P.shape[0]
    lk = full.levels[k - 1]
    levels = [*prev.levels, LevelSolution(alpha * lk.f, alpha * lk.tau, Js[k - 1].shape[0], 0.0)]
    levels += [LevelSolution(np.zeros(J.shape[0]), np.zeros(nv), J.shape[0], 0.0)
               for J in Js[k:]]
    tau = ref + prev.tau + alpha * step
    return BoundedSolution(HierarchySolution(tau, levels, None), list(fixed))


def solve_weighted(
    P: FloatArray,
    Js: list[FloatArray],
    targets: list[FloatArray],
    weights: Sequence[float],
    lo: FloatArray,
    hi: FloatArray,
    *,
    regularization: float = 1e-9,
) -> BoundedSolution:
    """The TSID-style alternative to strict priority, for comparison: one weighted least-squares
    problem ``min_tau sum_i w_i |J_i P tau - target_i|^2 + eps |tau|^2`` (eps =
    ``regularization`` x the trace of the normal matrix), then the torque clipped to [lo, hi].
    No level is exact: every objective, the limits included, trades against the others."""
    nv = P.shape[0]
    H = np.zeros((nv, nv))
    g = np.zeros(nv)
    for J, t, w in zip(Js, targets, weights):
        A = J @ P
        H += w * (A.T @ A)
        g += w * (A.T @ t)
    H += regularization * max(float(np.trace(H)), 1e-300) * np.eye(nv)
    tau = np.linalg.solve(H, g)
    clipped = np.minimum(np.maximum(tau, lo), hi)
    fixed = [int(i) for i in np.flatnonzero(clipped != tau)]
    levels = [LevelSolution(np.zeros(J.shape[0]), np.zeros(nv), 0, 1.0) for J in Js]
    return BoundedSolution(HierarchySolution(clipped, levels, None), fixed)


@dataclass
class _LimitWorkspace:
    states: list[LimitState]
    active: list[bool]
    rows: tuple[FloatArray, FloatArray] | None = None  # this step's J (n, nv), target (n,)


class LimitedController(SlidingModeController):
    """A :class:`~.controller.SlidingModeController` with limits and torque bounds inside its
    hierarchy (module docstring).

    Args:
        model, levels: as :class:`~.controller.SlidingModeController` (levels below the limits).
        limits: the unilateral limits (each its own G, D, activation and hysteresis).
        torque_limit: per-joint torque bound tau_max [N m or N], (nv,) or a scalar; None: none.
        rate_limit: actuation torque-rate limit rho [N m/s per joint]; None (or inf): none.
        priority: ``"strict"`` (default) or ``"weighted"`` (:func:`solve_weighted`, for
            comparison). weights: the weighted variant's weights (the limits, then each level;
            default 1e4, 1e2, 1 for two levels).
        kw: every other argument of :class:`~.controller.SlidingModeController` (``period``
            required: limits are decided per sample).
    """

    def __init__(
        self,
        model: ControlModel,
        levels: Sequence[Level],
        *,
        limits: Sequence[UnilateralLimit] = (),
        torque_limit: ArrayLike | None = None,
        rate_limit: float | None = None,
        priority: str = "strict",
        weights: Sequence[float] | None = None,
        **kw: Any,
    ) -> None:
        super().__init__(model, levels, **kw)
        if priority not in PRIORITIES:
            raise ParameterError("priority", priority, f"one of {PRIORITIES}")
        self.priority = priority
        nw = len(self.levels) + 1
        if weights is None:
            weights = [10.0 ** (2 * (nw - 1 - i)) for i in range(nw)]
        if len(weights) != nw or not all(w > 0 for w in weights):
            raise ParameterError("weights", list(weights), f"{nw} weights > 0 (the limits, then "
                                 "each level)")
        self.weights = [float(w) for w in weights]
        if self.period is None:
            raise ParameterError("period", None, "a control period T > 0 [s] (limits are "
                                 "decided per sample; continuous time is not supported)")
        if not isinstance(self.estimator, (ExactModel, NoEstimate, DisturbanceObserver)):
            raise ParameterError(
                "estimator", type(self.estimator).__name__,
                "exact, none or disturbance_observer with limits (a joint-level estimate that "
                "every limit row can use)")
        self.limits = list(limits)
        names = [lim.name for lim in self.limits]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ParameterError("limits", dup, "distinct limit names")
        for lim in self.limits:
            if lim.D * self.period >= 2.0:
                raise ParameterError(f"limits.{lim.name}.D", lim.D,
                                     f"D T < 2 (T = {self.period:g} s: D < {2 / self.period:g} 1/s)")
        self.torque_limit: FloatArray | None = None
        if torque_limit is not None:
            tl = np.broadcast_to(np.asarray(torque_limit, dtype=float), (self.nv,)).copy()
            if not np.all(tl > 0):
                raise ParameterError("torque_limit", tl.tolist(), "tau_max > 0 per joint [N m]")
            self.torque_limit = tl
        if rate_limit is not None and math.isinf(rate_limit):
            rate_limit = None
        if rate_limit is not None and not rate_limit > 0:
            raise ParameterError("rate_limit", rate_limit, "rho > 0 [N m/s] (inf or none: off)")
        self.rate_limit = None if rate_limit is None else float(rate_limit)
        self._lws: _LimitWorkspace | None = None

    # ------------------------------------------------------------------------------------
    def channel_specs(self, n_u: int | None = None, command_unit: str = "") -> dict[str, ChannelSpec]:
        specs = super().channel_specs(n_u, command_unit)
        for lim in self.limits:
            specs.update(lim.channel_specs())
        specs["n_limits_active"] = ChannelSpec("1", "number of active limits")
        specs["rank_loss_limits"] = ChannelSpec("1", "directions lost by the limit level")
        specs["n_torque_bound"] = ChannelSpec("1", "joints held at a torque bound (effort or rate)")
        for lv in self.levels:
            specs[f"limit_loss_{lv.name}"] = ChannelSpec(
                "(sigma)/s", f"|J P (tau - tau_free)| of level '{lv.name}': what the limits and "
                "torque bounds took from it")
        return specs

    def reset(self, measurement: Measurement, tau_init: ArrayLike | None = None) -> None:
        super().reset(measurement, tau_init)
        self._lws = _LimitWorkspace([lim.new_state() for lim in self.limits],
                                    [False] * len(self.limits))

    def box(self, tau_prev: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """The torque box [lo, hi] (nv,) of this step (module docstring)."""
        inf = np.full(self.nv, np.inf)
        lo, hi = -inf, inf.copy()
        if self.torque_limit is not None:
            lo, hi = -self.torque_limit, self.torque_limit.copy()
        if self.rate_limit is not None:
            step = self.rate_limit * dt * (1.0 - RATE_TOL)
            rlo, rhi = tau_prev - step, tau_prev + step
            # outside the effort box already (a start beyond it): move toward it at the rate
            lo2 = np.minimum(np.maximum(lo, rlo), rhi)
            hi2 = np.maximum(np.minimum(hi, rhi), rlo)
            lo, hi = lo2, hi2
        return lo, hi

    def _limit_rows(
        self, ctx: Context, ms: ModelState, joint: dict[Any, Any], tau_free: FloatArray,
        Js: list[FloatArray], targets: list[FloatArray], channels: dict[str, float],
        box: tuple[FloatArray, FloatArray],
    ) -> tuple[list[FloatArray], list[FloatArray]]:
        """Evaluate every limit, apply the mode rule; the active rows' J and targets. The
        limits are stacked into one set of level terms, so the estimator gives their d at once.
        The pushes are those of the motion the box lets through (``box``: this step's [lo, hi]):
        a motion the rate limit does not allow cannot release a limit or keep it released."""
        lws = self._lws
        if lws is None:
            raise RuntimeError("call reset() before step()")
        lws.rows = None
        if not self.limits:
            return [], []
        ws = self.workspace
        dt = float(ctx.dt) if ctx.dt is not None else float(self.period or 0.0)
        evs = [lim.evaluate(ctx, st) for lim, st in zip(self.limits, lws.states)]
        sigma = np.array([float(ev.sigma[0]) for ev in evs])
        J = np.vstack([ev.J for ev in evs])
        drift = np.array([float(ev.drift[0]) for ev in evs])
        JP = J @ ms.P
        lt = LevelTerms(sigma, None, JP, drift, J @ ms.a0, JP @ ms.n)
        d, _ = self.estimator.level_disturbance(-1, lt, ws.est_state, joint, ws.tau_prev, dt)
        Dl = np.array([lim.D for lim in self.limits])

        lo, hi = box

        tgt = -d - Dl * sigma

        def push_of(active: list[int]) -> FloatArray:
            """push = sigma' + D sigma of every limit under the motion with ``active`` on top
            (in their priority groups), inside the torque box."""
            if not active and np.all(tau_free <= hi) and np.all(tau_free >= lo):
                tau = tau_free
            else:
                gJ, gT = self.limit_levels(active, J, tgt)
                tau = solve_bounded(ms.P, gJ + list(Js), gT + list(targets), lo, hi,
                                    tau_ref=ws.tau_prev, rank_tol=self.rank_tol,
                                    damping=self.damping).solution.tau
            return np.asarray(JP @ tau + d + Dl * sigma)

        # released limits: pressed by the motion with the active ones; active limits: released
        # when the motion without them (the others kept) moves away (checked only when the free
        # motion already does)
        was = [i for i, a in enumerate(lws.active) if a]
        push_free = push_of([])
        push_now = push_of(was) if was else push_free
        push = np.where(np.array(lws.active, dtype=bool), push_free, push_now)
        for i in was:
            if push_free[i] <= -self.limits[i].delta and len(was) > 1:
                push[i] = push_of([a for a in was if a != i])[i]
        for i, (lim, st, ev) in enumerate(zip(self.limits, lws.states, evs)):
            lws.active[i] = lim.update_mode(st, float(push[i]))
            channels.update(ev.channels)
            channels[f"active_{lim.name}"] = float(lws.active[i])
        lws.rows = (J, tgt)
        return self.limit_levels([i for i, a in enumerate(lws.active) if a], J, tgt)

    def _set_aside(self, P: FloatArray, bounded: BoundedSolution, ng: int, Js: list[FloatArray],
                   targets: list[FloatArray], box: tuple[FloatArray, FloatArray]
                   ) -> tuple[BoundedSolution, int]:
        """Where a limit level lost directions, the active limits whose push under the solved
        motion (J P tau - target = sigma' + D sigma) is at most -delta -- moved away from their
        bound faster than their own law, the release condition of the mode rule -- are set aside
        for this step and the hierarchy is solved again without them, so the rows that press get
        the directions back; kept only if no row set aside then presses (push <= 0). A limit is
        an inequality: a row moving away needs no equality. Their modes are unchanged."""
        lws = self._lws
        if lws is None or lws.rows is None or ng == 0:
            return bounded, ng
        if sum(ls.rank_loss for ls in bounded.solution.levels[:ng]) == 0:
            return bounded, ng
        J, tgt = lws.rows
        JP = J @ P
        act = [i for i, a in enumerate(lws.active) if a]
        push = JP @ bounded.solution.tau - tgt
        aside = [i for i in act if push[i] <= -self.limits[i].delta]
        if not aside:
            return bounded, ng
        gJ, gT = self.limit_levels([i for i in act if i not in aside], J, tgt)
        ws = self.workspace
        again = solve_bounded(P, gJ + list(Js), gT + list(targets), box[0], box[1],
                              tau_ref=ws.tau_prev, rank_tol=self.rank_tol, damping=self.damping)
        push2 = JP @ again.solution.tau - tgt
        if any(push2[i] > 0.0 for i in aside):
            return bounded, ng
        return again, len(gJ)

    def limit_levels(self, active: Sequence[int], J: FloatArray, target: FloatArray
                     ) -> tuple[list[FloatArray], list[FloatArray]]:
        """The levels of the active limits ``active`` (indices), highest priority first: one
        level per priority group that has an active limit (``UnilateralLimit.priority``: 0 the
        planes and distances, 1 the joint positions, 2 the joint velocities), its rows in the
        limits' order. J (n, nv) and target (n,): every limit's row and sigma' target."""
        gJ: list[FloatArray] = []
        gT: list[FloatArray] = []
        for g in sorted({self.limits[i].priority for i in active}):
            idx = [i for i in active if self.limits[i].priority == g]
            gJ.append(J[idx])
            gT.append(np.asarray(target[idx], dtype=float))
        return gJ, gT

    def _solve_step(
        self, ctx: Context, ws: Any, joint: dict[Any, Any], sigmas: list[FloatArray],
        Js: list[FloatArray], ds: list[FloatArray], channels: dict[str, float],
    ) -> HierarchySolution:
        ms = ctx.model
        targets = [-d - law.psi(s, st)
                   for d, law, s, st in zip(ds, self.laws, sigmas, ws.law_states)]
        free = solve_hierarchy(ms.P, Js, targets, rank_tol=self.rank_tol,
                               damping=self.damping, projector=False)
        lo, hi = self.box(ws.tau_prev, float(ctx.dt or self.period or 0.0))
        gJ, gT = self._limit_rows(ctx, ms, joint, free.tau, Js, targets, channels, (lo, hi))
        ng = len(gJ)
        n_lim = sum(Jg.shape[0] for Jg in gJ)
        if self.priority == "weighted":
            w = (self.weights[:1] if ng else []) + self.weights[1:]
            allJ = ([np.vstack(gJ)] if ng else []) + list(Js)
            allT = ([np.concatenate(gT)] if ng else []) + list(targets)
            bounded = solve_weighted(ms.P, allJ, allT, w, lo, hi)
            ng = min(ng, 1)
        elif n_lim == 0 and np.all(free.tau <= hi) and np.all(free.tau >= lo):
            bounded = BoundedSolution(free)
        else:
            bounded = solve_bounded(ms.P, gJ + list(Js), gT + list(targets), lo, hi,
                                    tau_ref=ws.tau_prev, rank_tol=self.rank_tol,
                                    damping=self.damping)
            bounded, ng = self._set_aside(ms.P, bounded, ng, Js, targets, (lo, hi))
        sol = bounded.solution
        levels = sol.levels[ng:]
        channels["n_limits_active"] = float(n_lim)
        channels["rank_loss_limits"] = float(sum(ls.rank_loss for ls in sol.levels[:ng]))
        channels["n_torque_bound"] = float(len(bounded.fixed))
        dtau = sol.tau - free.tau
        for lv, J in zip(self.levels, Js):
            channels[f"limit_loss_{lv.name}"] = float(np.linalg.norm(J @ (ms.P @ dtau)))
        return HierarchySolution(sol.tau, list(levels), None)
