"""Building teleoperation experiments (:mod:`.schema_bilateral`): compound plants, operators,
walls, coupling manifolds, their design rules, the link and the controller sites.

A compound plant of axes and geared stages runs in a
:class:`~slidingmodes.sim.bilateral_world.CoupledAxesWorld`; a five-bar master with the two
stages ``s_x``, ``s_y`` in a :class:`~slidingmodes.sim.bilateral_world.TeleoperatorWorld`. The
controller's model is the devices' nominal inertias side by side (the five-bar's constrained
model next to the stages' masses); its generalized positions are assembled by the world from the
position sensors (``x_<device>``, the five-bar's ``q_a1``, ``q_a2``). The run goes through
:func:`~slidingmodes.sim.link.simulate_sites`: one central site, or a master side and a slave
side over the link (``simulation.link``), each with its own copy of the controller.
"""

from __future__ import annotations

import fnmatch
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control.controller import Level, SlidingModeController
from ..environment.contact import UnilateralSpring
from ..environment.operator import HarmonicPath, Operator
from ..errors import ConfigError, ModelError, ParameterError, UnknownNameError
from ..manifolds.base import Manifold
from ..manifolds.bilateral import (
    Coordinate,
    DesignRuleWarning,
    ForceCoupling,
    LiteralForceManifold,
    PositionCoupling,
    check_design,
)
from ..manifolds.bilateral import modal_matrix as pair_modal_matrix
from ..manifolds.multilateral import Topology
from ..manifolds.multilateral import modal_matrix as multi_modal_matrix
from ..sim.bilateral_world import AxisDevice, CoupledAxesWorld, GearedStage
from ..sim.link import Link, Site
from ..sim.sensors import Sensor
from ..sim.simulate import Timing, _sensor_schedule
from . import schema as s
from . import schema_bilateral as sb

FloatArray = NDArray[np.float64]

#: the five-bar's joint velocities in q (base 1, elbow 1, base 2, elbow 2), actuated 0 and 2
FIVE_BAR_NQ = 4


# ------------------------------------------------------------------------------------ devices
@dataclass
class BuiltDevice:
    """One device of a built compound plant: where it sits in q and its true parameters.

    ``first``: its first index in q; ``nq``: 1 (an axis) or 4 (a five-bar). Axes: ``mass`` [kg],
    ``damping`` [N s/m], ``coulomb`` [N], ``coulomb_speed`` [m/s], ``force_limit`` [N],
    ``resolution`` [m] (encoder step), ``x0`` [m]. A five-bar: its ``plant``
    (:class:`~slidingmodes.plants.five_bar.FiveBarPlant`), ``home`` (handle at q_0, (2,) [m]) and
    joint ``resolution`` [rad]."""

    name: str
    spec: Any
    first: int
    nq: int
    mass: float = math.nan
    damping: float = 0.0
    coulomb: float = 0.0
    coulomb_speed: float = 1e-4
    force_limit: float = math.inf
    resolution: float = 0.0
    x0: float = 0.0
    plant: Any = None
    home: FloatArray | None = None

    @property
    def is_master(self) -> bool:
        return self.name[0] == "m"

    @property
    def is_five_bar(self) -> bool:
        return self.plant is not None

    @property
    def suffix(self) -> str:
        return self.name[1:]


