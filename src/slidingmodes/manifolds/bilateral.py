"""Bilateral coupling manifolds (Sec. III-E, eqs. (39)-(41); physics notes D.2).

The master and slave are one compound plant with generalized coordinates q (e.g. [x_m, x_s],
x positive toward the environment for both) and M = diag(m_m, m_s). The transparency objectives
are ordinary manifolds on it, stacked in ONE controller level:

* position  ``zeta_x = x_m - alpha x_s -> 0``:  sigma_x = C_x zeta_x + zeta_x'
  (:class:`PositionCoupling`, any row ``a``: zeta = a . q);
* force     ``zeta_F = F_h - beta F_e -> 0``, set at the acceleration level (modal, physics notes
  D.2):  sigma_F = (x_m' + gamma x_s') - K_F Integral(F_h - beta F_e - B_v x_m') dt
  (:class:`ForceCoupling`). The integral is the manifold's state; F_h (operator on the master)
  and F_e (slave on the environment) are the measured signals ``ctx.signals["F_h"]``,
  ``ctx.signals["F_e"]``.

sigma' = A diag(1/m_m, 1/m_s) [f_m; f_s] + d with the modal matrix A = [[1, -alpha], [1, gamma]],
det A = alpha + gamma. The controller's hierarchy solves (J P J^T) f = target with J = A, i.e.
q'' = A^-1 target: exactly the 2x2 modal map of physics notes D.2 (:func:`modal_map`)

    f_m / m_m = (gamma f_x + alpha f_F) / (alpha + gamma),   f_s / m_s = (f_F - f_x) / (alpha + gamma).

On sigma = 0: zeta_x'' + (C_x + D_x) zeta_x' + C_x D_x zeta_x = p_x (the slave follows x_m/alpha)
and (1 + gamma/alpha) x_m'' = K_F (F_h - beta F_e - B_v x_m'), i.e. F_h = beta F_e + M_v x_m'' +
B_v x_m' with the virtual tool mass M_v = (1 + gamma/alpha)/K_F and damping B_v.

The paper's printed force manifold (40), ``sigma_F = Z_m x_m + beta F_e = C_m x_m + Q_m x_m' +
beta F_e`` (:class:`LiteralForceManifold`) is kept for comparison. It treats Z_m x_m as the
operator's force, which holds only if the operator's hand rests at x = 0: enforced, it pins the
master at C_m x_m + Q_m x_m' = -beta F_e, so in free motion the operator cannot move the master
(physics notes D.1). It fails; docs/bilateral.md has the measured numbers.

Design rules (physics notes D.2), checked before a run by :func:`check_design`:

* M_v > the nominal master mass (M_v = 0.2 kg with a 0.3 kg master is unstable, 0.3 kg
  marginal: measured 2.5 um RMS e_x in free motion against 0.09 um at 1 kg);
* B_v + B_h > (C_h + beta k_e / alpha) tau_delay, tau_delay ~ 1.5 T (+ the link round trip):
  a margin, not a hard bound; violated, it is a :class:`DesignRuleWarning` (the delay sweep
  runs such cases on purpose).

Whether the sampled loops are stable -- the reaching gains D_x, D_F with velocities from
differences of averaged positions, a nominal mass above the true one, the observer bandwidth,
the link delay -- is not a rule of thumb here: it is the linearized sampled closed loop of the
whole scenario (:mod:`slidingmodes.linearize`, which ``slidingmodes run`` checks first; an earlier
modal double-integrator model of that loop ignored the coupling of the modes through the master's
mass error and put the 1-DOF pair's limit at m_n / m = 1.62 where the simulation's is 1.45-1.5).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ModelError, ParameterError, SlidingModesWarning
from .base import Manifold, ManifoldEval

MANIFOLD_KINDS = ("consistent", "literal")

#: suffix of the running integral of a measured signal, T sum_{i<=k} F(i) [N s] (see
#: :class:`ForceCoupling`)
INTEGRAL_SUFFIX = "@integral"


class DesignRuleWarning(SlidingModesWarning):
    """A bilateral design margin (physics notes D.2) is not met; the run may oscillate."""


def _positive(name: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
    ok = value >= 0 if allow_zero else value > 0
    if not ok or not math.isfinite(value):
        sym = ">=" if allow_zero else ">"
        raise ParameterError(name, value, f"{name} {sym} 0 [{unit}]")
    return float(value)


def _row(row: ArrayLike, name: str) -> FloatArray:
    r = np.atleast_1d(np.asarray(row, dtype=float)).ravel()
    if r.size == 0 or not np.all(np.isfinite(r)) or not np.any(r != 0):
        raise ParameterError(name, np.asarray(row).tolist(), "a finite, nonzero row over q")
    return r


def _scalar(ctx: Context, name: str) -> float:
    try:
        val = ctx.signals[name]
    except KeyError:
        raise ModelError(
            f"the force coupling needs the measured signal '{name}'; the measurement has "
            f"{sorted(ctx.signals)}"
        ) from None
    return float(np.asarray(val).ravel()[0])


# ---------------------------------------------------------------------------------------------
# manifolds
class Coordinate:
    """A scalar coordinate of the compound plant: c(q) = a . q + w . (x(q) - x_0).

    ``a`` acts on the generalized coordinates directly (linear axes: x_m, x_s); the optional
    task term reads a :class:`~slidingmodes.manifolds.tracking.TaskMap` x(q) (the five-bar
    master's handle point). Its velocity is c' = J v with J = a + w J_x and its acceleration
    c'' = J q'' + w . (J_x' v).

    Args:
        row: a, shape (nv,) (zeros where only the task term counts).
        task: a task map x(q) (k-dimensional) or None.
        task_row: w, shape (k,), required with ``task``.
        offset: x_0, shape (k,) [unit of x] (the handle's home point), default zeros.
    """

    def __init__(self, row: ArrayLike, task: TaskMap | None = None,
                 task_row: ArrayLike | None = None, offset: ArrayLike | None = None) -> None:
        self.row = np.atleast_1d(np.asarray(row, dtype=float)).ravel()
        if not np.all(np.isfinite(self.row)):
            raise ParameterError("row", self.row.tolist(), "finite coefficients over q")
        self.task = task
        if task is not None:
            if task_row is None:
                raise ParameterError("task_row", None, f"{task.dim} weights of the task map")
            w = np.atleast_1d(np.asarray(task_row, dtype=float)).ravel()
            if w.size != task.dim or not np.all(np.isfinite(w)):
                raise ParameterError("task_row", w.tolist(), f"{task.dim} finite weights")
            self.task_row = w
            self.offset = (np.zeros(task.dim) if offset is None
                           else np.asarray(offset, dtype=float).reshape(task.dim))
        elif not np.any(self.row != 0):
            raise ParameterError("row", self.row.tolist(), "a nonzero row over q (or a task)")

    def at(self, ctx: Context) -> tuple[float, FloatArray, float]:
        """(c, J (1, nv), J' v) at the sample."""
        c = float(self.row @ ctx.q)
        J = self.row[None, :]
        jdv = 0.0
        if self.task is not None:
            te = self.task.compute(ctx)
            c += float(self.task_row @ (te.x - self.offset))
            J = J + (self.task_row @ te.J)[None, :]
            jdv = float(self.task_row @ te.Jdot_v)
        return c, J, jdv


def _coordinate(x: Coordinate | ArrayLike, name: str) -> Coordinate:
    if isinstance(x, Coordinate):
        return x
    r = _row(x, name)
    return Coordinate(r)


class PositionCoupling(Manifold):
    """sigma = C zeta + zeta', zeta = c(q) (a position coupling between devices, eq. (40) S_x).

    For the pair, c = a . q with a = [1, -alpha] gives zeta_x = x_m - alpha x_s (master units);
    for the x-y master, c = (P_k(q) - P_k,0) - alpha x_s,k (a :class:`Coordinate` with the
    handle task). sigma' = J q'' + C zeta' + J' v.

    Args:
        coordinate: a row a, shape (nv,), or a :class:`Coordinate`.
        C: slope C_x [1/s] > 0 (physics notes D.3: 20).
        name: channel suffix: records ``zeta_<name>`` [m].
    """

    def __init__(self, coordinate: Coordinate | ArrayLike, C: float, *, name: str = "x") -> None:
        self.coord = _coordinate(coordinate, "row")
        self.C = _positive("C_x", C, "1/s")
        self.name = name
        self.dim = 1

    @property
    def row(self) -> FloatArray:
        return self.coord.row

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        zeta, J, jdv = self.coord.at(ctx)
        zdot = float(J[0] @ ctx.v)
        sigma = self.C * zeta + zdot
        return ManifoldEval(
            np.array([sigma]), J, np.array([self.C * zdot + jdv]),
            channels={f"zeta_{self.name}": zeta},
        )

    def channel_specs(self) -> dict[str, ChannelSpec]:
        return {f"zeta_{self.name}": ChannelSpec("m", "position coupling a.q (measured)")}


@dataclass
class _ForceState:
    integral: float = 0.0
    q0: float = 0.0


class ForceCoupling(Manifold):
    """sigma = c(v) - K_F [ Integral( sum_j b_j F_j ) dt - B_v (m(q) - m(q(0))) ]  (notes D.2).

    c(v) = J_c v is the velocity of a :class:`Coordinate` (pair: x_m' + gamma x_s'), m(q) the
    damped master coordinate (pair: x_m; x-y: the handle's P_k). The integral of B_v m' is
    written exactly as B_v (m(q) - m(q(0))). The force integral is the manifold's state,
    accumulated at each sample with the control period (rectangle rule on the measured forces,
    which the sensors already average over the period): I_k = I_{k-1} + T sum_j b_j F_j(k).
    On sigma = 0: c'' = K_F (sum_j b_j F_j - B_v m'). sigma' = J_c q'' + J_c' v - K_F (I' - B_v m').

    Split over a delayed link, the master side and the slave side each evaluate this manifold,
    and each sees the remote force d samples late: integrating their freshest views, the two
    integrals would differ by about d T (F_h + beta F_e) for ever, which the modal map turns
    into a static position error (measured: 120 um at 1 ms delay), and every lost packet would
    add to the difference. So when the measurement carries running integrals
    ``<signal>@integral`` (kept by the side that measures the force, sent over the link, and
    used by both sides with the same delay, which :func:`~slidingmodes.sim.link.simulate_sites`
    provides), I_k = sum_j b_j (their values): both sides then integrate the same samples, and a
    lost packet only delays the integral (the next one carries the whole sum). The drift uses
    (I_k - I_{k-1}) / T, which without a link is sum_j b_j F_j(k).

    Args:
        velocity: c, a row (nv,) (pair: [1, gamma]) or a :class:`Coordinate`.
        forces: (signal name, coefficient b_j) pairs (pair: ("F_h", 1), ("F_e", -beta)).
        K_F: force gain [1/kg] > 0 (pair: (1 + gamma/alpha) / M_v).
        B_v: virtual tool damping [N s/m] >= 0, acting on the coordinate ``damped``.
        damped: the damped master coordinate: an index into q (the master) or a
            :class:`Coordinate`.
        name: records ``zeta_<name>`` = sum_j b_j F_j [N] (the measured force error).
    """

    def __init__(
        self,
        velocity: Coordinate | ArrayLike,
        forces: Sequence[tuple[str, float]],
        K_F: float,
        B_v: float,
        damped: Coordinate | int,
        *,
        name: str = "F",
    ) -> None:
        self.velocity = _coordinate(velocity, "velocity_row")
        if not forces:
            raise ParameterError("forces", [], "at least one (signal, coefficient) pair")
        self.forces = [(str(s), float(c)) for s, c in forces]
        self.K_F = _positive("K_F", K_F, "1/kg")
        self.B_v = _positive("B_v", B_v, "N s/m", allow_zero=True)
        if isinstance(damped, Coordinate):
            self.damped = damped
        else:
            nv = self.velocity.row.size
            if not (0 <= int(damped) < nv):
                raise ParameterError("damped_index", damped, f"an index in [0, {nv})")
            e = np.zeros(nv)
            e[int(damped)] = 1.0
            self.damped = Coordinate(e)
        self.name = name
        self.dim = 1

    @property
    def row(self) -> FloatArray:
        return self.velocity.row

    def new_state(self) -> _ForceState:
        return _ForceState()

    def reset(self, ctx: Context, state: Any) -> None:
        state.integral = 0.0
        state.q0 = self.damped.at(ctx)[0]

    def force_error(self, ctx: Context) -> float:
        """sum_j b_j F_j of the measured forces [N]."""
        return sum(c * _scalar(ctx, s) for s, c in self.forces)

    def _integral(self, ctx: Context, state: Any, eF: float, dt: float) -> float:
        sig = ctx.signals
        keys = [s + INTEGRAL_SUFFIX for s, _ in self.forces]
        if all(k in sig for k in keys):
            return sum(c * _scalar(ctx, k) for k, (_, c) in zip(keys, self.forces))
        return float(state.integral + dt * eF)

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        if ctx.dt is None:
            raise ModelError("ForceCoupling integrates the measured forces: it needs a sampled "
                             "controller (period T)")
        eF = self.force_error(ctx)
        integral = self._integral(ctx, state, eF, ctx.dt)
        rate = (integral - state.integral) / ctx.dt
        state.integral = integral
        _, Jc, jdv = self.velocity.at(ctx)
        m, Jm, _ = self.damped.at(ctx)
        sigma = float(Jc[0] @ ctx.v) - self.K_F * (integral - self.B_v * (m - state.q0))
        drift = jdv - self.K_F * (rate - self.B_v * float(Jm[0] @ ctx.v))
        return ManifoldEval(np.array([sigma]), Jc, np.array([drift]),
                            channels={f"zeta_{self.name}": eF})

    def channel_specs(self) -> dict[str, ChannelSpec]:
        return {f"zeta_{self.name}": ChannelSpec("N", "force coupling sum_j b_j F_j (measured)")}


class LiteralForceManifold(Manifold):
    """The paper's printed force manifold (40): sigma_F = C_m x_m + Q_m x_m' + beta F_e.

    Kept to show why it fails (module docstring): its Jacobian d sigma / d v is [Q_m, 0] (it
    contains no slave force), and enforcing it pins the master. F_e' is not known and is left
    to the equivalent-control estimate.

    Args:
        C_m: [N/m] > 0 and Q_m: [N s/m] > 0, the paper's Z_m = C_m + Q_m s (5000, 25).
        beta: force scaling [1]. master_index: index of x_m in q. nv: size of v.
        env_force: name of the measured environment force signal.
    """

    def __init__(
        self, C_m: float, Q_m: float, beta: float, *, master_index: int = 0, nv: int = 2,
        env_force: str = "F_e", name: str = "F",
    ) -> None:
        self.C_m = _positive("C_m", C_m, "N/m")
        self.Q_m = _positive("Q_m", Q_m, "N s/m")
        self.beta = _positive("beta", beta, "1")
        self.i = int(master_index)
        self.J = np.zeros((1, nv))
        self.J[0, self.i] = self.Q_m
        self.env_force = env_force
        self.name = name
        self.dim = 1

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        Fe = _scalar(ctx, self.env_force)
        x = float(ctx.q[self.i])
        v = float(ctx.v[self.i])
        sigma = self.C_m * x + self.Q_m * v + self.beta * Fe
        return ManifoldEval(np.array([sigma]), self.J, np.array([self.C_m * v]),
                            channels={f"zeta_{self.name}": sigma})

    def channel_specs(self) -> dict[str, ChannelSpec]:
        return {f"zeta_{self.name}": ChannelSpec("N", "literal zeta_F = Z_m x_m + beta F_e")}


# ---------------------------------------------------------------------------------------------
# the pair
def modal_matrix(alpha: float, gamma: float) -> FloatArray:
    """A = [[1, -alpha], [1, gamma]] of sigma' = A diag(1/m_m, 1/m_s) f + d (physics notes D.2).

    Raises :class:`ParameterError` if alpha + gamma = 0 (det A = alpha + gamma: singular map).
    """
    _positive("alpha", alpha, "1")
    if not math.isfinite(gamma) or abs(alpha + gamma) <= 1e-9 * max(1.0, abs(alpha)):
        raise ParameterError(
            "gamma", gamma, f"gamma != -alpha = {-alpha:g} (det A = alpha + gamma = 0 makes the "
            "modal map singular)", hint="use gamma = alpha (common mode) or gamma = beta")
    return np.array([[1.0, -alpha], [1.0, gamma]])


def modal_map(
    f_x: float, f_F: float, alpha: float, gamma: float, m_m: float, m_s: float
) -> tuple[float, float]:
    """Master and slave forces [N] for the modal accelerations f_x, f_F [m/s^2] (explicit 2x2).

    f_m / m_m = (gamma f_x + alpha f_F)/(alpha + gamma), f_s / m_s = (f_F - f_x)/(alpha + gamma).
    """
    modal_matrix(alpha, gamma)
    s = alpha + gamma
    return m_m * (gamma * f_x + alpha * f_F) / s, m_s * (f_F - f_x) / s


def bilateral_pair(
    alpha: float,
    beta: float,
    *,
    gamma: float | None = None,
    C_x: float,
    M_v: float,
    B_v: float,
    manifold: str = "consistent",
    C_m: float = 5000.0,
    Q_m: float = 25.0,
    master_index: int = 0,
    slave_index: int = 1,
    nv: int = 2,
    signals: tuple[str, str] = ("F_h", "F_e"),
) -> list[Manifold]:
    """The pair's two manifolds [position, force], to be stacked in one level.

    Args:
        alpha: position scaling x_m / x_s [1] > 0 (paper: 20/3). beta: force scaling [1] > 0.
        gamma: slave weight of the force mode [1] (default alpha, the common mode in
            master-scaled coordinates); alpha + gamma != 0.
        C_x: position-manifold slope [1/s]. M_v: virtual tool mass [kg] > 0 (K_F =
            (1 + gamma/alpha)/M_v). B_v: virtual tool damping [N s/m] >= 0.
        manifold: ``"consistent"`` (physics notes D.2) or ``"literal"`` (the paper's (40), which
            fails; C_m [N/m], Q_m [N s/m] are its Z_m).
        master_index, slave_index, nv: where x_m and x_s sit in q.
        signals: names of the measured F_h and F_e.
    """
    _positive("alpha", alpha, "1")
    _positive("beta", beta, "1")
    g = float(alpha if gamma is None else gamma)
    modal_matrix(alpha, g)
    _positive("M_v", M_v, "kg")
    if manifold not in MANIFOLD_KINDS:
        raise ParameterError("manifold", manifold, f"one of {MANIFOLD_KINDS}")
    a = np.zeros(nv)
    a[master_index] = 1.0
    a[slave_index] = -alpha
    pos = PositionCoupling(a, C_x, name="x")
    if manifold == "literal":
        return [pos, LiteralForceManifold(C_m, Q_m, beta, master_index=master_index, nv=nv,
                                          env_force=signals[1])]
    c = np.zeros(nv)
    c[master_index] = 1.0
    c[slave_index] = g
    K_F = (1.0 + g / alpha) / M_v
    force = ForceCoupling(c, [(signals[0], 1.0), (signals[1], -beta)], K_F, B_v, master_index)
    return [pos, force]


# ---------------------------------------------------------------------------------------------
# design rules
def check_design(
    *,
    T: float,
    M_v: float,
    m_m_nominal: float,
    B_v: float,
    B_h: float,
    C_h: float,
    k_e: float,
    alpha: float,
    beta: float,
    link_delay: float = 0.0,
) -> dict[str, float]:
    """Check the design rules of the module docstring before a run.

    Raises :class:`ParameterError` for M_v <= m_m_nominal; warns (:class:`DesignRuleWarning`)
    when the damping margin B_v + B_h > (C_h + beta k_e/alpha)(1.5 T + 2 link_delay) is not met.
    Returns the margin. Whether the sampled loops are stable (the reaching gains, the mass
    error, the observer, the delay) is not judged here: that is the linearized closed loop of
    the whole scenario (``slidingmodes.linearize``, the check ``run`` makes first).
    """
    out: dict[str, float] = {}
    if M_v <= m_m_nominal:
        raise ParameterError(
            "M_v", M_v, f"M_v > the nominal master mass {m_m_nominal:.4g} kg (a virtual tool "
            "lighter than the master needs positive force feedback through the sampling delay: "
            "unstable; equal to it, marginal)")
    tau_delay = 1.5 * T + 2.0 * link_delay
    need = (C_h + beta * k_e / alpha) * tau_delay
    out["damping_margin"] = (B_v + B_h) / need if need > 0 else math.inf
    if B_v + B_h <= need:
        warnings.warn(
            f"B_v + B_h = {B_v + B_h:g} N s/m <= (C_h + beta k_e/alpha) tau_delay = {need:.4g} "
            f"N s/m (tau_delay = {tau_delay * 1e3:.3g} ms): expect contact oscillations",
            DesignRuleWarning, stacklevel=2)
    return out
