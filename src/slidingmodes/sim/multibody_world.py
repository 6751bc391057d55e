"""A rigid-body robot with a table contact and an optional push: the analytic multibody world.

State y = [q, v] (nq + nv; vector-space configurations, nq = nv). The true dynamics are
Pinocchio's ABA for eq. (1) with the interaction as generalized forces:

    M(q) q'' + b + g = u - tau_fric(v) + J_c^T F_c + J_p^T F_push

* Table contact at ``contact_frame`` (origin p, velocity p', linear Jacobian J_c, world axes):
  penetration delta = -n . (p - p_0) > 0, normal force f_n = max(K_P delta + K_D delta', 0)
  (a unilateral spring-damper that never pulls, eq. (1) tau_r = K_P dq_e + K_D dq_e' at task level),
  plus viscous tangential friction -c_t p'_t while f_n > 0. F_c = f_n n - c_t p'_t is the force of
  the table on the robot.
* Push: a force F_push(t) on ``push.frame`` over [start, start + duration), unknown to the
  controller (half-sine or constant profile).

Signals (the interface every multibody backend provides, e.g. the MuJoCo one):

* ``q`` (nq,) [rad], ``v`` (nv,) [rad/s] -- joint positions and velocities;
* ``F_e`` (3,) [N] -- the force the robot's contact frame exerts on the environment, world axes,
  F_e = -F_c; its component along the inward normal -n is the normal force f_n >= 0 (positive
  when pressing). Zero without a table or out of contact;
* ``p_ee`` (3,) [m] -- the contact frame's origin, world axes;
* ``F_n`` (1,) [N] -- the pressing normal force -n . F_e (0 without a table), as the MuJoCo backend;
* ``F_push`` (3,) [N] -- the push force (this world only).

Trajectories flatten them to q_0..q_{n-1}, v_*, F_e_0..2, p_ee_0..2, F_n, F_push_0..2. Integration is
the Python RK4 reference (:func:`~slidingmodes.sim.integrators.rk4_reference`); pick the step from
the contact: h well below 1/sqrt(K_P / m_eff) and the push edges (a few 1e-4 s for a 1e4 N/m table
under a Panda hand).

This class is the definition. ``slidingmodes.engine.simulate`` runs a closed loop on it in the
compiled multibody loop (``engine/multibody.py``: the same right-hand side and signals, Pinocchio's
``computeAllTerms`` per evaluation and the rest compiled, equal to rounding) unless the reference
engine is asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.types import ChannelSpec, FloatArray
from ..environment.frame_contact import Table
from ..errors import ParameterError
from ..plants.rigid_body import RigidBodyPlant
from .world import World

PUSH_PROFILES = ("half_sine", "constant")


@dataclass(frozen=True)
class Push:
    """An external force on a frame over a time window (a disturbance the controller ignores).

    Args:
        frame: frame the force acts on (at its origin).
        force: peak force [N], world axes, shape (3,).
        start: start time [s]. duration: length of the window [s], > 0.
        profile: ``"half_sine"`` (F sin(pi (t - start) / duration), smooth onset) or
            ``"constant"`` (a rectangular push).
    """

    frame: str
    force: tuple[float, float, float]
    start: float
    duration: float
    profile: str = "half_sine"

    def __post_init__(self) -> None:
        f = np.asarray(self.force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ParameterError("push.force", list(self.force), "a finite force [N], shape (3,)")
        if not (self.duration > 0) or not math.isfinite(self.duration):
            raise ParameterError("push.duration", self.duration, "duration > 0 [s]")
        if not math.isfinite(self.start):
            raise ParameterError("push.start", self.start, "a finite start time [s]")
        if self.profile not in PUSH_PROFILES:
            raise ParameterError("push.profile", self.profile, f"one of {PUSH_PROFILES}")

    def value(self, t: float) -> FloatArray:
        """F_push(t) [N], world axes, (3,)."""
        s = (t - self.start) / self.duration
        if s < 0.0 or s >= 1.0:
            return np.zeros(3)
        scale = math.sin(math.pi * s) if self.profile == "half_sine" else 1.0
        return scale * np.asarray(self.force, dtype=float)


def table_force(table: Table, p: FloatArray, pdot: FloatArray) -> FloatArray:
    """F_c [N], the force of the table on the robot point at p [m] moving at pdot [m/s]
    (module docstring; zero out of contact, never pulling)."""
    n0, n1, n2 = float(table.normal[0]), float(table.normal[1]), float(table.normal[2])
    c = table.point
    delta = -(n0 * (p[0] - c[0]) + n1 * (p[1] - c[1]) + n2 * (p[2] - c[2]))
    if delta <= 0.0:
        return _ZERO3.copy()
    vn = n0 * pdot[0] + n1 * pdot[1] + n2 * pdot[2]
    fn = table.stiffness * delta - table.damping * vn
    if fn <= 0.0:
        return _ZERO3.copy()
    F = np.array([fn * n0, fn * n1, fn * n2])
    ct = table.tangential_damping
    if ct > 0.0:
        F -= ct * (np.asarray(pdot, dtype=float) - vn * table.normal)
    return F


_ZERO3 = np.zeros(3)


class MultibodyWorld(World):
    """A :class:`RigidBodyPlant` with an optional :class:`Table` and :class:`Push` (module
    docstring).

    Args:
        plant: the true robot (nq = nv).
        table: the contact surface, or None (free motion).
        contact_frame: frame that touches the table and whose origin is ``p_ee``.
        push: an optional push disturbance.
    """

    def __init__(
        self,
        plant: RigidBodyPlant,
        table: Table | None = None,
        *,
        contact_frame: str,
        push: Push | None = None,
    ) -> None:
        if not isinstance(plant, RigidBodyPlant):
            raise ParameterError("plant", type(plant).__name__, "a RigidBodyPlant")
        if plant.nq != plant.nv:
            raise ParameterError(
                "plant", plant.name, f"a plant with vector-space joints (nq = {plant.nq} != nv)"
            )
        self.plant = plant
        self.table = table
        self.contact_frame = contact_frame
        self.fid = plant.frame_id(contact_frame)
        self.push = push
        self.push_fid = plant.frame_id(push.frame) if push is not None else -1
        self.nq = plant.nq
        self.nv = plant.nv
        self.n_state = self.nq + self.nv
        self.n_u = plant.n_u
        self._z = np.zeros(0)

    def initial_state(self) -> FloatArray:
        q, v, _ = self.plant.initial_state()
        return np.concatenate([q, v])

    def _interaction(
        self, t: float, q: FloatArray, v: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(tau_ext (nv,), F_e (3,), p_ee (3,), F_push (3,)) at one instant."""
        pl = self.plant
        p, pd, J = pl.frame_state(q, v, self.fid)
        tau = np.zeros(self.nv)
        Fe = np.zeros(3)
        if self.table is not None:
            Fc = table_force(self.table, p, pd)
            if Fc.any():
                tau = J.T @ Fc
                Fe = -Fc
        Fp = np.zeros(3)
        if self.push is not None:
            Fp = self.push.value(t)
            if Fp.any():
                if self.push_fid == self.fid:
                    Jp = J
                else:
                    _, _, Jp = pl.frame_state(q, v, self.push_fid)
                tau = tau + Jp.T @ Fp
        return tau, Fe, p, Fp

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        q = y[: self.nq]
        v = y[self.nq :]
        tau = self.plant.actuator_force(u, self._z)
        if self.table is not None or (
            self.push is not None and self.push.start <= t < self.push.start + self.push.duration
        ):
            tau = tau + self._interaction(t, q, v)[0]
        a = self.plant.acceleration(q, v, self._z, tau, t)
        return np.concatenate([v, a])

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        q = y[: self.nq].copy()
        v = y[self.nq :].copy()
        _, Fe, p, Fp = self._interaction(t, q, v)
        return {"q": q, "v": v, "F_e": Fe, "p_ee": p, "F_n": np.array([self._normal(Fe)]),
                "F_push": Fp}

    def _normal(self, Fe: FloatArray) -> float:
        return 0.0 if self.table is None else float(-self.table.normal @ Fe)

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        Y = np.atleast_2d(Y)
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        m = Y.shape[0]
        Fe = np.zeros((m, 3))
        P = np.zeros((m, 3))
        Fp = np.zeros((m, 3))
        for i in range(m):
            _, Fe[i], P[i], Fp[i] = self._interaction(
                float(ts[i]), Y[i, : self.nq], Y[i, self.nq :]
            )
        Fn = np.zeros(m) if self.table is None else -(Fe @ self.table.normal)
        return {
            "q": Y[:, : self.nq],
            "v": Y[:, self.nq :],
            "F_e": Fe,
            "p_ee": P,
            "F_n": Fn,
            "F_push": Fp,
        }

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs = dict(self.plant.signal_specs())
        axes = "xyz"
        for i in range(3):
            specs[f"F_e_{i}"] = ChannelSpec(
                "N", f"force of the contact frame on the environment, world {axes[i]} (true)"
            )
            specs[f"p_ee_{i}"] = ChannelSpec(
                "m", f"position of '{self.contact_frame}', world {axes[i]} (true)"
            )
            specs[f"F_push_{i}"] = ChannelSpec("N", f"push force, world {axes[i]} (true)")
        specs["F_n"] = ChannelSpec("N", "normal force pressing the table, -n . F_e (true)")
        return specs