class CompoundPlant:
    """The built compound plant (schema :class:`~.schema_bilateral.CompoundPlantSpec`).

    q = the devices' coordinates in the order given; ``nv`` of them. Commands: one force per
    axis, two base torques for a five-bar (``n_u``); ``effort_limit`` (n_u,) their bounds."""

    def __init__(self, spec: sb.CompoundPlantSpec) -> None:
        self.devices: list[BuiltDevice] = []
        i = 0
        for k, d in enumerate(spec.devices):
            where = f"plant.devices[{k}]"
            if isinstance(d, sb.AxisDeviceSpec):
                b = BuiltDevice(d.name, d, i, 1, d.mass, d.damping, d.coulomb, d.coulomb_speed,
                                d.force_limit, d.resolution, d.x0)
            elif isinstance(d, sb.GearedStageSpec):
                g = GearedStage(d.motor_inertia, d.gear, d.lead, d.motor_damping,
                                d.motor_coulomb, d.torque_limit, d.encoder_counts)
                b = BuiltDevice(d.name, d, i, 1, g.mass, g.damping, g.coulomb, d.coulomb_speed,
                                g.force_limit, g.resolution, d.x0)
            else:
                b = self._five_bar(d, i, k, where)
            self.devices.append(b)
            i += b.nq
        self.nv = i
        self.five_bar = next((d for d in self.devices if d.is_five_bar), None)
        if self.five_bar is not None:
            names = [d.name for d in self.devices]
            if names != ["m", "s_x", "s_y"] or any(
                    isinstance(d.spec, sb.FiveBarDeviceSpec) for d in self.devices[1:]):
                raise ConfigError(f"plant.devices: a five-bar master works with the two stages of "
                                  f"the x-y teleoperator: devices 'm' (five_bar), 's_x', 's_y' in "
                                  f"this order (given {names})")
        self.n_u = sum(2 if d.is_five_bar else 1 for d in self.devices)

    @staticmethod
    def _five_bar(d: sb.FiveBarDeviceSpec, first: int, k: int, where: str) -> BuiltDevice:
        from ..plants.five_bar import ACTUATED, FiveBarPlant

        plant = FiveBarPlant(gravity=d.gravity, viscous_friction=d.viscous_friction,
                             coulomb_friction=d.coulomb_friction,
                             coulomb_velocity=d.coulomb_velocity, q_a0=d.q_a0,
                             tau_max=d.tau_max)
        q0, _, _ = plant.initial_state()
        home = np.asarray(plant.handle_position(q0[list(ACTUATED)]), dtype=float)
        res = 2 * math.pi / (d.encoder_counts * d.reduction) if d.encoder_counts else 0.0
        if d.encoder_counts and d.reduction < 10.0:
            warnings.warn(
                f"{where}: reduction = {d.reduction:g} with a {d.encoder_counts}-count encoder: "
                "the handle resolution is too coarse for velocity differencing at the control "
                "period (physics notes D.5: use 10:1 or more)", DesignRuleWarning, stacklevel=3)
        return BuiltDevice(d.name, d, first, FIVE_BAR_NQ, force_limit=d.tau_max, resolution=res,
                           plant=plant, home=home)

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.devices]

    def device(self, name: str) -> BuiltDevice:
        for d in self.devices:
            if d.name == name:
                return d
        raise UnknownNameError("device", name, self.names)

    @property
    def effort_limit(self) -> FloatArray:
        """Actuator bounds (n_u,): |f| [N] per axis, |tau_a| [N m] per five-bar base joint."""
        out: list[float] = []
        for d in self.devices:
            out += [d.force_limit] * (2 if d.is_five_bar else 1)
        return np.asarray(out, dtype=float)

    def initial_state(self) -> tuple[FloatArray, FloatArray, None]:
        """q_0, v_0 (nv,) (the devices at rest) and no extra state."""
        q: list[float] = []
        for d in self.devices:
            if d.is_five_bar:
                q += list(d.plant.initial_state()[0])
            else:
                q.append(d.x0)
        return np.asarray(q, dtype=float), np.zeros(self.nv), None

    def default_names(self) -> tuple[list[str], list[str]]:
        """Command names (f_<axis>, tau_a1, tau_a2) and generalized-force names (tau_<axis>,
        tau_q1, tau_e1, tau_q2, tau_e2)."""
        cmd: list[str] = []
        tau: list[str] = []
        for d in self.devices:
            if d.is_five_bar:
                tag = "" if d.name == "m" else f"_{d.name}"
                cmd += [f"tau_a1{tag}", f"tau_a2{tag}"]
                tau += [f"tau_{j}{tag}" for j in ("q1", "e1", "q2", "e2")]
            else:
                cmd.append(f"f_{d.name}")
                tau.append(f"tau_{d.name}")
        return cmd, tau

    def position_sensor(self, d: BuiltDevice) -> str:
        """The signal a device's position sensor reads (x_<name>, or q_a1 for a five-bar)."""
        return "q_a1" if d.is_five_bar else f"x_{d.name}"

    def resolution_of(self, signal: str, where: str) -> float:
        """The encoder step of the device whose position ``signal`` is (quantization =
        'encoder')."""
        for d in self.devices:
            if (d.is_five_bar and signal in ("q_a1", "q_a2")) or signal == f"x_{d.name}":
                return d.resolution
        raise ConfigError(f"{where}.quantization = 'encoder': '{signal}' is not a device position "
                          f"(x_<device>, or q_a1 / q_a2 of a five-bar; devices: "
                          f"{', '.join(self.names)})")

    def mass_scales(self, spec: Any, where: str) -> dict[str, float]:
        """Nominal / true inertia per device from ``controller.model.mass_scale``: one number,
        or a table whose keys are device names or patterns (``"m*"``, ``"s*"``); a device takes
        the value of its name, else of the first pattern it matches, else 1."""
        if not isinstance(spec, dict):
            return {n: float(spec) for n in self.names}
        out: dict[str, float] = {}
        for n in self.names:
            keys = [n] if n in spec else [k for k in spec if fnmatch.fnmatchcase(n, k)]
            out[n] = float(spec[keys[0]]) if keys else 1.0
        for k in spec:
            if not any(fnmatch.fnmatchcase(n, k) for n in self.names):
                raise UnknownNameError(f"device (or pattern) in {where}", k, self.names)
        return out


