"""The built compound plant of a teleoperation experiment: its devices (axes, geared stages, a
five-bar master), where they sit in q, their bounds and encoders; the operators, walls and the
simulated world (:mod:`.schema_bilateral`)."""

from __future__ import annotations

import fnmatch
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..environment.contact import UnilateralSpring
from ..environment.operator import HarmonicPath, Operator
from ..errors import ConfigError, UnknownNameError, nearest_first
from ..manifolds.bilateral import DesignRuleWarning
from ..sim.bilateral_world import AxisDevice, CoupledAxesWorld, GearedStage
from . import schema as s
from . import schema_bilateral as sb

#: the five-bar's joint velocities in q (base 1, elbow 1, base 2, elbow 2), actuated 0 and 2
FIVE_BAR_NQ = 4


def unknown_device(where: str, name: str, names: list[str], kind: str = "device") -> ConfigError:
    """A name that is no device of the plant: the field, the name and the devices (nearest
    first)."""
    return ConfigError(f"{where}: unknown {kind} '{name}'; devices: "
                       f"{', '.join(nearest_first(name, names))}")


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
                raise unknown_device(f"{where}.{k}", k, self.names, "device or pattern")
        return out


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
                raise unknown_device(f"{where}.device", e.device, plant.names)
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
                raise unknown_device(f"{where}.device", str(e.device), plant.names,
                                     "device (a wall on a compound plant names its slave)")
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
