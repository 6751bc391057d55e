"""The compound world of bilateral and multilateral control: N linear axes, operators and walls.

Each device i is an axis (physics notes D.2, D.3)

    m_i x_i'' + b_i x_i' + F_c,i tanh(x_i' / v_s,i) = f_i + F_h,i - F_e,i

with F_h,i the force of an :class:`~slidingmodes.environment.operator.Operator` holding it
(masters) and F_e,i the force of the device on a unilateral wall
(:class:`~slidingmodes.environment.contact.UnilateralSpring`, slaves; contact switching when
x_i crosses x_w). The state is y = [x_1 .. x_N, v_1 .. v_N] [m, m/s]; the command u = f [N].

Device names start with ``m`` (master) or ``s`` (slave); the suffix (the rest of the name) names
its force signal: master ``m1`` -> ``F_h1``, slave ``s`` -> ``F_e``. Signals (true, SI):
``x_<name>``, ``v_<name>``, ``F_h<sfx>`` and ``x_h<sfx>`` (operator force and intended path) for
masters, ``F_e<sfx>`` for slaves, and the vector ``q`` of all positions (for a centralized
sensor).

The right-hand side is compiled (numba) together with its own fixed-step RK4
(:func:`coupled_rk4`): a 40 s run at a 1 ms control period with 20 us steps is 2e6 steps. The
reference path (:meth:`CoupledAxesWorld.derivative`) is written separately in numpy from the
operator's and the wall's own force laws, and the tests compare the two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..core.types import ChannelSpec, FloatArray
from ..environment.contact import CONTACT_PARAMS, UnilateralSpring, contact_force
from ..environment.operator import OPERATOR_PARAMS, Operator, operator_force
from ..errors import ModelError, ParameterError
from ..plants.five_bar import closed_elbows
from .constrained_world import ConstrainedWorld
from .integrators import rk4_reference
from .world import World

#: parameter slots per device: [m, b, F_c, v_s, has_operator, operator (6), contact (5)]
DEVICE_PARAMS = 5 + OPERATOR_PARAMS + CONTACT_PARAMS


@nb.njit(cache=True)
def coupled_axes_rhs(t, y, u, p, dy):
    """y' for y = [x (N), v (N)], p = [N, device blocks of DEVICE_PARAMS]."""
    n = int(p[0])
    for i in range(n):
        o = 1 + i * DEVICE_PARAMS
        x = y[i]
        v = y[n + i]
        f = u[i] - p[o + 1] * v
        if p[o + 2] != 0.0:
            f -= p[o + 2] * math.tanh(v / p[o + 3])
        if p[o + 4] != 0.0:
            f += operator_force(t, x, v, p, o + 5)
        f -= contact_force(x, v, t, p, o + 5 + OPERATOR_PARAMS)
        dy[i] = v
        dy[n + i] = f / p[o]