# ---------------------------------------------------------------------------------- coordinates
@dataclass(frozen=True)
class Coord:
    """A resolved coordinate: an axis device (``index`` into q) or a five-bar handle axis
    (``axis`` 0 = x, 1 = y); ``suffix`` names its force signal (F_h<suffix> / F_e<suffix>)."""

    device: BuiltDevice
    index: int | None
    axis: int | None
    suffix: str


def resolve(plant: CompoundPlant, name: str, where: str) -> Coord:
    """The coordinate ``name``: a device, or '<five-bar>.x' / '<five-bar>.y'."""
    dev, _, ax = name.partition(".")
    d = plant.device(dev) if dev in plant.names else None
    if d is None:
        raise UnknownNameError(f"coordinate of {where}", name, plant.names)
    if d.is_five_bar:
        if ax not in ("x", "y"):
            raise ConfigError(f"{where}: the five-bar '{dev}' has the coordinates '{dev}.x' and "
                              f"'{dev}.y' (its handle), not '{name}'")
        return Coord(d, None, "xy".index(ax), f"{d.suffix}_{ax}")
    if ax:
        raise ConfigError(f"{where}: '{name}': only a five-bar has '.x' / '.y' coordinates")
    return Coord(d, d.first, None, d.suffix)


class CouplingContext:
    """What coupling manifolds are built from: the plant, and the handle task of the controller
    copy being built (a five-bar master)."""

    def __init__(self, plant: CompoundPlant, handle_task: Any = None) -> None:
        self.plant = plant
        self.task = handle_task
        self.nv = plant.nv

    def coordinate(self, terms: Sequence[tuple[Coord, float]], *, offset: bool,
                   where: str) -> Coordinate | FloatArray:
        """sum_d a_d x_d as a row over q (axes only) or a :class:`Coordinate` with the handle
        task (offset: measure the handle from its initial position)."""
        row = np.zeros(self.nv)
        w = np.zeros(2)
        handle = False
        for c, a in terms:
            if c.index is not None:
                row[c.index] += a
            else:
                if c.axis is None or self.task is None:  # pragma: no cover - by construction
                    raise ConfigError(f"{where}: no handle task for '{c.device.name}'")
                w[c.axis] += a
                handle = True
        if not handle:
            return row
        home = self.plant.five_bar.home if (offset and self.plant.five_bar) else None
        return Coordinate(row, self.task, w, home)


@dataclass
class Coupling:
    """A built ``teleoperation`` objective, for the metrics: masters and slaves (coordinate
    names), weights w_i, the scalings and the force signals."""

    masters: list[str]
    slaves: list[str]
    weights: tuple[float, ...]
    alpha: float
    beta: float
    gamma: float
    kind: str
    master_forces: list[str]
    slave_forces: list[str]
    force_manifold: str

    @property
    def n_masters(self) -> int:
        return len(self.masters)

    @property
    def n_slaves(self) -> int:
        return len(self.slaves)

    def operator_force(self, i: int) -> str:
        return self.master_forces[i]

    def environment_force(self, j: int) -> str:
        return self.slave_forces[j]


