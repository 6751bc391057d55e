"""A physically constrained multibody world: the five-bar closed by Lagrange multipliers.

State y = [q, v] (nq = nv = 4). With the loop closure phi(q) = 0 (m = 2), J_phi = dphi/dq and
h = b + g + tau_f (friction), the true dynamics are eqs. (14)-(16), corrected (physics notes §E.1):

    lambda = -L [ J_phi M^-1 (tau - h) + gamma ]                                       (15)
    M q''  = N_phi^T (tau - h) - J_phi^T L gamma      (<=> M q'' + h = tau + J_phi^T lambda)  (16)

    L = (J_phi M^-1 J_phi^T)^-1,  N_phi^T = I - J_phi^T L J_phi M^-1,
    gamma = J_phi' v + 2 w_b J_phi v + w_b^2 phi                      (Baumgarte stabilization)

With gamma = J_phi' v these are the paper's (15)-(16): phi'' = 0 exactly. The Baumgarte terms
make the constraint error obey phi'' + 2 w_b phi' + w_b^2 phi = 0 (critically damped), so the
integration error cannot accumulate as drift. Optionally (``projection=True``) each integration
step ends with a mass-weighted projection onto the constraint manifold when the residual exceeds
its tolerance: q <- q - J~_phi phi (Newton, up to 5 iterations) and v <- N_phi v, with
J~_phi = M^-1 J_phi^T L. The residual phi is recorded as the channel ``phi`` [m].

Multiplier sign: lambda (m,) [N] is the force that chain 2 exerts on the tip of chain 1 at the
common handle joint, in world x-y axes (chain 2 receives -lambda).

Actuation: on the closed chain only the base joints are actuated; the command is u = tau_a
(n_a,) [N m] and tau = S_a^T u. On the open chain (``closed=False``, the virtual-constraint test
of §E.5) every joint is actuated and u = tau (nv,).

External handle force (for the bilateral master): ``handle_force(t, p, p_dot) -> F`` (2,) [N],
a callable of time [s], handle position p (2,) [m] and velocity p' (2,) [m/s] in world axes
(an operator model such as F_h = C_h (x_h - p) + B_h (x_h' - p')). It enters as J_P^T F.
It may be given at construction or assigned to the attribute ``handle_force`` before a run.

Multipliers depend on the command, which is not part of the state: the world keeps a log of the
commands it was integrated with (the held command of each ZOH interval, or each call of
``derivative`` in a continuous-time run) and ``signals`` evaluates lambda with the command in
force at each instant (right-continuous: at a control instant, the command that starts there).
Where no command was logged (before any integration) the command is taken as zero.

Compiled integrator: the engine may install one as :attr:`compiled_dynamics`
(``slidingmodes.engine.constrained``: Pinocchio once per evaluation, the rest compiled; the same
values to rounding); ``integrate(..., compiled=True)`` and ``signals`` then run it. This module
stays the definition: ``compiled=False``, or no installed integrator, runs the code below.

Faults: a non-finite acceleration (a singular loop closure, a non-finite command or handle
force) stops the run with :class:`~slidingmodes.errors.ModelError` naming the time and state.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import ModelState
from ..core.types import ChannelSpec, FloatArray
from ..errors import ModelError, ParameterError
from ..plants.five_bar import (
    ConstrainedRigidBodyModel,
    ConstraintTerms,
    FiveBarPlant,
    PlanarFramePosition,
    constraint_terms,
)
from .world import World

HandleForce = Callable[[float, FloatArray, FloatArray], ArrayLike]


def constrained_dynamics(
    M: FloatArray, h: FloatArray, tau: FloatArray, J: FloatArray, gamma: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """q'' (nv,) and lambda (m,) of eqs. (15)-(16), corrected (physics notes §E.1).

    Args:
        M: inertia (nv, nv). h: b + g (+ friction) (nv,). tau: applied generalized force (nv,).
        J: constraint Jacobian J_phi (m, nv). gamma: J_phi' v, plus any stabilization (m,).
    """
    Minv = np.linalg.inv(M)
    MiJt = Minv @ J.T
    L = np.linalg.inv(J @ MiJt)
    f = tau - h
    lam = -L @ (J @ (Minv @ f) + gamma)  # (15)
    NT = np.eye(M.shape[0]) - J.T @ (L @ MiJt.T)  # N_phi^T = I - J^T L J M^-1
    qdd = Minv @ (NT @ f - J.T @ (L @ gamma))  # (16)
    return qdd, lam


class ConstrainedWorld(World):
    """The five-bar world (module docstring).

    Args:
        plant: the five-bar plant (true geometry, inertias, friction, gravity, initial state).
        closed: close the loop with multipliers (True) or simulate the open 2R + 2R chain.
        baumgarte: Baumgarte rate w_b [1/s] (0 disables the stabilization).
        projection: project onto phi = 0, J_phi v = 0 after each integration step whenever the
            residual exceeds ``projection_tol`` (closed chain only).
        projection_tol: residual threshold of the projection [m] (velocity: [m/s] per the same
            number times 1/s).
        handle_force: optional external handle force ``(t, p, p_dot) -> F`` [N] (see module
            docstring).
        handle_frame: frame where the handle force acts and whose position is ``p_handle``.
    """

    def __init__(
        self,
        plant: FiveBarPlant,
        *,
        closed: bool = True,
        baumgarte: float = 50.0,
        projection: bool = False,
        projection_tol: float = 1e-12,
        handle_force: HandleForce | None = None,
        handle_frame: str = "handle",
    ) -> None:
        if not isinstance(plant, FiveBarPlant):
            raise ParameterError("plant", type(plant).__name__, "a FiveBarPlant")
        if not (baumgarte >= 0) or not math.isfinite(baumgarte):
            raise ParameterError("baumgarte", baumgarte, "a Baumgarte rate w_b >= 0 [1/s]")
        if not (projection_tol > 0):
            raise ParameterError("projection_tol", projection_tol, "a tolerance > 0 [m]")
        if handle_force is not None and not callable(handle_force):
            raise ParameterError("handle_force", type(handle_force).__name__,
                                 "a callable (t, p, p_dot) -> F [N], or None")
        self.plant = plant
        # the world's own exact model (own Pinocchio data: nobody else evaluates it)
        self.model = ConstrainedRigidBodyModel(plant.pin_model)
        self.nv = plant.nv
        self.closed = bool(closed)
        self.baumgarte = float(baumgarte)
        self.projection = bool(projection) and self.closed
        self.projection_tol = float(projection_tol)
        self.handle_force = handle_force
        self.handle = PlanarFramePosition(self.model, handle_frame)
        self.actuated = tuple(plant.actuated) if self.closed else tuple(range(self.nv))
        self.n_u = len(self.actuated)
        self._act_idx = np.asarray(self.actuated, dtype=int)
        self.n_state = 2 * self.nv
        self.m = self.model.m
        self._eps = 1e-12
        self._log_t: list[float] = []
        self._log_u: list[FloatArray] = []
        self.projections = 0  # number of projections applied in the current run
        self._key: tuple[bytes, bytes] | None = None
        self._ms: ModelState | None = None
        #: the engine's compiled integrator (module docstring), None: the code below runs
        self.compiled_dynamics: Any = None

    # -- state ----------------------------------------------------------------------------
    def initial_state(self) -> FloatArray:
        """y(0) = [q0, v0] of the plant; also clears the command log."""
        q0, v0, _ = self.plant.initial_state()
        self._log_t.clear()
        self._log_u.clear()
        self.projections = 0
        return np.concatenate([q0, v0])

    # -- physics --------------------------------------------------------------------------
    def _tau(self, u: FloatArray) -> FloatArray:
        tau = np.zeros(self.nv)
        tau[self._act_idx] = u
        return tau

    def _evaluate(self, t: float, y: FloatArray, u: FloatArray, *, full: bool = True
                  ) -> dict[str, Any]:
        """Every quantity at one instant; ``full=False`` skips what q'' does not need."""
        q = y[: self.nv]
        v = y[self.nv :]
        ms = self._state(q, v)
        ct: ConstraintTerms = constraint_terms(ms)
        Minv = ms.cache["Minv"]
        f = self._tau(u) - ms.n - self.plant.friction(v)  # tau - h
        out: dict[str, Any] = {"ms": ms, "ct": ct}
        if full or self.handle_force is not None:
            hp = self.handle.at(ms)
            p, pdot = hp.x, hp.J @ v
            F = np.zeros(2)
            if self.handle_force is not None:
                F = np.asarray(self.handle_force(t, p, pdot), dtype=float).reshape(2)
                f = f + hp.J.T @ F
            out.update(p=p, pdot=pdot, F=F)
        if self.closed:
            w = self.baumgarte
            gamma = ct.Jdot_v + 2.0 * w * (ct.J @ v) + w * w * ct.phi
            lam = -ct.L @ (ct.J @ (Minv @ f) + gamma)  # eq. (15) with stabilization
            qdd = Minv @ (f + ct.J.T @ lam)  # eq. (16) (same q'' as its projected form)
        else:
            lam = np.zeros(self.m)
            qdd = Minv @ f
        if not np.all(np.isfinite(qdd)):
            raise ModelError(
                f"the five-bar's dynamics are singular or not finite at t = {t:.6g} s, "
                f"q = {np.round(q, 6).tolist()} rad, v = {np.round(v, 6).tolist()} rad/s "
                "(a loop-closure singularity, or a non-finite command or handle force)"
            )
        out.update(qdd=qdd, lam=lam)
        return out

    def _state(self, q: FloatArray, v: FloatArray) -> ModelState:
        """The true model at (q, v); the last evaluation is reused for the same state (the
        continuous-time simulator asks for the signals and then the derivative of one state).
        Only this method evaluates the world's model, so its Pinocchio data always belongs to
        the cached state."""
        key = (q.tobytes(), v.tobytes())
        if key != self._key or self._ms is None:
            self._ms = self.model.evaluate(np.array(q, dtype=float), np.array(v, dtype=float))
            self._key = key
        return self._ms

    def _rhs(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        qdd = self._evaluate(t, y, u, full=False)["qdd"]
        return np.concatenate([y[self.nv :], qdd])

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        """y' = [v, q''] for the command u (logged for the multiplier signal)."""
        self._log(t, u)
        return self._rhs(t, y, u)

    def project(self, y: FloatArray) -> FloatArray:
        """Mass-weighted projection onto phi(q) = 0 and J_phi v = 0 (closed chain).

        Applied only when |phi| or |J_phi v| / w exceeds ``projection_tol`` (w = max(w_b, 1)
        [1/s]); counts the projections in :attr:`projections`.
        """
        q = y[: self.nv].copy()
        v = y[self.nv :].copy()
        ct = constraint_terms(self._state(q, v))
        scale = max(self.baumgarte, 1.0)
        tol = self.projection_tol
        if np.max(np.abs(ct.phi)) <= tol and np.max(np.abs(ct.J @ v)) <= tol * scale:
            return y
        for _ in range(5):
            if np.max(np.abs(ct.phi)) <= 1e-3 * tol:
                break
            q = q - ct.Jt @ ct.phi
            ct = constraint_terms(self._state(q, v))
        v = ct.N @ v
        self.projections += 1
        return np.concatenate([q, v])

    def integrate(
        self,
        y: FloatArray,
        t: float,
        u: FloatArray,
        h: float,
        n: int,
        record: FloatArray | None = None,
        *,
        compiled: bool = True,
    ) -> FloatArray:
        """n RK4 steps of size h with u held (ZOH), each followed by the optional projection.
        ``compiled``: run the installed :attr:`compiled_dynamics` if there is one."""
        self._log(t, u)
        if compiled and self.compiled_dynamics is not None:
            return self.compiled_dynamics.integrate(y, t, u, h, n, record)
        y = np.array(y, dtype=float)
        f = self._rhs
        for i in range(n):
            k1 = f(t, y, u)
            k2 = f(t + 0.5 * h, y + 0.5 * h * k1, u)
            k3 = f(t + 0.5 * h, y + 0.5 * h * k2, u)
            k4 = f(t + h, y + h * k3, u)
            y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if self.projection:
                y = self.project(y)
            t = t + h
            if record is not None:
                record[i] = y
        return y

    # -- command log --------------------------------------------------------------------------
    def _log(self, t: float, u: FloatArray) -> None:
        ua = np.array(u, dtype=float).reshape(-1)
        ts = self._log_t
        if ts:
            eps = self._eps * max(1.0, abs(t))
            last = ts[-1]
            if t < last - eps:  # a new pass over earlier times: drop the later entries
                i = bisect.bisect_left(ts, t - eps)
                del ts[i:]
                del self._log_u[i:]
            elif abs(t - last) <= eps:
                self._log_u[-1] = ua
                return
            elif np.array_equal(ua, self._log_u[-1]):
                return
        ts.append(float(t))
        self._log_u.append(ua)

    def command_at(self, t: float) -> FloatArray:
        """The command in force at time t [s] (zeros if none was logged)."""
        i = bisect.bisect_right(self._log_t, t + self._eps * max(1.0, abs(t))) - 1
        if i < 0:
            return np.zeros(self.n_u)
        return self._log_u[i]

    # -- signals ----------------------------------------------------------------------------
    def _instant(self, t: float, y: FloatArray, u: FloatArray) -> dict[str, FloatArray]:
        ev = self._evaluate(t, y, u)
        v = y[self.nv :]
        ms = ev["ms"]
        return {
            "q": y[: self.nv].copy(),
            "v": v.copy(),
            "lambda": ev["lam"],
            "phi": ev["ct"].phi.copy(),
            "p_handle": ev["p"].copy(),
            "v_handle": ev["pdot"],
            "F_h": ev["F"],
            "kinetic_energy": np.array([0.5 * float(v @ ms.M @ v)]),
        }

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        """True signals at one instant; lambda with the latest logged command."""
        u = self._log_u[-1] if self._log_u else np.zeros(self.n_u)
        if self.compiled_dynamics is not None:
            return self.compiled_dynamics.sample(t, y, u)
        return self._instant(t, y, u)

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        Y = np.atleast_2d(np.asarray(Y, dtype=float))
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if Y.shape[0] == 0:
            shapes = {"q": self.nv, "v": self.nv, "lambda": self.m, "phi": self.m,
                      "p_handle": 2, "v_handle": 2, "F_h": 2}
            empty: dict[str, FloatArray] = {k: np.zeros((0, n)) for k, n in shapes.items()}
            empty["kinetic_energy"] = np.zeros(0)
            return empty
        if self.compiled_dynamics is not None:
            return self.compiled_dynamics.signals(tt, Y)
        rows = [self._instant(float(ti), yi, self.command_at(float(ti))) for ti, yi in zip(tt, Y)]
        out = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        out["kinetic_energy"] = out["kinetic_energy"][:, 0]
        return out

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs = dict(self.plant.signal_specs())
        for i, ax in enumerate("xy"):
            specs[f"lambda_{i}"] = ChannelSpec(
                "N", f"constraint force lambda_{ax} of chain 2 on the tip of chain 1 (world {ax})"
            )
            specs[f"phi_{i}"] = ChannelSpec(
                "m", f"loop-closure residual phi_{ax} = tip_1 - tip_2 (world {ax})"
            )
            specs[f"p_handle_{i}"] = ChannelSpec("m", f"handle position {ax} (true)")
            specs[f"v_handle_{i}"] = ChannelSpec("m/s", f"handle velocity {ax} (true)")
            specs[f"F_h_{i}"] = ChannelSpec("N", f"external handle force {ax} (operator)")
        specs["kinetic_energy"] = ChannelSpec("J", "kinetic energy v^T M v / 2")
        return specs
