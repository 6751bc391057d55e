"""MuJoCo as a simulation backend: the 7-DOF Panda on a table, with MuJoCo's contact physics.

:class:`MujocoPandaWorld` is a :class:`~slidingmodes.sim.world.World` that steps a MuJoCo model
instead of the simulator's RK4 integrator; the controller is unchanged (it sees the same signal
names as the analytic multibody world: ``q``, ``v``, ``F_e``, ``p_ee``).

How the model is built (:func:`~.mujoco_model.panda_spec`):

* the URDF ``panda.urdf`` of ``example-robot-data``, its ``package://`` mesh paths replaced by the
  installed robots folder, loaded with :class:`mujoco.MjSpec` with static bodies kept (so the
  hand and TCP frames stay bodies) and the collision meshes kept as visual-only geoms (MuJoCo
  drops the URDF visuals, which are Collada files it cannot read);
* the two finger joints and their mimic equality are removed, so the fingers are welded to the
  hand at their neutral position (0 m), as :func:`~slidingmodes.plants.rigid_body.load_robot`
  locks them for Pinocchio: both models then have the same 7 joints and the same inertia
  (M(q) and g(q) agree to about 1e-14, see the tests);
* joint damping, friction loss, armature and limits are removed (Pinocchio's ABA has none);
  the plant's ``viscous_friction`` becomes MuJoCo's joint damping (the same tau = -b v);
* the joint torques are applied through ``qfrc_applied`` (no actuator model);
* no robot geom collides with anything except a small *probe* sphere on the contact frame, whose
  lowest point (along the table normal, at the plant's initial configuration) is the frame's
  origin, so the penetration is the analytic world's ``-n . (p - point)``.

The table (:class:`~slidingmodes.environment.frame_contact.Table`) is a MuJoCo plane; the
probe-plane contact is an explicit pair whose direct-format solref/solimp realize the table's
stiffness K_P and damping K_D exactly, plus a small parasitic mass along the normal
(:class:`ContactMapping`, docs/mujoco.md for the algebra).

Contact forces (the force sensor): ``F_e`` is the force the robot exerts on the table, world axes
[N], summed over MuJoCo's contacts with the table (``mj_contactForce``); ``F_n = -n . F_e`` > 0
while pressing. MuJoCo's contact force depends on the applied torque too (it solves a constraint
problem), so the value of a state is the one under the command held *up to* that instant (the left
limit, what a sensor reads before the controller acts). :meth:`MujocoPandaWorld.integrate`
computes it for every state it returns or records and caches it by the state's bytes;
:meth:`~MujocoPandaWorld.signals` looks the rows up there. A state the world did not produce gets
the force under the hold-still torque ``qfrc_bias`` (y(0): under ``initial_command`` if given).

Run-time faults: MuJoCo resets its data when the accelerations blow up; this world checks MuJoCo's
warning counters after every call and raises :class:`~slidingmodes.errors.ModelError` (with the
time and advice) instead of continuing from a reset state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import ChannelSpec, FloatArray
from ..environment.frame_contact import Table
from ..errors import ModelError, ParameterError
from ..plants.rigid_body import RigidBodyPlant
from .mujoco_model import PANDA_JOINTS, frame_site, import_mujoco, panda_spec, probe_for_frame
from .world import World

INTEGRATORS = ("Euler", "implicitfast", "RK4")
#: friction coefficient used to realize pure viscous tangential damping (cone never reached)
UNCAPPED_MU = 1e3


class PushLike(Protocol):
    """An external force on a frame: ``frame`` name and ``value(t)`` [N], world axes, (3,)."""

    frame: str

    def value(self, t: float) -> FloatArray: ...


@dataclass(frozen=True)
class ContactMapping:
    """MuJoCo parameters realizing a :class:`Table`.

    Normal row, constant impedance d (solimp = (d, d, ...)): regularizer R = (1 - d)/d A_hat,
    aref = -B r' - K d r with direct solref (K = -solref[0]/d^2, B = -solref[1]/d) and force
    f = (aref - a_n)/R; with the penetration delta = -r: f = K_P delta + K_D delta' + m_c delta''
    where K_P = K d/R, K_D = B/R, m_c = 1/R. Hence solref = (-K_P (1-d) A_hat, -K_D (1-d) A_hat)
    and m_c = d/((1-d) A_hat). Friction rows (elliptic cone, impratio 1, R_t = R): f_t =
    -c_t v_t - m_c a_t inside the cone mu f, with solreffriction[1] = -c_t R d. c_t: the table's
    ``tangential_damping``; with ``friction = 0`` the cone is made wide (mu = 1e3) so it never
    caps; with ``friction > 0`` and no tangential damping c_t = ``friction_damping``; neither:
    frictionless (condim 1).

    Attributes:
        impedance: d of solimp (constant), 1e-4 < d < 0.9999.
        inv_weight: A_hat, MuJoCo's inverse-weight approximation of the probe body [1/kg].
        solref, solreffriction: direct-format reference parameters (both negative).
        condim: 1 (frictionless) or 3. mu: Coulomb coefficient given to MuJoCo.
        stiffness, damping, tangential_damping: what the contact realizes [N/m], [N s/m].
        contact_mass: the parasitic mass m_c = 1/R along the normal [kg].
    """

    impedance: float
    inv_weight: float
    solref: tuple[float, float]
    solreffriction: tuple[float, float]
    condim: int
    mu: float
    stiffness: float
    damping: float
    tangential_damping: float
    contact_mass: float

    @classmethod
    def for_table(
        cls, table: Table, inv_weight: float, *, impedance: float, friction_damping: float
    ) -> ContactMapping:
        d = float(impedance)
        R = (1.0 - d) / d * inv_weight
        kp, kd = table.stiffness, table.damping
        solref = (-kp * (1.0 - d) * inv_weight, -kd * (1.0 - d) * inv_weight)
        if kd == 0.0:  # both numbers must be negative in the direct format
            solref = (solref[0], -1e-12)
        ct = table.tangential_damping
        if table.friction == 0.0 and ct == 0.0:
            condim, mu = 1, 0.0
        elif table.friction == 0.0:
            condim, mu = 3, UNCAPPED_MU
        else:
            condim, mu = 3, table.friction
            ct = ct if ct > 0 else friction_damping
        # elliptic cone, impratio 1: friction rows have R_t = R; slope c_t = B_f / R_t
        sf = (solref[0], -max(ct, 1e-12) * R * d) if condim == 3 else (0.0, 0.0)
        return cls(d, float(inv_weight), solref, sf, condim, mu, kp, kd, ct, 1.0 / R)


class MujocoPandaWorld(World):
    """The Panda on a table simulated by MuJoCo (module docstring). State y = [q, v], (14,).

    Args:
        plant: the Pinocchio Panda (:meth:`RigidBodyPlant.from_robot` ``("panda")``): its
            initial state, joint viscous friction and frames are used; its dynamics are MuJoCo's.
        table: the table, or None (free motion).
        contact_frame: the Pinocchio frame that touches the table (e.g. ``"panda_hand_tcp"``);
            ``p_ee`` is its position.
        timestep: MuJoCo's timestep [s]; must equal the simulator's integration step.
        probe_radius: radius of the contact sphere [m].
        impedance: constant MuJoCo impedance d of the contact (smaller: less parasitic mass).
        friction_damping: viscous slope regularizing Coulomb friction when the table has
            ``friction > 0`` and no ``tangential_damping`` [N s/m].
        integrator: MuJoCo integrator, one of ``"Euler"``, ``"implicitfast"``, ``"RK4"``.
        initial_command: joint torque taken as applied before t = 0 [N m], (7,), for the contact
            force at y(0); None: the hold-still torque qfrc_bias(q0, v0).
        push: an external force on a frame, unknown to the controller: any object with ``frame``
            (a Pinocchio frame name) and ``value(t)`` -> force [N], world axes, (3,), such as
            :class:`~slidingmodes.sim.multibody_world.Push`; applied as J^T F at the frame origin,
            F held over each MuJoCo step (not with ``integrator="RK4"``).
    """

    def __init__(
        self,
        plant: RigidBodyPlant,
        table: Table | None,
        *,
        contact_frame: str,
        timestep: float,
        probe_radius: float = 0.005,
        impedance: float = 1e-3,
        friction_damping: float = 1e3,
        integrator: str = "implicitfast",
        initial_command: ArrayLike | None = None,
        push: PushLike | None = None,
    ) -> None:
        if not isinstance(plant, RigidBodyPlant):
            raise ParameterError("plant", type(plant).__name__, "a RigidBodyPlant (the Panda)")
        names = [plant.pin_model.names[i] for i in range(1, plant.pin_model.njoints)]
        if tuple(names) != PANDA_JOINTS:
            raise ParameterError("plant", names, f"the 7-DOF Panda with joints {PANDA_JOINTS}",
                                 hint="build it with RigidBodyPlant.from_robot('panda')")
        if table is not None and not isinstance(table, Table):
            raise ParameterError("table", type(table).__name__, "a Table or None")
        if not (timestep > 0) or not math.isfinite(timestep):
            raise ParameterError("timestep", timestep, "a MuJoCo timestep > 0 [s]")
        if not (probe_radius > 0) or not math.isfinite(probe_radius):
            raise ParameterError("probe_radius", probe_radius, "a probe radius > 0 [m]")
        if not (1e-4 <= impedance <= 0.9999):
            raise ParameterError("impedance", impedance, "MuJoCo impedance d in [1e-4, 0.9999]")
        if not (friction_damping > 0) or not math.isfinite(friction_damping):
            raise ParameterError("friction_damping", friction_damping, "a slope > 0 [N s/m]")
        if integrator not in INTEGRATORS:
            raise ParameterError("integrator", integrator, f"one of {INTEGRATORS}")
        if push is not None:
            if not (isinstance(getattr(push, "frame", None), str) and callable(
                    getattr(push, "value", None))):
                raise ParameterError("push", type(push).__name__,
                                     "an object with a frame name and value(t) -> force (3,)")
            if integrator == "RK4":
                raise ParameterError("integrator", integrator, "'Euler' or 'implicitfast' with a push",
                                     hint="MuJoCo's RK4 cannot hold a push per step")
        mujoco = import_mujoco()
        self._mj = mujoco
        self.plant = plant
        self.table = table
        self.contact_frame = contact_frame
        self.timestep = float(timestep)
        self.n_state = 14
        self.n_u = 7
        self.probe = probe_for_frame(plant, contact_frame, table, probe_radius)
        self.push = push
        sites = {}
        if push is not None and push.frame != contact_frame:
            sites["push"] = frame_site(plant, push.frame, "push.frame")
        spec = panda_spec(table=table, probe=self.probe, viscous_friction=plant.viscous_friction,
                          floor=False, sites=sites)
        spec.option.timestep = self.timestep
        spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        if table is not None:
            spec.add_pair(name="probe_table", geomname1="table", geomname2="probe", condim=1)
        self.model = spec.compile()
        m = self.model
        self.data = mujoco.MjData(m)
        self._site = m.site("contact").id
        self._push_site = m.site("push").id if "push" in sites else self._site
        self._jac = np.zeros((3, 7))
        self._table_geom = m.geom("table").id if table is not None else -1
        self.mapping: ContactMapping | None = None
        if table is not None:
            probe_body = m.geom_bodyid[m.geom("probe").id]
            mp = ContactMapping.for_table(
                table, float(m.body_invweight0[probe_body, 0]), impedance=impedance,
                friction_damping=friction_damping,
            )
            m.pair_dim[0] = mp.condim
            m.pair_solref[0] = mp.solref
            m.pair_solreffriction[0] = mp.solreffriction
            m.pair_solimp[0] = [mp.impedance, mp.impedance, 0.001, 0.5, 2.0]
            m.pair_friction[0] = [max(mp.mu, 1e-5), max(mp.mu, 1e-5), 0.005, 1e-4, 1e-4]
            m.pair_margin[0] = 0.0
            m.pair_gap[0] = 0.0
            self.mapping = mp
        if initial_command is None:
            self._u0: FloatArray | None = None
        else:
            u0 = np.asarray(initial_command, dtype=float)
            if u0.shape != (7,) or not np.all(np.isfinite(u0)):
                raise ParameterError("initial_command", u0.tolist(), "7 finite torques [N m]")
            self._u0 = u0
        self._f6 = np.zeros(6)
        self._cache: dict[bytes, FloatArray] = {}
        self._last: bytes | None = None
        self._warnings = 0

    # -- the World contract ---------------------------------------------------------------
    def initial_state(self) -> FloatArray:
        """y(0) = [q0, v0]; starts a new run (clears the contact-force cache)."""
        self._cache.clear()
        self._last = None
        mujoco = self._mj
        mujoco.mj_resetData(self.model, self.data)
        y = np.concatenate([self.plant.q0, self.plant.v0])
        self._set_state(y, 0.0)
        if self._u0 is None:
            self.data.qfrc_applied[:] = 0.0
            mujoco.mj_forward(self.model, self.data)
            self.data.qfrc_applied[:] = self.data.qfrc_bias
        else:
            self.data.qfrc_applied[:] = self._u0
        mujoco.mj_forward(self.model, self.data)
        self._store(y)
        self._warnings = self._warning_count()
        return y

    def probe_states(self) -> list[tuple[str, float, FloatArray]]:
        """None: MuJoCo integrates with its own solver (no RK4 step to check)."""
        return []

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        raise ModelError(
            "MujocoPandaWorld has no state derivative: MuJoCo integrates with its own contact "
            "solver. Use the sampled-data simulate() (it calls integrate()); "
            "simulate_continuous() and the reference RK4 path need an analytic world"
        )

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
        """n MuJoCo steps of the timestep h from (t, y) with the joint torque u held (ZOH).

        ``record[i]`` gets the state after step i. ``compiled`` is ignored (MuJoCo is compiled).
        Caches the contact force and contact-frame position of every returned or recorded state.
        """
        if abs(h - self.timestep) > 1e-9 * self.timestep:
            raise ParameterError(
                "integration_step", h, f"the MuJoCo timestep {self.timestep:g} s of this world",
                hint="build MujocoPandaWorld with timestep equal to the integration step",
            )
        uu = np.asarray(u, dtype=float)
        if uu.shape != (7,):
            raise ParameterError("u", uu.shape, "7 joint torques [N m]")
        mujoco = self._mj
        m, d = self.model, self.data
        y = np.asarray(y, dtype=float)
        if self._last is None or y.tobytes() != self._last:
            self._set_state(y, t)
        d.time = t
        d.qfrc_applied[:] = uu
        push = self.push
        for i in range(n):
            if push is None:
                mujoco.mj_step(m, d)
            else:  # the push needs the Jacobian at the current state: split step
                mujoco.mj_step1(m, d)
                self._apply_push(uu, t + i * h)
                mujoco.mj_step2(m, d)
            if record is not None:
                if i > 0:  # d now holds the forward pass at the state before this step
                    self._cache[record[i - 1].tobytes()] = self._measure()
                record[i, :7] = d.qpos
                record[i, 7:] = d.qvel
        mujoco.mj_forward(m, d)
        if push is not None and self._apply_push(uu, t + n * h):
            mujoco.mj_forward(m, d)
        self._check(t + n * h)
        out = np.concatenate([d.qpos, d.qvel])
        self._store(out)
        if record is not None and n > 0:
            record[n - 1] = out
        return out

    def _apply_push(self, u: FloatArray, t: float) -> bool:
        """qfrc_applied = u + J^T F_push(t) at the current kinematics; True if a push acts."""
        d = self.data
        F = np.asarray(self.push.value(t), dtype=float) if self.push is not None else None
        if F is None or not F.any():
            d.qfrc_applied[:] = u
            return False
        self._mj.mj_jacSite(self.model, d, self._jac, None, self._push_site)
        d.qfrc_applied[:] = u + self._jac.T @ F
        return True

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        vals = self._lookup(np.asarray(y, dtype=float))
        return {"q": y[:7].copy(), "v": y[7:].copy(), "F_e": vals[:3].copy(),
                "p_ee": vals[3:6].copy(), "F_n": vals[6:7].copy(), "F_push": self._push_at(t)}

    def _push_at(self, t: float) -> FloatArray:
        if self.push is None:
            return np.zeros(3)
        return np.asarray(self.push.value(float(t)), dtype=float).reshape(3)

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        """True signals at recorded states (contact forces from the integrate cache)."""
        Y = np.atleast_2d(np.asarray(Y, dtype=float))
        ts = np.broadcast_to(np.atleast_1d(np.asarray(t, dtype=float)), (len(Y),))
        vals = np.array([self._lookup(row) for row in Y]).reshape(len(Y), 7)
        Fp = np.array([self._push_at(tt) for tt in ts]).reshape(len(Y), 3)
        return {"q": Y[:, :7], "v": Y[:, 7:], "F_e": vals[:, :3], "p_ee": vals[:, 3:6],
                "F_n": vals[:, 6], "F_push": Fp}

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs = dict(self.plant.signal_specs())
        for i, ax in enumerate("xyz"):
            specs[f"F_e_{i}"] = ChannelSpec(
                "N", f"force the contact frame exerts on the table, world {ax} (MuJoCo, true)")
            specs[f"p_ee_{i}"] = ChannelSpec("m", f"contact-frame position, world {ax} (true)")
            specs[f"F_push_{i}"] = ChannelSpec("N", f"push force, world {ax} (true)")
        specs["F_n"] = ChannelSpec("N", "normal force pressing the table, -n . F_e (MuJoCo, true)")
        return specs

    # -- helpers ----------------------------------------------------------------------------
    def _scratch(self, q: ArrayLike, v: ArrayLike | None = None) -> Any:
        """A fresh MjData after mj_forward at (q, v) (v = 0 by default), zero applied torque."""
        d = self._mj.MjData(self.model)
        d.qpos[:] = np.asarray(q, dtype=float)
        if v is not None:
            d.qvel[:] = np.asarray(v, dtype=float)
        self._mj.mj_forward(self.model, d)
        return d

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """MuJoCo's M(q) [kg m^2], (7, 7)."""
        M = np.zeros((7, 7))
        self._mj.mj_fullM(self.model, self._scratch(q), M)
        return M

    def bias_force(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """MuJoCo's b(q, v) + g(q) (qfrc_bias) [N m], (7,); joint damping not included."""
        return np.array(self._scratch(q, v).qfrc_bias)

    def _set_state(self, y: FloatArray, t: float) -> None:
        if y.shape != (14,) or not np.all(np.isfinite(y)):
            raise ParameterError("y", np.asarray(y).tolist(), "a finite state [q, v] of size 14")
        self.data.qpos[:] = y[:7]
        self.data.qvel[:] = y[7:]
        self.data.time = t

    def _store(self, y: FloatArray) -> None:
        key = y.tobytes()
        self._cache[key] = self._measure()
        self._last = key

    def _lookup(self, y: FloatArray) -> FloatArray:
        vals = self._cache.get(y.tobytes())
        if vals is None:
            vals = self._passive(y)
        return vals

    def _passive(self, y: FloatArray) -> FloatArray:
        """Signals at a state this world did not produce: under the hold-still command."""
        d = self._scratch(y[:7], y[7:])
        d.qfrc_applied[:] = d.qfrc_bias
        self._mj.mj_forward(self.model, d)
        return self._measure(d)

    def _measure(self, d: Any = None) -> FloatArray:
        """[F_e (3), p_ee (3), F_n] from the forward pass held in ``d`` (default: self.data)."""
        d = self.data if d is None else d
        out = np.zeros(7)
        out[3:6] = d.site_xpos[self._site]
        tg = self._table_geom
        if tg < 0:
            return out
        f6 = self._f6
        for i in range(d.ncon):
            c = d.contact[i]
            if c.efc_address < 0 or (c.geom1 != tg and c.geom2 != tg):
                continue
            self._mj.mj_contactForce(self.model, d, i, f6)
            frame = c.frame.reshape(3, 3)
            f_on_geom2 = frame.T @ f6[:3]  # MuJoCo: the force geom1 exerts on geom2
            out[:3] += f_on_geom2 if c.geom2 == tg else -f_on_geom2
        out[6] = -float(self.table.normal @ out[:3]) if self.table is not None else 0.0
        return out

    def _warning_count(self) -> int:
        w = self.data.warning
        mj = self._mj.mjtWarning
        return int(sum(w[k].number for k in (mj.mjWARN_BADQACC, mj.mjWARN_BADQVEL,
                                                 mj.mjWARN_BADQPOS)))

    def _check(self, t: float) -> None:
        count = self._warning_count()
        if count != self._warnings:
            self._warnings = count
            raise ModelError(
                f"MuJoCo became unstable before t = {t:.6g} s (bad accelerations; it reset its "
                "state): lower the timestep, the table stiffness or the controller gains"
            )