def teleoperation(spec: sb.TeleoperationSpec, cc: CouplingContext,
                  where: str) -> tuple[list[Manifold], Coupling]:
    """The coupling manifolds [position rows, force rows] of a ``teleoperation`` objective."""
    plant = cc.plant
    mc = [resolve(plant, n, f"{where}.masters") for n in spec.masters]
    sc = [resolve(plant, n, f"{where}.slaves") for n in spec.slaves]
    for c, n in zip(mc, spec.masters):
        if not c.device.is_master:
            raise ConfigError(f"{where}.masters: '{n}' is not a master (names start with 'm')")
    for c, n in zip(sc, spec.slaves):
        if c.device.is_master or c.index is None:
            raise ConfigError(f"{where}.slaves: '{n}' is not a slave axis (names start with 's')")
    M, S = len(mc), len(sc)
    alpha, beta = spec.alpha, spec.beta
    g = float(spec.gamma if spec.gamma is not None else (alpha if M == 1 else 0.0))
    pairs = spec.coupling == "pairs" or (M == 1 and S == 1)
    if pairs:
        pair_modal_matrix(alpha, g)
        weights: tuple[float, ...] = (1.0,) * M
    else:
        top = Topology(M, S, tuple(spec.weights) if spec.weights is not None else ())
        multi_modal_matrix(top, alpha, g)
        weights = top.weights
    K_F = (1.0 + g / alpha) / spec.M_v
    mf = ["F_h" + c.suffix for c in mc]
    sf = ["F_e" + c.suffix for c in sc]
    pos: list[Manifold] = []
    force: list[Manifold] = []
    if pairs:
        for k, (m, sl) in enumerate(zip(mc, sc)):
            row = cc.coordinate([(m, 1.0), (sl, -alpha)], offset=True, where=where)
            pos.append(PositionCoupling(row, spec.C_x, name="x" + sl.suffix))
            if spec.force_manifold == "literal":
                if m.index is None:
                    raise ConfigError(f"{where}: the literal manifold needs an axis master")
                force.append(LiteralForceManifold(spec.C_m, spec.Q_m, beta, master_index=m.index,
                                                  nv=cc.nv, env_force=sf[k]))
                continue
            vel = cc.coordinate([(m, 1.0), (sl, g)], offset=False, where=where)
            force.append(ForceCoupling(vel, [(mf[k], 1.0), (sf[k], -beta)], K_F, spec.B_v,
                                       _damped(m, cc, where), name="F" + m.suffix))
    else:
        for sl in sc:
            terms = [(m, w) for m, w in zip(mc, weights)] + [(sl, -alpha)]
            pos.append(PositionCoupling(cc.coordinate(terms, offset=True, where=where), spec.C_x,
                                        name="x" + sl.suffix))
        for i, m in enumerate(mc):
            vel = cc.coordinate([(m, 1.0)] + [(sl, g / S) for sl in sc], offset=False,
                                where=where)
            forces = [(mf[i], 1.0)] + [(e, -weights[i] * beta) for e in sf]
            force.append(ForceCoupling(vel, forces, K_F, spec.B_v, _damped(m, cc, where),
                                       name="F" + m.suffix))
    info = Coupling(list(spec.masters), list(spec.slaves), weights, alpha, beta, g,
                    "pairs" if pairs else "multilateral", mf, sf, spec.force_manifold)
    return pos + force, info


def _damped(m: Coord, cc: CouplingContext, where: str) -> Coordinate | int:
    if m.index is not None:
        return m.index
    c = cc.coordinate([(m, 1.0)], offset=False, where=where)
    if not isinstance(c, Coordinate):  # pragma: no cover - a handle coordinate
        raise ConfigError(f"{where}: cannot damp '{m.device.name}'")
    return c