@nb.njit(cache=True)
def coupled_rk4(y, t, u, h, n_steps, every, p, out):
    """n_steps RK4 steps of size h with u held; writes the state after every ``every`` steps
    into ``out`` (rows n_steps // every) and returns the final state."""
    m = y.size
    y = y.copy()
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    tmp = np.empty(m)
    r = 0
    for i in range(n_steps):
        coupled_axes_rhs(t, y, u, p, k1)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        coupled_axes_rhs(t + 0.5 * h, tmp, u, p, k2)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        coupled_axes_rhs(t + 0.5 * h, tmp, u, p, k3)
        for j in range(m):
            tmp[j] = y[j] + h * k3[j]
        coupled_axes_rhs(t + h, tmp, u, p, k4)
        for j in range(m):
            y[j] = y[j] + (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        t = t + h
        if every > 0 and (i + 1) % every == 0:
            for j in range(m):
                out[r, j] = y[j]
            r += 1
    return y


@dataclass(frozen=True)
class AxisDevice:
    """One device of the compound world.

    Args:
        name: ``m...`` for a master, ``s...`` for a slave (module docstring).
        mass: m [kg] > 0 (a geared stage: the reflected J / r^2).
        damping: viscous b [N s/m] >= 0. coulomb: F_c [N] >= 0, smoothed by tanh(v / v_s),
            v_s = ``coulomb_speed`` [m/s] > 0.
        operator: the operator holding a master (None: no hand on it).
        wall: the unilateral wall a slave may touch (None: free space).
        x0: initial position [m] (the device starts at rest).
    """

    name: str
    mass: float
    damping: float = 0.0
    coulomb: float = 0.0
    coulomb_speed: float = 1e-4
    operator: Operator | None = None
    wall: UnilateralSpring | None = None
    x0: float = 0.0

    def __post_init__(self) -> None:
        if not self.name or self.name[0] not in "ms":
            raise ParameterError("name", self.name, "a device name starting with 'm' (master) "
                                 "or 's' (slave)")
        for fname, val, strict in (("mass", self.mass, True), ("damping", self.damping, False),
                                   ("coulomb", self.coulomb, False),
                                   ("coulomb_speed", self.coulomb_speed, True)):
            ok = val > 0 if strict else val >= 0
            if not ok or not math.isfinite(val):
                unit = {"mass": "kg", "damping": "N s/m", "coulomb": "N"}.get(fname, "m/s")
                raise ParameterError(f"{self.name}.{fname}", val,
                                     f"{fname} {'>' if strict else '>='} 0 [{unit}]")
        if self.operator is not None and (not self.is_master or self.operator.dim != 1):
            raise ParameterError(f"{self.name}.operator", self.operator,
                                 "a 1-D operator, on a master only")
        if self.wall is not None and self.is_master:
            raise ParameterError(f"{self.name}.wall", self.wall, "a wall on a slave only")

    @property
    def is_master(self) -> bool:
        return self.name[0] == "m"

    @property
    def force_signal(self) -> str:
        """``F_h<sfx>`` for a master, ``F_e<sfx>`` for a slave."""
        return ("F_h" if self.is_master else "F_e") + self.name[1:]

    def params(self) -> FloatArray:
        p = np.zeros(DEVICE_PARAMS)
        p[:4] = [self.mass, self.damping, self.coulomb, self.coulomb_speed]
        if self.operator is not None:
            p[4] = 1.0
            p[5 : 5 + OPERATOR_PARAMS] = self.operator.kernel_params(0)
        if self.wall is not None:
            p[5 + OPERATOR_PARAMS :] = self.wall.params()
        return p


@dataclass(frozen=True)
class GearedStage:
    """A motor on a gear and a lead screw, reflected to the stage it drives (physics notes D.3).

    The stage moves r = lead / (2 pi gear) per motor radian [m/rad]; seen at the stage, the
    mass is m = J / r^2 [kg], the viscous friction b_mot / r^2 [N s/m], the Coulomb friction
    tau_c / r [N], the force bound tau_max / r [N], and an encoder of n counts per motor
    revolution resolves 2 pi r / n [m] (0: ideal). The paper's PI M-232.17 with a 1:1000 gear:
    J = 1e-7 kg m^2, lead 1 mm -> m = 3.95e6 kg, 0.5 nm with 2048 counts.

    Args:
        motor_inertia: J [kg m^2] > 0. gear: N [1] > 0. lead: l [m] > 0.
        motor_damping: b_mot [N m s/rad]. motor_coulomb: tau_c [N m].
        torque_limit: tau_max [N m]. encoder_counts: n [1/rev] (0: ideal).
    """

    motor_inertia: float
    gear: float
    lead: float
    motor_damping: float = 0.0
    motor_coulomb: float = 0.0
    torque_limit: float = math.inf
    encoder_counts: int = 0

    @property
    def r(self) -> float:
        return self.lead / (2.0 * math.pi * self.gear)

    @property
    def mass(self) -> float:
        return self.motor_inertia / self.r**2

    @property
    def damping(self) -> float:
        return self.motor_damping / self.r**2

    @property
    def coulomb(self) -> float:
        return self.motor_coulomb / self.r

    @property
    def force_limit(self) -> float:
        return self.torque_limit / self.r

    @property
    def resolution(self) -> float:
        return 2.0 * math.pi * self.r / self.encoder_counts if self.encoder_counts else 0.0


class CoupledAxesWorld(World):
    """N axes with operators and walls (module docstring)."""

    def __init__(self, devices: Sequence[AxisDevice]) -> None:
        devs = list(devices)
        names = [d.name for d in devs]
        if len(devs) < 2 or len(set(names)) != len(names):
            raise ParameterError("devices", names, "at least two devices with distinct names")
        self.devices = devs
        self.n = len(devs)
        self.n_state = 2 * self.n
        self.n_u = self.n
        self._p = np.concatenate([[float(self.n)]] + [d.params() for d in devs])
        self._owner: dict[str, int] = {}
        for i, d in enumerate(devs):
            self._owner[f"x_{d.name}"] = i
            self._owner[f"v_{d.name}"] = i
            self._owner[d.force_signal] = i
            if d.operator is not None:
                self._owner["x_h" + d.name[1:]] = i
        self._rec1 = np.zeros((1, self.n_state))

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.devices]

    @property
    def n_devices(self) -> int:
        return self.n

    def command_indices(self, device: int) -> list[int]:
        """The command components of a device: its own force f_i."""
        return [device]

    def position_labels(self) -> list[str]:
        """Measurement labels the controller's q is made of: ``x_<device>``."""
        return [f"x_{nm}" for nm in self.names]

    def measured_q(self, view: dict[str, FloatArray]) -> FloatArray:
        """q = [x_1 .. x_N] from the measured positions."""
        return np.array([float(view[f"x_{nm}"][0]) for nm in self.names])

    def index(self, name: str) -> int:
        """Position of device ``name`` in q."""
        from ..errors import UnknownNameError

        if name not in self.names:
            raise UnknownNameError("device", name, self.names)
        return self.names.index(name)

    def signal_owner(self, signal: str) -> int:
        """The device a (scalar) signal belongs to (its sensor sits on that device's side)."""
        from ..errors import UnknownNameError

        if signal not in self._owner:
            raise UnknownNameError("device signal", signal, self._owner)
        return self._owner[signal]

    def initial_state(self) -> FloatArray:
        return np.concatenate([[d.x0 for d in self.devices], np.zeros(self.n)])

    def kernel_params(self) -> FloatArray:
        return self._p

    # -- reference physics (numpy, from the force laws of the operator and the wall) ----------
    def interaction_forces(self, t: float, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(F_h, F_e) per device [N] at one instant (zeros where there is no operator/wall)."""
        n = self.n
        Fh = np.zeros(n)
        Fe = np.zeros(n)
        for i, d in enumerate(self.devices):
            x, v = y[i : i + 1], y[n + i : n + i + 1]
            if d.operator is not None:
                Fh[i] = float(d.operator.force(np.array([t]), x, v)[0, 0])
            if d.wall is not None:
                Fe[i] = float(d.wall.force(x, v, np.array([t]))[0])
        return Fh, Fe

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        n = self.n
        Fh, Fe = self.interaction_forces(t, y)
        acc = np.empty(n)
        for i, d in enumerate(self.devices):
            v = y[n + i]
            fr = d.damping * v + d.coulomb * math.tanh(v / d.coulomb_speed)
            acc[i] = (u[i] + Fh[i] - Fe[i] - fr) / d.mass
        return np.concatenate([y[n:], acc])

    # -- integration ----------------------------------------------------------------------------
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
        """n RK4 steps of size h from (t, y) with u held (ZOH); ``record[i]`` gets step i."""
        if not compiled:
            return rk4_reference(self.derivative, y, t, u, h, n, record)
        uu = np.ascontiguousarray(u, dtype=float)
        if record is not None:
            return np.asarray(coupled_rk4(y, t, uu, h, n, 1, self._p, record))
        return np.asarray(coupled_rk4(y, t, uu, h, n, 0, self._p, self._rec1))

    def integrate_ticks(
        self, y: FloatArray, t: float, u: FloatArray, h: float, n_sub: int, n_ticks: int
    ) -> FloatArray:
        """Integrate n_ticks x n_sub steps; returns the states at the end of each tick,
        shape (n_ticks, n_state) (compiled path)."""
        out = np.empty((n_ticks, self.n_state))
        coupled_rk4(y, t, np.ascontiguousarray(u, dtype=float), h, n_sub * n_ticks, n_sub,
                    self._p, out)
        return out

    # -- signals --------------------------------------------------------------------------------
    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        Y = np.atleast_2d(Y)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.n
        out: dict[str, FloatArray] = {}
        for i, d in enumerate(self.devices):
            x, v = Y[:, i], Y[:, n + i]
            out[f"x_{d.name}"] = x
            out[f"v_{d.name}"] = v
            if d.is_master:
                if d.operator is not None:
                    out[d.force_signal] = d.operator.force(t, x, v)[:, 0]
                    out["x_h" + d.name[1:]] = d.operator.path.evaluate(t)[0][:, 0]
                else:
                    out[d.force_signal] = np.zeros_like(x)
            else:
                out[d.force_signal] = (d.wall.force(x, v, t) if d.wall is not None
                                       else np.zeros_like(x))
        return out

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        sig = {k: np.array([v[0]]) for k, v in self.signals(np.array([t]), y[None, :]).items()}
        sig["q"] = y[: self.n].copy()
        return sig

    def sample_many(self, t: FloatArray, Y: FloatArray) -> list[dict[str, FloatArray]]:
        """True signals at several instants (one dict per instant), computed vectorized."""
        sig = self.signals(t, Y)
        rows = []
        for r in range(Y.shape[0]):
            d = {k: v[r : r + 1] for k, v in sig.items()}
            d["q"] = Y[r, : self.n]
            rows.append(d)
        return rows

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs: dict[str, ChannelSpec] = {}
        for d in self.devices:
            role = "master" if d.is_master else "slave"
            specs[f"x_{d.name}"] = ChannelSpec("m", f"{role} '{d.name}' position (true)")
            specs[f"v_{d.name}"] = ChannelSpec("m/s", f"{role} '{d.name}' velocity (true)")
            if d.is_master:
                specs[d.force_signal] = ChannelSpec(
                    "N", f"force of the operator on master '{d.name}' (true)")
                if d.operator is not None:
                    specs["x_h" + d.name[1:]] = ChannelSpec(
                        "m", f"intended path of the operator of '{d.name}' (unknown to the "
                        "controller)")
            else:
                specs[d.force_signal] = ChannelSpec(
                    "N", f"force of slave '{d.name}' on its wall (true)")
        return specs


class TeleoperatorWorld(World):
    """The x-y teleoperator (physics notes D.5): a five-bar master held by a 2-D operator and two
    decoupled geared slave stages (x, y) with a wall.

    The master is a :class:`~slidingmodes.sim.constrained_world.ConstrainedWorld` (the closed
    chain, eqs. (15)-(16)), the operator's force enters through its handle-force hook; the slaves
    are a :class:`CoupledAxesWorld` of the devices ``s_x`` and ``s_y``. Master and slaves do not
    touch each other, so each is integrated by its own integrator over every tick.

    State y = [q (4), v (4), x_s (2), v_s (2)]; command u = [tau_a1, tau_a2 (N m), f_s_x, f_s_y
    (N)]. Devices: 0 = the master ``m`` (commands 0, 1), 1 = ``s_x`` (2), 2 = ``s_y`` (3).

    Signals (true, SI): the master's handle point relative to its home P_0, ``x_m_x``,
    ``x_m_y`` [m] (the master position of the bilateral couplings), its velocity ``v_m_x``,
    ``v_m_y``, the operator's force ``F_h_x``, ``F_h_y`` [N], the intended path ``x_h_x``,
    ``x_h_y`` (relative to P_0), the absolute handle ``p_handle_x``, ``p_handle_y``, the joint
    angles ``q_0 .. q_3`` [rad], the encoder angles ``q_a1``, ``q_a2`` (= q_0, q_2), the
    loop-closure residual ``phi_x``, ``phi_y``; the slaves' ``x_s_x``, ``v_s_x``, ``F_e_x`` and
    the same with ``_y``.
    """

    def __init__(self, master: ConstrainedWorld, slaves: CoupledAxesWorld, operator: Operator) -> None:
        from ..plants.rigid_body import load_pinocchio

        if operator.dim != 2:
            raise ParameterError("operator", operator.dim, "a 2-D operator (x-y handle)")
        if slaves.names != ["s_x", "s_y"]:
            raise ParameterError("slaves", slaves.names, "the devices ['s_x', 's_y']")
        self.master = master
        self.slaves = slaves
        self.operator = operator
        #: the engine's compiled control period for the sites' loop (engine.teleop_ticks), if
        #: installed: ``start(bank, sensors, seed, h, n_sub, due, n_ctrl)`` -> advance or None
        self.compiled_ticks: Any = None
        master.handle_force = lambda t, p, pd: operator.force(t, p, pd)[0]
        self._pin = load_pinocchio()
        self._model = master.plant.pin_model
        self._data = self._model.createData()
        self._fid = master.plant.frame_id("handle")
        self.nvm = master.nv
        self.n_state = 2 * self.nvm + slaves.n_state
        self.n_u = master.n_u + slaves.n_u
        q0, v0, _ = master.plant.initial_state()
        self.home = self.handle(q0, v0)[0]
        self._owner = {k: 0 for k in ("q_a1", "q_a2", "F_h_x", "F_h_y", "x_m_x", "x_m_y",
                                      "v_m_x", "v_m_y", "x_h_x", "x_h_y")}
        for k, i in slaves._owner.items():
            self._owner[k] = 1 + i

    # -- devices ----------------------------------------------------------------------------
    @property
    def n_devices(self) -> int:
        return 3

    @property
    def names(self) -> list[str]:
        return ["m", "s_x", "s_y"]

    def command_indices(self, device: int) -> list[int]:
        return [0, 1] if device == 0 else [1 + device]

    def signal_owner(self, signal: str) -> int:
        from ..errors import UnknownNameError

        if signal not in self._owner:
            raise UnknownNameError("device signal", signal, self._owner)
        return self._owner[signal]

    def position_labels(self) -> list[str]:
        return ["q_a1", "q_a2", "x_s_x", "x_s_y"]

    def measured_q(self, view: dict[str, FloatArray]) -> FloatArray:
        """q = [closed configuration of the measured (q_a1, q_a2) (4), x_s_x, x_s_y]; NaN when
        the encoders read NaN or the loop cannot close there (the controller then holds)."""
        q1, q2 = float(view["q_a1"][0]), float(view["q_a2"][0])
        xs = (float(view["x_s_x"][0]), float(view["x_s_y"][0]))
        nan = (math.nan,) * self.nvm
        try:  # plants.five_bar.closed_configuration on the two floats
            qm = (closed_elbows(q1, q2, self.master.plant.geometry)
                  if math.isfinite(q1) and math.isfinite(q2) else nan)
        except ModelError:
            qm = nan
        return np.array(qm + xs)

    # -- physics ------------------------------------------------------------------------------
    def handle(self, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Handle position P [m] and velocity P' [m/s] (world x, y) at joint state (q, v)."""
        pin = self._pin
        pin.forwardKinematics(self._model, self._data, q, v)
        pin.updateFramePlacement(self._model, self._data, self._fid)
        P = np.array(self._data.oMf[self._fid].translation[:2])
        Pd = np.array(pin.getFrameVelocity(self._model, self._data, self._fid,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear[:2])
        return P, Pd

    def initial_state(self) -> FloatArray:
        return np.concatenate([self.master.initial_state(), self.slaves.initial_state()])

    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        m = 2 * self.nvm
        return np.concatenate([self.master.derivative(t, y[:m], u[:2]),
                               self.slaves.derivative(t, y[m:], u[2:])])

    def integrate_ticks(
        self, y: FloatArray, t: float, u: FloatArray, h: float, n_sub: int, n_ticks: int,
        ticks: Any = None, out: FloatArray | None = None,
    ) -> FloatArray:
        """The states after each tick (n_ticks, n_state), into ``out`` when given. ``ticks``:
        the engine's compiled ticks (engine.teleop_ticks, on ``out``), called by the master's
        compiled integrator with its Pinocchio Data at the master's state after tick j (the
        stages' rows of ``out`` already integrated)."""
        m = 2 * self.nvm
        if out is None:
            out = np.empty((n_ticks, self.n_state))
        out[:, m:] = self.slaves.integrate_ticks(y[m:], t, u[2:], h, n_sub, n_ticks)
        ym = y[:m]
        cd = self.master.compiled_dynamics  # the engine's compiled integrator, if installed
        if cd is not None:
            cd.integrate_ticks(ym, t, u[:2], h, n_sub, n_ticks, out[:, :m], ticks)
            return out
        if ticks is not None:
            raise ValueError("the compiled ticks need the master's compiled integrator")
        for j in range(n_ticks):
            ym = self.master.integrate(ym, t + j * n_sub * h, u[:2], h, n_sub)
            out[j, :m] = ym
        return out

    # -- signals --------------------------------------------------------------------------------
    def _master_tick(self, t: float, ym: FloatArray) -> dict[str, FloatArray]:
        q, v = ym[: self.nvm], ym[self.nvm :]
        cd = self.master.compiled_dynamics  # the engine's, if installed (same values to rounding)
        if cd is not None and cd.operator is self.operator:
            P, Pd, F = cd.handle_state(t, ym)
        else:
            P, Pd = self.handle(q, v)
            F = self.operator.force(np.array([t]), P, Pd)[0]
        xm = P - self.home
        return {"q_a1": q[0:1].copy(), "q_a2": q[2:3].copy(),
                "F_h_x": F[0:1], "F_h_y": F[1:2], "x_m_x": xm[0:1], "x_m_y": xm[1:2],
                "v_m_x": Pd[0:1], "v_m_y": Pd[1:2]}

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        m = 2 * self.nvm
        out = self._master_tick(t, y[:m])
        out.update(self.slaves.sample(t, y[m:]))
        return out

    def sample_many(self, t: FloatArray, Y: FloatArray) -> list[dict[str, FloatArray]]:
        m = 2 * self.nvm
        rows = self.slaves.sample_many(t, Y[:, m:])
        for r, (ti, yi) in enumerate(zip(t, Y)):
            rows[r].update(self._master_tick(float(ti), yi[:m]))
        return rows

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        Y = np.atleast_2d(Y)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        m = 2 * self.nvm
        ms = self.master.signals(t, Y[:, :m])
        xh = self.operator.path.evaluate(t)[0] - self.home
        out: dict[str, FloatArray] = {}
        for k, ax in enumerate("xy"):
            out[f"x_m_{ax}"] = ms["p_handle"][:, k] - self.home[k]
            out[f"v_m_{ax}"] = ms["v_handle"][:, k]
            out[f"F_h_{ax}"] = ms["F_h"][:, k]
            out[f"x_h_{ax}"] = xh[:, k]
            out[f"p_handle_{ax}"] = ms["p_handle"][:, k]
            out[f"phi_{ax}"] = ms["phi"][:, k]
        for i in range(self.nvm):
            out[f"q_{i}"] = ms["q"][:, i]
        out.update(self.slaves.signals(t, Y[:, m:]))
        return out

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs: dict[str, ChannelSpec] = {}
        for ax in "xy":
            specs[f"x_m_{ax}"] = ChannelSpec("m", f"master handle point {ax} minus its home P_0 "
                                             "(true)")
            specs[f"v_m_{ax}"] = ChannelSpec("m/s", f"master handle velocity {ax} (true)")
            specs[f"F_h_{ax}"] = ChannelSpec("N", f"operator force on the handle, {ax} (true)")
            specs[f"x_h_{ax}"] = ChannelSpec("m", f"operator's intended path {ax} minus P_0")
            specs[f"p_handle_{ax}"] = ChannelSpec("m", f"absolute handle position {ax}")
            specs[f"phi_{ax}"] = ChannelSpec("m", f"loop-closure residual {ax}")
        for i, nm in enumerate(("q_1", "e_1", "q_2", "e_2")):
            specs[f"q_{i}"] = ChannelSpec("rad", f"five-bar joint {nm} (true)")
        specs.update(self.slaves.signal_specs())
        return specs
