"""Schema of teleoperation experiments: compound plants of devices, operators, couplings, links.

Bilateral and multilateral control (Sec. III-E; physics notes D) in a scenario file is made of
general parts that combine:

* a **compound plant** (``plant.type = "compound"``): several devices as one plant (eq. (13)),
  each a linear ``axis``, a ``geared_stage`` (a motor on a gear and a lead screw, reflected to the
  stage) or a ``five_bar`` (the x-y master of physics notes D.5). A device named ``m...`` is a
  master, ``s...`` a slave; its signals are ``x_<name>``, ``v_<name>`` and its interaction force
  ``F_h<suffix>`` (operator on a master) or ``F_e<suffix>`` (slave on its wall), suffix = the
  name without its first letter (``m1`` -> ``F_h1``, ``s`` -> ``F_e``);
* an **operator** in ``[[environment]]``: an impedance C_h + B_h s holding a master (or a
  five-bar's handle) along an intended path x_h(t) the controller does not know (physics notes
  D.2), and walls (``spring_contact`` with ``device``) on the slaves;
* **coupling objectives**: ``teleoperation`` (the position couplings zeta_x = sum_i w_i x_mi -
  alpha x_s and the force couplings zeta_F = F_h - w beta F_e set at the acceleration level with
  a virtual tool M_v, B_v, for a pair, several masters sharing a slave or one master driving
  several slaves; or per-axis pairs), and the parts it is made of (``position_coupling``,
  ``force_coupling``, the paper's ``literal_force`` manifold (40));
* a **link** in ``[simulation.link]``: one-way delay, packet loss, seed, and whether the
  controller runs centralized or split into a master side and a slave side.

A *coordinate* of a compound plant is a device name (an axis or stage: its position x [m]) or
``<five-bar>.x`` / ``<five-bar>.y``: the five-bar's handle point minus its initial position [m].
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, StrictBool, model_validator

from .schema_base import Spec, f

# ------------------------------------------------------------------------------------- devices
NAME_DOC = ("device name: 'm...' a master, 's...' a slave (signals x_<name>, v_<name>, and "
            "F_h<suffix> or F_e<suffix>, suffix = the name without its first letter)")


class AxisDeviceSpec(Spec):
    """A linear axis, m x'' + b x' + F_c tanh(x'/v_s) = f + F_h - F_e (physics notes D.2)."""

    type: Literal["axis"]
    name: str = f(..., "1", NAME_DOC)
    mass: float = f(..., "kg", "mass m", gt=0)
    damping: float = f(0.0, "N s/m", "viscous friction b", ge=0)
    coulomb: float = f(0.0, "N", "Coulomb friction F_c (smoothed by tanh(x'/v_s))", ge=0)
    coulomb_speed: float = f(1e-4, "m/s", "tanh smoothing speed v_s", gt=0)
    force_limit: float = f(math.inf, "N", "actuator bound |f| (inf: none); read by "
                           "saturation = { type = 'effort' }", gt=0)
    resolution: float = f(0.0, "m", "encoder step of its position (0: ideal); read by a sensor "
                          "with quantization = 'encoder'", ge=0)
    x0: float = f(0.0, "m", "initial position (at rest)")


class GearedStageSpec(Spec):
    """A motor of inertia J on a gear N and a lead screw of lead l, seen at the stage (physics
    notes D.3): r = l / (2 pi N) per motor radian, m = J / r^2, b = b_mot / r^2, F_c = tau_c / r,
    |f| <= tau_max / r, and an encoder of n counts per motor revolution resolves 2 pi r / n."""

    type: Literal["geared_stage"]
    name: str = f(..., "1", NAME_DOC)
    motor_inertia: float = f(..., "kg m^2", "motor + gear inertia J", gt=0)
    gear: float = f(..., "1", "gear reduction N", gt=0)
    lead: float = f(..., "m", "lead-screw lead per revolution l", gt=0)
    motor_damping: float = f(0.0, "N m s/rad", "viscous friction at the motor", ge=0)
    motor_coulomb: float = f(0.0, "N m", "Coulomb friction at the motor", ge=0)
    torque_limit: float = f(math.inf, "N m", "motor torque bound (inf: none)", gt=0)
    encoder_counts: int = f(0, "1/rev", "encoder counts per motor revolution (0: ideal)", ge=0)
    coulomb_speed: float = f(1e-4, "m/s", "tanh smoothing speed v_s at the stage", gt=0)
    x0: float = f(0.0, "m", "initial position (at rest)")


class FiveBarDeviceSpec(Spec):
    """The five-bar closed chain of physics notes D.5 as the master of a compound plant (its
    coordinates ``<name>.x``, ``<name>.y`` are the handle point minus its initial position)."""

    type: Literal["five_bar"]
    name: str = f("m", "1", NAME_DOC)
    gravity: list[float] = f([0.0, 0.0, -9.81], "m/s^2", "gravity vector (x-y is the plane)")
    viscous_friction: float = f(2e-4, "N m s/rad", "viscous friction of the base joints", ge=0)
    coulomb_friction: float = f(5e-3, "N m", "Coulomb friction of the base joints", ge=0)
    coulomb_velocity: float = f(1e-2, "rad/s", "tanh smoothing speed", gt=0)
    q_a0: list[float] | None = f(None, "rad", "initial base angles (default home 110, 70 deg)")
    tau_max: float = f(2.0, "N m", "joint torque bound |tau_a|", gt=0)
    reduction: float = f(10.0, "1", "motor / joint reduction of the transmission", gt=0)
    encoder_counts: int = f(0, "1/rev", "encoder counts per motor revolution (0: ideal); the "
                            "joint resolution is 2 pi / (counts reduction)", ge=0)


DeviceSpec = Annotated[AxisDeviceSpec | GearedStageSpec | FiveBarDeviceSpec,
                       Field(discriminator="type")]


class CompoundPlantSpec(Spec):
    """Several devices as one plant (eq. (13)): their generalized coordinates side by side in the
    order given (an axis: x; a five-bar: its four joints), a block-diagonal inertia. The devices
    do not touch each other: they interact through the controller and the environment."""

    type: Literal["compound"]
    devices: list[DeviceSpec] = f(..., "1", "the devices, masters and slaves", min_length=2)

    @model_validator(mode="after")
    def _names(self) -> CompoundPlantSpec:
        names = [d.name for d in self.devices]
        if len(set(names)) != len(names):
            raise ValueError(f"device names must be distinct (given {names})")
        for n in names:
            if not n or n[0] not in "ms" or "." in n:
                raise ValueError(f"device name '{n}' must start with 'm' (master) or 's' "
                                 "(slave) and contain no '.'")
        return self


# ------------------------------------------------------------------------------------ operator
class StrokePath(Spec):
    """x_h = start + amplitude (1 - cos(2 pi t / period)): the 1-DOF back-and-forth stroke."""

    type: Literal["stroke"]
    amplitude: float = f(..., "m", "half the stroke (peak excursion 2 amplitude)", gt=0)
    period: float = f(..., "s", "period of the stroke", gt=0)
    start: float = f(0.0, "m", "where the path starts")


class CirclePath(Spec):
    """x_h = start + radius (sin w t, 1 - cos w t), w = 2 pi / period: a circle through start."""

    type: Literal["circle"]
    start: list[float] | Literal["initial"] = f(
        "initial", "m", "where the circle starts (2-D); 'initial': the handle's initial position")
    radius: float = f(..., "m", "radius", ge=0)
    period: float = f(..., "s", "time of one turn", gt=0)


class HarmonicPathSpec(Spec):
    """x_h = center + sin_amplitude sin(omega t) + cos_amplitude cos(omega t), per axis."""

    type: Literal["harmonic"]
    center: float | list[float] = f(..., "m", "c, per axis")
    sin_amplitude: float | list[float] = f(0.0, "m", "a, per axis")
    cos_amplitude: float | list[float] = f(0.0, "m", "b, per axis")
    omega: float = f(0.0, "rad/s", "angular rate", ge=0)


class SinusoidPath(Spec):
    """x_h = offset + amplitude cos(omega t + phase), per axis (a sinusoid reference)."""

    type: Literal["sinusoid"]
    offset: float | list[float] = f(0.0, "m", "offset")
    amplitude: float | list[float] = f(..., "m", "amplitude")
    omega: float = f(..., "rad/s", "angular frequency", ge=0)
    phase: float | list[float] = f(0.0, "rad", "phase")


class ConstantPath(Spec):
    """x_h = value: the operator holds still."""

    type: Literal["constant"]
    value: float | list[float] = f(..., "m", "the held position")


PathSpec = Annotated[StrokePath | CirclePath | HarmonicPathSpec | SinusoidPath | ConstantPath,
                     Field(discriminator="type")]


class OperatorSpec(Spec):
    """A human operator holding a master: F_h = C_h (x_h(t) - x) + B_h (x_h'(t) - x') along an
    intended path x_h(t) unknown to the controller (physics notes D.2: the paper's Z_m = C_m +
    Q_m s as the operator's impedance). On a five-bar it holds the handle (2-D, isotropic)."""

    type: Literal["operator"]
    device: str = f(..., "1", "the master device it holds")
    stiffness: float = f(..., "N/m", "operator stiffness C_h (paper: C_m = 5000)", gt=0)
    damping: float = f(..., "N s/m", "operator damping B_h (paper: Q_m = 25)", gt=0)
    path: PathSpec


# ----------------------------------------------------------------------------------- couplings
COORD_DOC = ("coordinates: a device name (its position) or '<five-bar>.x' / '<five-bar>.y' "
             "(the handle point minus its initial position)")


class TeleoperationSpec(Spec):
    """Transparency couplings (physics notes D.2), their rows stacked in the level: position rows
    first (one per slave), then force rows (one per master).

    ``coupling = "multilateral"``: M masters with weights w_i (sum 1) and S slaves; slave j
    follows the weighted masters, zeta_x,j = sum_i w_i x_mi - alpha x_sj, and master i feels its
    share, zeta_F,i = F_h,i - w_i beta sum_j F_e,j, set at the acceleration level,
    sigma_F,i = (x_mi' + gamma mean_j x_sj') - K_F Integral(zeta_F,i - B_v x_mi') dt with
    K_F = (1 + gamma/alpha)/M_v. M = S = 1 is the bilateral pair. ``coupling = "pairs"``:
    master coordinate k with slave k (the x-y teleoperator: handle x with stage x, y with y).
    ``force_manifold = "literal"`` replaces the force row of a pair by the paper's printed (40),
    sigma_F = C_m x_m + Q_m x_m' + beta F_e, which fails (physics notes D.1)."""

    type: Literal["teleoperation"]
    masters: list[str] = f(..., "1", f"master {COORD_DOC}", min_length=1)
    slaves: list[str] = f(..., "1", "slave devices", min_length=1)
    coupling: Literal["multilateral", "pairs"] = f("multilateral", "1", "topology (docstring)")
    weights: list[float] | None = f(None, "1", "shares w_i of the masters, each > 0, summing to "
                                    "1 (multilateral; default equal shares)")
    alpha: float = f(..., "1", "position scaling x_m / x_s (paper: 20/3)", gt=0)
    beta: float = f(..., "1", "force scaling: the operator feels beta F_e (paper: 1)", gt=0)
    gamma: float | None = f(None, "1", "slave weight of the force modes (default: alpha for a "
                            "single master, 0 for several, where it must be 0); alpha + gamma "
                            "!= 0")
    C_x: float = f(..., "1/s", "position-manifold slope C_x", gt=0)
    M_v: float = f(..., "kg", "virtual tool mass M_v = (1 + gamma/alpha)/K_F", gt=0)
    B_v: float = f(..., "N s/m", "virtual tool damping B_v", ge=0)
    force_manifold: Literal["consistent", "literal"] = f(
        "consistent", "1", "force row: 'consistent' (physics notes D.2) or 'literal' (the "
        "paper's (40), a single pair only; fails)")
    C_m: float = f(5000.0, "N/m", "C_m of the literal manifold", gt=0)
    Q_m: float = f(25.0, "N s/m", "Q_m of the literal manifold", gt=0)
    design_checks: StrictBool = f(True, "1", "check the design rules of physics notes D.2 before "
                                  "the run: M_v above the master's nominal inertia (an error), "
                                  "the damping margin (a warning); the sampled loops' stability "
                                  "is the linearized loop's (slidingmodes analyze)")

    @model_validator(mode="after")
    def _shape(self) -> TeleoperationSpec:
        if self.coupling == "pairs" and len(self.masters) != len(self.slaves):
            raise ValueError(f"coupling 'pairs' needs as many masters as slaves (given "
                             f"{len(self.masters)} and {len(self.slaves)})")
        if self.weights is not None and len(self.weights) != len(self.masters):
            raise ValueError(f"{len(self.masters)} weights needed, one per master")
        if self.force_manifold == "literal" and (len(self.masters), len(self.slaves)) != (1, 1):
            raise ValueError("force_manifold 'literal' is the paper's pair: one master, one slave")
        return self


class PositionCouplingSpec(Spec):
    """sigma = C zeta + zeta', zeta = sum_d a_d x_d (a position coupling, eq. (40) S_x)."""

    type: Literal["position_coupling"]
    name: str = f("x", "1", "records zeta_<name>")
    terms: dict[str, float] = f(..., "1", f"coefficient a_d of each coordinate ({COORD_DOC})",
                                min_length=1)
    C: float = f(..., "1/s", "slope C_x", gt=0)


class ForceCouplingSpec(Spec):
    """sigma = c' - K_F [Integral(sum_j b_j F_j) dt - B_v (x_d - x_d(0))], c = sum_d c_d x_d: a
    force coupling at the acceleration level (physics notes D.2)."""

    type: Literal["force_coupling"]
    name: str = f("F", "1", "records zeta_<name> = sum_j b_j F_j")
    velocity: dict[str, float] = f(..., "1", f"coefficient c_d of each coordinate ({COORD_DOC})",
                                   min_length=1)
    forces: dict[str, float] = f(..., "1", "coefficient b_j of each measured force signal",
                                 min_length=1)
    K_F: float = f(..., "1/kg", "force gain K_F", gt=0)
    B_v: float = f(..., "N s/m", "virtual tool damping B_v", ge=0)
    damped: str = f(..., "1", "the coordinate B_v acts on (the master)")


class LiteralForceSpec(Spec):
    """The paper's printed force manifold (40): sigma_F = C_m x_m + Q_m x_m' + beta F_e."""

    type: Literal["literal_force"]
    name: str = f("F", "1", "records zeta_<name>")
    master: str = f(..., "1", "the master axis device")
    C_m: float = f(5000.0, "N/m", "C_m of Z_m = C_m + Q_m s", gt=0)
    Q_m: float = f(25.0, "N s/m", "Q_m", gt=0)
    beta: float = f(..., "1", "force scaling", gt=0)
    force_signal: str = f("F_e", "1", "the measured environment force")


# ---------------------------------------------------------------------------------------- link
class LinkSpec(Spec):
    """The communication link between the master side and the slave side (compound plants)."""

    delay: float = f(0.0, "s", "one-way delay (a multiple of the control period)", ge=0)
    loss: float = f(0.0, "1", "packet-loss probability", ge=0, lt=1)
    seed: int = f(0, "1", "seed of the packet losses")
    split: StrictBool = f(False, "1", "run the master side and the slave side as two "
                          "controllers over the link (automatic when delay or loss > 0)")