def coupling_objective(spec: Any, cc: CouplingContext, where: str) -> list[Manifold]:
    """The manifolds of the lower-level coupling objectives (position, force, literal)."""
    plant = cc.plant
    if isinstance(spec, sb.PositionCouplingSpec):
        terms = [(resolve(plant, n, f"{where}.terms"), a) for n, a in spec.terms.items()]
        return [PositionCoupling(cc.coordinate(terms, offset=True, where=where), spec.C,
                                 name=spec.name)]
    if isinstance(spec, sb.ForceCouplingSpec):
        terms = [(resolve(plant, n, f"{where}.velocity"), a) for n, a in spec.velocity.items()]
        damped = _damped(resolve(plant, spec.damped, f"{where}.damped"), cc, where)
        return [ForceCoupling(cc.coordinate(terms, offset=False, where=where),
                              list(spec.forces.items()), spec.K_F, spec.B_v, damped,
                              name=spec.name)]
    if isinstance(spec, sb.LiteralForceSpec):
        m = resolve(plant, spec.master, f"{where}.master")
        if m.index is None:
            raise ConfigError(f"{where}.master: the literal manifold needs an axis master")
        return [LiteralForceManifold(spec.C_m, spec.Q_m, spec.beta, master_index=m.index,
                                     nv=cc.nv, env_force=spec.force_signal, name=spec.name)]
    raise ConfigError(f"{where}: objective type '{spec.type}' does not apply to a compound "
                      "plant (teleoperation, position_coupling, force_coupling, literal_force "
                      "or joint tasks)")


# -------------------------------------------------------------------------------- environment
def operator_path(spec: Any, plant: CompoundPlant, d: BuiltDevice, where: str) -> HarmonicPath:
    """The operator's intended path as a :class:`HarmonicPath` (the compiled world's form)."""
    if isinstance(spec, sb.StrokePath):
        return HarmonicPath.stroke(spec.amplitude, spec.period, spec.start)
    if isinstance(spec, sb.CirclePath):
        if spec.start == "initial":
            if d.home is None:
                raise ConfigError(f"{where}.start = 'initial' is the handle of a five-bar; give "
                                  "the start point")
            start: Any = d.home
        else:
            start = spec.start
        return HarmonicPath.circle(start, spec.radius, spec.period)
    if isinstance(spec, sb.HarmonicPathSpec):
        return HarmonicPath(spec.center, spec.sin_amplitude, spec.cos_amplitude, spec.omega)
    if isinstance(spec, sb.SinusoidPath):
        # offset + A cos(w t + phi) = offset - A sin(phi) sin(w t) + A cos(phi) cos(w t)
        amp = np.asarray(spec.amplitude, dtype=float)
        ph = np.asarray(spec.phase, dtype=float)
        return HarmonicPath(spec.offset, -amp * np.sin(ph), amp * np.cos(ph), spec.omega)
    return HarmonicPath(spec.value, 0.0, 0.0, 0.0)  # constant


def environment(exp: s.Experiment, plant: CompoundPlant) -> tuple[dict[str, Operator],
                                                                  dict[str, UnilateralSpring]]:
    """The operators (by master device) and the walls (by slave device)."""
    ops: dict[str, Operator] = {}
    walls: dict[str, UnilateralSpring] = {}
    for k, e in enumerate(exp.environment):
        where = f"environment[{k}]"
        if isinstance(e, sb.OperatorSpec):
            d = plant.device(e.device) if e.device in plant.names else None
            if d is None:
                raise UnknownNameError(f"device of {where}", e.device, plant.names)
            if not d.is_master or e.device in ops:
                raise ConfigError(f"{where}: one operator per master device ('{e.device}' "
                                  f"{'is not a master' if not d.is_master else 'has one'})")
            path = operator_path(e.path, plant, d, f"{where}.path")
            dim = 2 if d.is_five_bar else 1
            if path.dim != dim:
                raise ConfigError(f"{where}.path: {path.dim} axes, but '{e.device}' moves in "
                                  f"{dim}")
            ops[e.device] = Operator(e.stiffness, e.damping, path)
        elif isinstance(e, s.SpringContact):
            if e.device is None or e.device not in plant.names:
                raise UnknownNameError(f"device of {where} (a wall on a compound plant names "
                                       "the slave it stops)", str(e.device), plant.names)
            if plant.device(e.device).is_master or e.device in walls:
                raise ConfigError(f"{where}: one wall per slave device ('{e.device}')")
            walls[e.device] = UnilateralSpring(e.x_e, e.k_e, e.c_e, t_on=e.t_on)
        else:
            raise ConfigError(f"{where}: a compound plant takes 'operator' and 'spring_contact' "
                              f"(walls), not '{e.type}'")
    return ops, walls


def world(exp: s.Experiment, plant: CompoundPlant, ops: dict[str, Operator],
          walls: dict[str, UnilateralSpring]) -> Any:
    """The simulated world of the compound plant."""
    axes = [AxisDevice(d.name, d.mass, d.damping, d.coulomb, d.coulomb_speed,
                       operator=ops.get(d.name), wall=walls.get(d.name), x0=d.x0)
            for d in plant.devices if not d.is_five_bar]
    fb = plant.five_bar
    if fb is None:
        return CoupledAxesWorld(axes)
    from ..sim.bilateral_world import TeleoperatorWorld
    from ..sim.constrained_world import ConstrainedWorld

    if fb.name not in ops:
        raise ConfigError("environment: the five-bar master needs an 'operator' on 'm'")
    sim = exp.simulation
    master = ConstrainedWorld(fb.plant, baumgarte=sim.baumgarte, projection=sim.projection,
                              projection_tol=sim.projection_tol)
    return TeleoperatorWorld(master, CoupledAxesWorld(axes), ops[fb.name])


# ---------------------------------------------------------------------------------- design rules
def handle_inertia_max(plant: Any, model: Any, path: HarmonicPath, n: int = 16) -> float:
    """Largest eigenvalue [kg] of the nominal handle inertia Lambda = (J_P P J_P^T)^-1 at n
    points of the operator's path over one period (the design rule M_v > master inertia)."""
    from ..plants.five_bar import inverse_kinematics

    _, v0, _ = plant.initial_state()
    period = 2.0 * math.pi / path.omega if path.omega > 0 else 0.0
    hi = 0.0
    for t in np.linspace(0.0, period, n, endpoint=False):
        P = path.evaluate([float(t)])[0][0]
        try:
            q = plant.closed_configuration(inverse_kinematics(P))
        except ModelError as exc:
            raise ParameterError("operator path", P.round(4).tolist(),
                                 f"a handle path inside the five-bar's workspace [m] ({exc})"
                                 ) from None
        ms = model.evaluate(q, v0)
        J = model.frame_jacobian(ms, model.frame_id("handle"))[:2]
        hi = max(hi, float(np.linalg.eigvalsh(np.linalg.inv(J @ ms.P @ J.T))[-1]))
    return hi


def design_checks(spec: sb.TeleoperationSpec, info: Coupling, law: Any, row0: int, dim: int,
                  exp: s.Experiment, plant: CompoundPlant, scales: dict[str, float],
                  ops: dict[str, Operator], walls: dict[str, UnilateralSpring],
                  master_model: Any, where: str) -> dict[str, float]:
    """The design rules of physics notes D.2 (:func:`~slidingmodes.manifolds.bilateral.
    check_design`) for a teleoperation objective whose rows start at ``row0`` of a level of
    dimension ``dim`` with reaching law ``law``."""
    if not isinstance(law, s.LinearLaw):
        raise ConfigError(f"{where}: design_checks need a linear reaching law on the level "
                          "(Psi = D sigma); set design_checks = false for another law")
    S, M = info.n_slaves, info.n_masters
    D = np.broadcast_to(np.asarray(law.D, dtype=float), (dim,))
    D_x, D_F = float(np.max(D[row0:row0 + S])), float(np.max(D[row0 + S:row0 + S + M]))
    T = exp.timing.control_period
    mdevs = [resolve(plant, n, where).device for n in info.masters]
    sig = plant.position_sensor(mdevs[0])
    sens = [x for x in exp.sensors if x.signal == sig]
    if not sens:
        raise ConfigError(f"sensors: no position sensor of the master ('{sig}')")
    per = sens[0].period if sens[0].period is not None else T
    n_avg = round(T / per) if sens[0].average else 1
    nominal = []
    for d in mdevs:
        if d.is_five_bar:
            nominal.append(handle_inertia_max(d.plant, master_model, ops[d.name].path))
        else:
            nominal.append(d.mass * scales[d.name])
    held = [ops[d.name] for d in mdevs if d.name in ops]
    C_h = max((o.stiffness for o in held), default=0.0)
    B_h = min((o.damping for o in held), default=0.0)
    k_e = sum(walls[n].k_e for n in info.slaves if n in walls)
    return check_design(T=T, n_avg=n_avg, C_x=spec.C_x, D_x=D_x, D_F=D_F, M_v=spec.M_v,
                        m_m_nominal=max(nominal), B_v=spec.B_v, B_h=B_h, C_h=C_h, k_e=k_e,
                        alpha=info.alpha, beta=info.beta,
                        link_delay=exp.simulation.link.delay, mass_ratio=max(scales.values()))


# ------------------------------------------------------------------------------------ building
COUPLINGS = (sb.TeleoperationSpec, sb.PositionCouplingSpec, sb.ForceCouplingSpec,
             sb.LiteralForceSpec)


def build_compound(exp: s.Experiment, pspec: sb.CompoundPlantSpec, tools: Any) -> dict[str, Any]:
    """Every object of a compound-plant experiment (see :func:`.build.build_experiment`);
    ``tools``: the builder module (laws, estimators, saturations, joint-task objectives)."""
    plant = CompoundPlant(pspec)
    c = exp.controller
    if c.position_signal != "q" or c.velocity_signal is not None:
        raise ConfigError("controller: a compound plant's positions q are assembled by the world "
                          "from the position sensors: position_signal = 'q', no velocity_signal")
    if exp.timing.record != "control" or exp.simulation.engine == "reference":
        raise ConfigError("timing.record / simulation.engine: a compound plant runs the sampled "
                          "loop of the sites (record = 'control', engine 'auto' or 'compiled')")
    scales = plant.mass_scales(c.model.mass_scale, "controller.model.mass_scale")
    ops, walls = environment(exp, plant)
    w = world(exp, plant, ops, walls)
    T = exp.timing.control_period
    lk = exp.simulation.link
    link = Link(lk.delay, lk.loss, lk.seed)
    link.delay_steps(T)
    cmd_default, tau_default = plant.default_names()
    couplings: list[Coupling] = []
    checked: list[dict[str, float]] = []

    def factory(first: bool = False) -> tuple[SlidingModeController, Any, list[Level], Any]:
        mdl, task, master_model = _model(plant, scales)
        cc = CouplingContext(plant, task)
        start = tools.InitialState(plant, mdl, T)
        levels = []
        for i, lv in enumerate(exp.levels):
            mans: list[Manifold] = []
            to_check: list[tuple[sb.TeleoperationSpec, Coupling, int, str]] = []
            for j, o in enumerate(lv.objectives):
                where = f"levels[{i}].objectives[{j}]"
                if isinstance(o, sb.TeleoperationSpec):
                    made, info = teleoperation(o, cc, where)
                    if first:
                        couplings.append(info)
                        if o.design_checks:
                            to_check.append((o, info, sum(m.dim for m in mans), where))
                    mans += made
                elif isinstance(o, COUPLINGS):
                    mans += coupling_objective(o, cc, where)
                elif isinstance(o.task, s.JointTaskSpec):
                    mans.append(tools.objective(o, mdl, plant.nv, True, start, where=where))
                else:
                    raise ConfigError(f"{where}: a compound plant takes coupling objectives and "
                                      "joint tasks")
            dim = sum(m.dim for m in mans)
            for o, info, row0, where in to_check:
                checked.append(design_checks(o, info, lv.law, row0, dim, exp, plant, scales,
                                             ops, walls, master_model, where))
            levels.append(Level(lv.name, mans, tools.law(lv.law)))
        act = _actuation(c.actuation, plant, mdl, master_model, tools)
        ctrl = SlidingModeController(
            mdl, levels, estimator=tools.estimator(c.estimator), actuation=act, period=T,
            position_signal="q", command_names=c.command_names or cmd_default,
            torque_names=c.torque_names or tau_default, rank_tol=c.rank_tol, damping=c.damping)
        return ctrl, act, levels, mdl

    controller, act, levels, mdl = factory(first=True)
    sites = _sites(w, plant, link, lk.split, controller, factory)
    sensors = [Sensor(x.signal, name=x.name, period=x.period,
                      quantization=(plant.resolution_of(x.signal, f"sensors[{k}]")
                                    if x.quantization == "encoder" else float(x.quantization)),
                      noise_std=x.noise_std, average=x.average, faults=tuple(x.faults))
               for k, x in enumerate(exp.sensors)]
    labels = [x.label for x in sensors]
    missing = [lb for lb in w.position_labels() if lb not in labels]
    if missing:
        raise ConfigError(f"sensors: a compound plant needs a position sensor of every device "
                          f"(missing {', '.join(missing)}; measured {', '.join(labels)})")
    for x in sensors:
        w.signal_owner(x.signal)  # every sensor reads a signal of one device
    periods = [x.period if x.period is not None else T for x in exp.sensors]
    timing = Timing(T, min(periods) / exp.timing.substeps, exp.timing.duration)
    _sensor_schedule(sensors, timing)  # periods dividing T, checked before the run
    q0, v0, _ = plant.initial_state()
    tau_init = _initial_force(c.initial_force, plant, mdl, w, q0, v0)
    return {"plant": plant, "model": mdl, "world": w, "controller": controller, "actuation": act,
            "sensors": sensors, "timing": timing, "tau_init": tau_init, "levels": levels,
            "table": None, "sites": sites, "link": link, "couplings": couplings,
            "operators": ops, "walls": walls, "bounds": plant.effort_limit.tolist(),
            "design": checked}


def _model(plant: CompoundPlant, scales: dict[str, float]) -> tuple[Any, Any, Any]:
    """(controller model, handle task or None, five-bar nominal model or None): a fresh copy."""
    fb = plant.five_bar
    if fb is None:
        from ..control.model import ConstantInertiaModel

        masses = [d.mass * scales[d.name] for d in plant.devices]
        return ConstantInertiaModel(np.diag(np.asarray(masses, dtype=float))), None, None
    from ..plants.five_bar import ConstrainedRigidBodyModel
    from ..scenarios.bilateral_xy import HandleTask, TeleoperatorModel

    mm = fb.plant.nominal_model(mass_scale=scales[fb.name])
    if not isinstance(mm, ConstrainedRigidBodyModel):  # pragma: no cover - by construction
        raise ConfigError("the five-bar's nominal model must be constrained")
    model = TeleoperatorModel(mm, [d.mass * scales[d.name] for d in plant.devices[1:]])
    return model, HandleTask(mm, model.nv), mm


def _actuation(spec: Any, plant: CompoundPlant, mdl: Any, master_model: Any, tools: Any) -> Any:
    sat = tools.saturation(spec.saturation, plant)
    fb = plant.five_bar
    if fb is None:
        if not isinstance(spec, s.DirectActuation):
            raise ConfigError("controller.actuation: a compound plant of axes takes 'direct' "
                              "(one force per device)")
        return tools.DirectAct(sat)
    if not isinstance(spec, s.ConstrainedActuationSpec):
        raise ConfigError("controller.actuation: a five-bar master takes 'constrained' (its base "
                          "torques tau_a = J_r^T F; the stages' forces directly)")
    from ..control.constrained_actuation import ConstrainedActuation
    from ..plants.five_bar import ACTUATED
    from ..scenarios.bilateral_xy import TeleoperatorActuation

    q0, _, _ = fb.plant.initial_state()
    return TeleoperatorActuation(ConstrainedActuation(master_model, ACTUATED, q_ref=q0),
                                 saturation=sat)


def _sites(w: Any, plant: CompoundPlant, link: Link, split: bool, first: SlidingModeController,
           factory: Callable[..., Any]) -> list[Site]:
    """One central site, or master side + slave side when split (or the link is not ideal)."""
    if split or not link.ideal:
        names = w.names
        masters = [i for i, nm in enumerate(names) if nm.startswith("m")]
        slaves = [i for i, nm in enumerate(names) if not nm.startswith("m")]
        return [Site("master", first, masters), Site("slave", factory()[0], slaves)]
    return [Site("central", first, list(range(w.n_devices)))]


def _initial_force(spec: Any, plant: CompoundPlant, mdl: Any, w: Any, q0: FloatArray,
                   v0: FloatArray) -> FloatArray:
    nv = plant.nv
    if spec == "zero":
        return np.zeros(nv)
    if spec == "model":
        return np.array(mdl.evaluate(q0, v0).n, dtype=float)
    if spec == "hold":
        if plant.five_bar is not None:
            raise ConfigError("controller.initial_force = 'hold' is for compound plants of axes "
                              "(use 'zero' or the values)")
        Fh, Fe = w.interaction_forces(0.0, w.initial_state())
        return np.asarray(Fe - Fh, dtype=float)
    tau = np.asarray(spec, dtype=float)
    if tau.shape != (nv,):
        raise ParameterError("controller.initial_force", spec,
                             f"'hold', 'zero', 'model' or {nv} values [N or N m]")
    return tau
