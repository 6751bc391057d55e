"""The schema of experiment files (TOML), validated with pydantic; unknown keys are rejected.

An experiment is the plant, its environment, the sensors, the timing, the controller (model,
estimator, actuation and bounds) and the objectives level by level, plus the metrics. Every
component table has a ``type`` key choosing its kind; every number is SI (the unit of each field
is in its description, and schema errors quote it). See ``examples/*.toml`` for commented files.

The same models describe built-in scenarios: ``slidingmodes export NAME`` writes them out.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, StrictBool, field_validator, model_validator

from .schema_base import Spec, Vec, f
from .schema_bilateral import (
    CompoundPlantSpec,
    ForceCouplingSpec,
    LinkSpec,
    LiteralForceSpec,
    OperatorSpec,
    PositionCouplingSpec,
    TeleoperationSpec,
)
from .schema_controller import (
    ActuationSpec,
    ClipSat,
    ConstrainedActuationSpec,
    ControllerSpec,
    DirectActuation,
    DobSpec,
    EffortSat,
    EqControlSpec,
    EstimatorSpec,
    ExactSpec,
    GainActuation,
    ModelSpec,
    NoEstimateSpec,
    NormSat,
    NoSat,
    SatSpec,
    SelectEstimatorSpec,
    SelectSatSpec,
    TaskObserverSpec,
)
from .schema_limits import LimitsSpec

__all__ = [
    "ActuationSpec",
    "ClipSat",
    "CompoundPlantSpec",
    "ConstrainedActuationSpec",
    "ControllerSpec",
    "DirectActuation",
    "DobSpec",
    "EffortSat",
    "EqControlSpec",
    "EstimatorSpec",
    "ExactSpec",
    "Experiment",
    "ForceCouplingSpec",
    "GainActuation",
    "LimitsSpec",
    "LinkSpec",
    "LiteralForceSpec",
    "ModelSpec",
    "NoEstimateSpec",
    "NoSat",
    "NormSat",
    "OperatorSpec",
    "PositionCouplingSpec",
    "SatSpec",
    "SelectEstimatorSpec",
    "SelectSatSpec",
    "Spec",
    "TaskObserverSpec",
    "TeleoperationSpec",
    "Vec",
    "f",
]


def origin_field() -> Any:
    """``reference_origin`` of an objective (see :class:`TrackingSpec`)."""
    return f("absolute", "1",
             "'initial': the reference gives offsets from the task coordinates at the plant's "
             "initial configuration, x_ref(t) = x(q_0) + r(t) (a path that starts where the "
             "robot is); 'absolute': x_ref(t) = r(t)")


Initial = Literal["initial"]


# --------------------------------------------------------------------------------- references
class ConstantRef(Spec):
    type: Literal["constant"]
    value: Vec = f(..., "unit of the task", "the constant value")


class SinusoidRef(Spec):
    """offset + amplitude cos(omega t + phase), componentwise."""

    type: Literal["sinusoid"]
    offset: Vec = f(0.0, "unit of the task", "offset")
    amplitude: Vec = f(..., "unit of the task", "amplitude")
    omega: Vec = f(..., "rad/s", "angular frequency")
    phase: Vec = f(0.0, "rad", "phase")


class CircleRef(Spec):
    """center + radius (cos(omega t + phase) u + sin(omega t + phase) w)."""

    type: Literal["circle"]
    center: list[float] = f(..., "m", "centre (2-D or 3-D)")
    radius: float = f(..., "m", "radius", ge=0)
    omega: float = f(..., "rad/s", "angular rate")
    phase: float = f(0.0, "rad", "phase")
    u: list[float] | None = f(None, "1", "first in-plane direction (default x)")
    w: list[float] | None = f(None, "1", "second in-plane direction (default y)")


class WaypointsRef(Spec):
    """C2 cubic spline through waypoints, zero end velocities."""

    type: Literal["waypoints"]
    times: list[float] = f(..., "s", "strictly increasing times")
    points: list[list[float]] | list[float] = f(..., "unit of the task", "one waypoint per time")


class RampRef(Spec):
    """Quintic transition from start to end over [t0, t0 + duration]."""

    type: Literal["ramp"]
    start: Vec = f(..., "unit of the task", "value before t0")
    end: Vec = f(..., "unit of the task", "value after t0 + duration")
    t0: float = f(0.0, "s", "start time")
    duration: float = f(..., "s", "transition time", gt=0)


class SumRef(Spec):
    type: Literal["sum"]
    parts: list[RefSpec] = f(..., "1", "references added together")


RefSpec = Annotated[
    ConstantRef | SinusoidRef | CircleRef | WaypointsRef | RampRef | SumRef,
    Field(discriminator="type"),
]
SumRef.model_rebuild()


# ------------------------------------------------------------------------------------- plants
class AxisPlant(Spec):
    """m x'' + b x' + k x + a_s sin x + F_c tanh(x'/v_s) + sum A sin(w t + phi) = f."""

    type: Literal["axis"]
    mass: float = f(..., "kg", "mass m", gt=0)
    damping: float = f(0.0, "N s/m", "viscous damping b", ge=0)
    stiffness: float = f(0.0, "N/m", "stiffness k", ge=0)
    sin_gain: float = f(0.0, "N", "a_s of the a_s sin(x) term")
    coulomb: float = f(0.0, "N", "Coulomb friction F_c", ge=0)
    coulomb_speed: float = f(1e-4, "m/s", "tanh smoothing speed v_s", gt=0)
    disturbances: list[tuple[float, float, float]] = f(
        [], "N, rad/s, rad", "up to 4 terms [A, w, phi] of A sin(w t + phi)")
    x0: float = f(0.0, "m", "initial position")
    v0: float = f(0.0, "m/s", "initial velocity")


class PiezoPlant(Spec):
    """PZT stack with amplifier lag and Bouc-Wen hysteresis (physics notes C.1)."""

    type: Literal["piezo"]
    stroke: float = f(60e-6, "m", "stroke at v_max", gt=0)
    blocking_force: float = f(800.0, "N", "blocking force", gt=0)
    v_max: float = f(150.0, "V", "voltage of the full stroke", gt=0)
    mass: float = f(0.05, "kg", "effective mass", gt=0)
    damping_ratio: float = f(0.1, "1", "damping ratio", ge=0)
    hysteresis: tuple[float, float, float] = f((0.25, 0.015, 0.005), "1, 1/V, 1/V",
                                               "Bouc-Wen [a, beta, gamma]")
    amplifier_bandwidth: float = f(20e3, "Hz", "amplifier bandwidth", gt=0)
    x0: float = f(21e-6, "m", "initial elongation (at rest)")


class RobotPlant(Spec):
    """A robot of example-robot-data by name (panda, ur5, double_pendulum)."""

    type: Literal["robot"]
    name: str = f(..., "1", "robot name")
    q0: list[float] | None = f(None, "rad", "initial configuration (default: home)")
    v0: list[float] | None = f(None, "rad/s", "initial velocity (default: zero)")
    viscous_friction: Vec = f(0.0, "N m s/rad", "joint viscous friction (unknown to the model)")


class UrdfPlant(Spec):
    """A robot from a URDF file (path relative to the scenario file)."""

    type: Literal["urdf"]
    path: str = f(..., "1", "URDF file")
    lock_joints: list[str] = f([], "1", "joints to lock at their neutral position")
    q0: list[float] | None = f(None, "rad", "initial configuration (default: neutral)")
    v0: list[float] | None = f(None, "rad/s", "initial velocity")
    viscous_friction: Vec = f(0.0, "N m s/rad", "joint viscous friction")


class FiveBarPlantSpec(Spec):
    """The five-bar closed chain of physics notes D.5 (x-y master of Sec. III-E)."""

    type: Literal["five_bar"]
    gravity: list[float] = f([0.0, 0.0, -9.81], "m/s^2", "gravity vector (x-y is the plane)")
    viscous_friction: float = f(2e-4, "N m s/rad", "viscous friction of the base joints", ge=0)
    coulomb_friction: float = f(5e-3, "N m", "Coulomb friction of the base joints", ge=0)
    coulomb_velocity: float = f(1e-2, "rad/s", "tanh smoothing speed", gt=0)
    q_a0: list[float] | None = f(None, "rad", "initial base angles (default home 110, 70 deg)")
    tau_max: float = f(2.0, "N m", "motor torque bound", gt=0)


PlantSpec = Annotated[
    AxisPlant | PiezoPlant | RobotPlant | UrdfPlant | FiveBarPlantSpec | CompoundPlantSpec,
    Field(discriminator="type"),
]


# -------------------------------------------------------------------------------- environment
class SpringContact(Spec):
    """Unilateral spring-damper on a 1-DOF coordinate (a load cell, a wall): contact x > x_e."""

    type: Literal["spring_contact"]
    x_e: float = f(..., "m", "contact position")
    k_e: float = f(..., "N/m", "stiffness", ge=0)
    c_e: float = f(0.0, "N s/m", "damping", ge=0)
    t_on: float = f(0.0, "s", "time from which the contact exists", ge=0)
    device: str | None = f(None, "1", "compound plants: the slave device whose position x "
                           "touches it (a wall at x_e)")


class TableSpec(Spec):
    """A flat unilateral surface touched by the contact frame (``simulation.contact_frame``)."""

    type: Literal["table"]
    point: list[float] = f(..., "m", "a point of the surface (3,)")
    normal: list[float] = f([0.0, 0.0, 1.0], "1", "outward normal (3,)")
    stiffness: float = f(..., "N/m", "normal stiffness K_P", gt=0)
    damping: float = f(0.0, "N s/m", "normal damping K_D", ge=0)
    tangential_damping: float = f(0.0, "N s/m", "viscous friction along the surface", ge=0)
    friction: float = f(0.0, "1", "Coulomb friction coefficient (MuJoCo backend)", ge=0)
    origin: Literal["world", "contact_frame"] = f(
        "world", "1", "'contact_frame': 'point' is an offset (world axes) from the contact "
        "frame's position at the plant's initial configuration; 'world': 'point' is absolute")


class PushSpec(Spec):
    """An external force on a frame over a time window (unknown to the controller); a zero
    force is no push (the world gets none)."""

    type: Literal["push"]
    frame: str = f(..., "1", "frame the force acts on")
    force: list[float] = f(..., "N", "peak force, world axes (3,)")
    start: float = f(..., "s", "start time", ge=0)
    duration: float = f(..., "s", "duration", gt=0)
    profile: Literal["half_sine", "constant"] = f("half_sine", "1", "time profile")


EnvSpec = Annotated[SpringContact | TableSpec | PushSpec | OperatorSpec,
                    Field(discriminator="type")]


# -------------------------------------------------------------------------------- task maps
class JointTaskSpec(Spec):
    type: Literal["joint"]
    indices: list[int] | Literal["all"] = f("all", "1", "joint (velocity) indices")
    unit: str = f("", "1", "unit of the joint coordinates (default: m for 1-DOF, rad else)")


class FramePositionSpec(Spec):
    type: Literal["frame_position"]
    frame: str = f(..., "1", "frame name")
    directions: list[list[float]] | None = f(None, "1", "rows: world directions to track")


class FrameOrientationSpec(Spec):
    type: Literal["frame_orientation"]
    frame: str = f(..., "1", "frame name")
    base_rotation: list[list[float]] | Initial = f(
        [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]], "1",
        "R_0 of the error log(R R_0^T), 3 x 3 (world <- frame); 'initial': the frame's rotation "
        "at the plant's initial configuration")


class FramePoseSpec(Spec):
    type: Literal["frame_pose"]
    frame: str = f(..., "1", "frame name")
    base_rotation: list[list[float]] | Initial = f(
        [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]], "1",
        "R_0 of the orientation error, 3 x 3; 'initial': the frame's initial rotation")


class PointOnPlaneSpec(Spec):
    type: Literal["point_on_plane"]
    frame: str = f(..., "1", "frame name")
    point: list[float] | Initial = f(
        ..., "m", "a point of the plane (3,), world axes; 'initial': the frame's position at the "
        "plant's initial configuration")
    normal: list[float] = f(..., "1", "plane normal (3,), world axes (normalized)")


class FrameDistanceSpec(Spec):
    type: Literal["frame_distance"]
    frame_a: str = f(..., "1", "first frame")
    frame_b: str = f(..., "1", "second frame")
    distance: float = f(..., "m", "distance to keep", ge=0)


class AxisAlignmentSpec(Spec):
    type: Literal["axis_alignment"]
    frame: str = f(..., "1", "frame name")
    axis: list[float] = f(..., "1", "axis in the frame")
    direction: list[float] = f(..., "1", "world direction it is kept along")


class PlanarFramePositionSpec(Spec):
    type: Literal["planar_frame_position"]
    frame: str = f("handle", "1", "frame whose x-y position is the task")


TaskSpec = Annotated[
    JointTaskSpec | FramePositionSpec | FrameOrientationSpec | FramePoseSpec | PointOnPlaneSpec
    | FrameDistanceSpec | AxisAlignmentSpec | PlanarFramePositionSpec,
    Field(discriminator="type"),
]


# -------------------------------------------------------------------------------- objectives
class TrackingSpec(Spec):
    """sigma = G e + e', e = x(q) - x_ref (eqs. (2), (25)).

    With ``reference_origin = "initial"`` the reference is written relative to where the task
    starts: x_ref(t) = x(q_0) + r(t), x(q_0) evaluated with the controller's model at the plant's
    initial configuration (so a file need not carry numbers computed from the robot)."""

    type: Literal["tracking"]
    name: str = f("task", "1", "channel prefix")
    task: TaskSpec
    reference: RefSpec
    G: Vec = f(..., "1/s", "manifold slope")
    error_rate: Literal["velocity", "difference"] = f("velocity", "1", "how e' is obtained")
    reference_origin: Literal["absolute", "initial"] = origin_field()


class VirtualConstraintSpec(Spec):
    """sigma_phi = G_phi phi + phi' for phi(q) = the task's coordinates (eqs. (17)-(24))."""

    type: Literal["virtual_constraint"]
    name: str = f("constraint", "1", "channel prefix")
    task: TaskSpec
    G: Vec = f(..., "1/s", "manifold slope G_phi")
    error_rate: Literal["velocity", "difference"] = f("velocity", "1", "how phi' is obtained")


class ForceLimitedSpec(Spec):
    """Position tracking with a force limit (Sec. II-D, physics notes C.2)."""

    type: Literal["force_limited"]
    name: str = f("x", "1", "channel prefix")
    task: TaskSpec
    reference: RefSpec
    G: float = f(..., "1/s", "position-manifold slope C", gt=0)
    force_signal: str = f("F_e", "1", "measured force signal")
    F_r: float = f(..., "N", "force limit", gt=0)
    eta_F: float = f(..., "m/N", "force-manifold compliance", gt=0)
    D_F: float = f(..., "1/s", "force-manifold gain", gt=0)
    delta_x: float = f(20e-9, "m", "mode-switch hysteresis", ge=0)
    delta_F: float = f(0.1, "N", "overrun band: from F_r + delta_F (measured, or predicted from "
                       "the speed: F_e + x'/(eta_F D_F)) on the limit is entered "
                       "whatever the push and not released", ge=0)
    error_rate: Literal["velocity", "difference"] = f("difference", "1", "how e' is obtained")
    reference_origin: Literal["absolute", "initial"] = origin_field()


class SwitchSpec(Spec):
    f_on: float = f(1.0, "N", "contact detection threshold", gt=0)
    f_off: float = f(0.0, "N", "contact lost at or below this force", ge=0)
    lost_time: float = f(0.1, "s", "lost this long -> free motion", ge=0)


class InteractionSpec(Spec):
    """Motion modified by interaction (eq. (12)): compliance, force tracking or both."""

    type: Literal["compliance", "force_tracking", "compliant_force_tracking"]
    name: str = f("contact", "1", "channel prefix")
    task: TaskSpec
    reference: RefSpec
    G: Vec = f(..., "1/s", "manifold slope")
    force_signal: str = f("F_e", "1", "measured force (3,) world axes")
    force_map: list[list[float]] | None = f(None, "1", "(k, 3) map from force to task axes")
    compliance: Vec | None = f(None, "(m/s)/N", "compliance Gamma per task axis")
    force_axes: list[int] = f([], "1", "task axes under force tracking in contact")
    force_reference: RefSpec | float | None = f(None, "N", "force reference f_ref(t)")
    admittance: Vec | None = f(None, "m/(N s)", "eta_F D_F per force axis")
    contact_stiffness: Vec | None = f(None, "N/m", "force-rate model stiffness per axis")
    switch: SwitchSpec = Field(default_factory=SwitchSpec)
    error_rate: Literal["velocity", "difference"] = f("velocity", "1", "how e' is obtained")
    reference_origin: Literal["absolute", "initial"] = origin_field()


ObjectiveSpec = Annotated[
    TrackingSpec | VirtualConstraintSpec | ForceLimitedSpec | InteractionSpec | TeleoperationSpec
    | PositionCouplingSpec | ForceCouplingSpec | LiteralForceSpec,
    Field(discriminator="type"),
]


# ------------------------------------------------------------------------------------- laws
class LinearLaw(Spec):
    type: Literal["linear"]
    D: Vec = f(..., "1/s", "gain, Psi = D sigma (D T < 2 in discrete time)")


class SampledLaw(Spec):
    type: Literal["sampled"]
    c: float = f(1.0, "1", "D = c / T, 0 < c < 2 (1: deadbeat)", gt=0, lt=2)


class FiniteTimeLaw(Spec):
    type: Literal["finite_time"]
    rho: float = f(..., "(unit of sigma)^(2-2 delta)/s", "gain rho", gt=0)
    delta: float = f(0.5, "1", "exponent, 1/2 <= delta < 1", ge=0.5, lt=1.0)


class RelayLaw(Spec):
    type: Literal["relay"]
    K: Vec = f(..., "unit of sigma / s", "relay gain")


class BoundaryLayerLaw(Spec):
    type: Literal["boundary_layer"]
    K: Vec = f(..., "unit of sigma / s", "relay gain")
    phi: Vec = f(..., "unit of sigma", "layer half-width")


class SuperTwistingLaw(Spec):
    type: Literal["super_twisting"]
    k1: Vec = f(..., "(unit of sigma)^(1/2) / s", "gain of the square-root term (> 0)")
    k2: Vec = f(..., "unit of sigma / s^2", "gain of the integral term (> 0)")


LawSpec = Annotated[
    LinearLaw | SampledLaw | FiniteTimeLaw | RelayLaw | BoundaryLayerLaw | SuperTwistingLaw,
    Field(discriminator="type"),
]


class LevelSpec(Spec):
    """One priority level: objectives stacked into one sigma, one reaching law."""

    name: str = f(..., "1", "level name (channels sigma_<name>, rank_loss_<name>)")
    law: LawSpec
    objectives: list[ObjectiveSpec] = f(..., "1", "the manifolds of the level", min_length=1)


class SensorSpec(Spec):
    signal: str = f(..., "1", "true signal read (x, F_e, q, v ...)")
    name: str | None = f(None, "1", "measurement name (default: the signal)")
    period: float | None = f(None, "s", "sampling period (default: the control period)", gt=0)
    quantization: float | Literal["encoder"] = f(
        0.0, "unit of the signal", "resolution (>= 0); 'encoder': the resolution of the device "
        "whose position x_<device> the sensor reads (compound plants)")
    noise_std: float = f(0.0, "unit of the signal", "white-noise RMS", ge=0)
    average: bool = f(False, "1", "average over the control period")
    faults: list[tuple[float, float]] = f([], "s", "intervals [t0, t1) reading NaN")

    @field_validator("quantization")
    @classmethod
    def _step(cls, v: float | str) -> float | str:
        if isinstance(v, float) and not v >= 0:
            raise ValueError("a resolution >= 0 or 'encoder'")
        return v


class TimingSpec(Spec):
    control_period: float = f(..., "s", "control period T", gt=0)
    substeps: int = f(10, "1", "RK4 steps per smallest sensor period", ge=1)
    duration: float = f(..., "s", "simulated time", gt=0)
    record: Literal["control", "integration"] = f("control", "1", "recording rate")


class SimulationSpec(Spec):
    backend: Literal["analytic", "mujoco"] = f("analytic", "1", "contact physics of robots")
    engine: Literal["auto", "reference", "compiled"] = f(
        "auto", "1", "the loop: 'auto' the compiled loop (1-DOF world, compound worlds' sites) "
        "where it covers the run, else the Python loop; 'compiled' or an error; 'reference' "
        "the Python loop")
    contact_frame: str | None = f(None, "1", "robot frame touching the table / read as p_ee")
    baumgarte: float = f(50.0, "1/s", "closed chains: Baumgarte rate", ge=0)
    projection: bool = f(False, "1", "closed chains: project positions after each step")
    projection_tol: float = f(1e-12, "m", "closed chains: residual |phi| above which the "
                              "projection acts", gt=0)
    link: LinkSpec = Field(default_factory=LinkSpec)


class MetricDef(Spec):
    """A metric computed from the trajectory: kind(channel(s)) over [t_from, t_to]."""

    name: str = f(..., "1", "metric name")
    kind: Literal["rms", "max_abs", "max", "min", "mean", "final", "transitions"] = f(
        "rms", "1", "statistic")
    channels: list[str] = f(..., "1", "channel(s); several: their Euclidean norm", min_length=1)
    t_from: float = f(0.0, "s", "window start")
    t_to: float = f(math.inf, "s", "window end")
    unit: str = f("", "1", "unit of the result")
    description: str = f("", "1", "meaning")


class CheckSpec(Spec):
    """A condition on the parameters that must hold before anything is built (e.g.
    ``condition = "${D * T < 2}"``); when it does not, the run stops with a ParameterError
    naming ``parameter``, its ``value`` and what is ``allowed``."""

    condition: StrictBool = f(..., "1", "must be true (a ${...} comparison)")
    parameter: str = f(..., "1", "the parameter blamed when the condition fails")
    value: float | int | str | bool | list[Any] | None = f(None, "1", "its value (for the message)")
    allowed: str = f(..., "1", "what is allowed, with unit")


class CaseSpec(Spec):
    """One case of an experiment that runs several (e.g. two topologies side by side): the
    experiment with some of its tables replaced. With more than one enabled case, every channel
    but ``t`` is prefixed with the case's ``prefix``; the cases share the timing."""

    name: str = f(..., "1", "case name (the preset's metrics are keyed by it)")
    prefix: str | None = f(None, "1", "channel prefix (default '<name>_')")
    enabled: StrictBool = f(True, "1", "run this case (e.g. \"${topology != 'dual-slave'}\")")
    description: str = f("", "1", "what it is")
    plant: PlantSpec | None = None
    environment: list[EnvSpec] | None = f(None, "1", "replaces the experiment's environment")
    sensors: list[SensorSpec] | None = f(None, "1", "replaces the experiment's sensors")
    controller: ControllerSpec | None = None
    levels: list[LevelSpec] | None = f(None, "1", "replaces the experiment's levels")
    simulation: SimulationSpec | None = None

    @property
    def channel_prefix(self) -> str:
        return f"{self.name}_" if self.prefix is None else self.prefix


class Experiment(Spec):
    """A whole experiment (module docstring)."""

    kind: Literal["experiment"] = "experiment"
    name: str = f("experiment", "1", "name of the run")
    description: str = f("", "1", "what it is")
    seed: int = f(0, "1", "seed of the sensor noise")
    plant: PlantSpec
    environment: list[EnvSpec] = f([], "1", "contacts, tables, pushes")
    sensors: list[SensorSpec] = f(..., "1", "what the controller measures", min_length=1)
    timing: TimingSpec
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    levels: list[LevelSpec] = f(..., "1", "priority levels, highest first", min_length=1)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)
    limits: LimitsSpec | None = f(None, "1", "joint, torque and distance limits (schema_limits)")
    metrics: list[MetricDef] = f([], "1", "metrics computed from the trajectory")
    checks: list[CheckSpec] = f([], "1", "conditions on the parameters, checked before building")
    preset: str | None = f(None, "1", "a built-in post-processing: its metrics and figures")
    preset_options: dict[str, Any] = f({}, "1", "options of the preset")
    cases: list[CaseSpec] = f([], "1", "several runs of the experiment, each replacing some of "
                              "its tables (none: one run)")

    @model_validator(mode="after")
    def _cases(self) -> Experiment:
        if self.cases:
            names = [c.name for c in self.cases]
            if len(set(names)) != len(names):
                raise ValueError(f"case names must be distinct (given {names})")
            if not any(c.enabled for c in self.cases):
                raise ValueError("at least one case must be enabled")
        return self

    def case_experiments(self) -> list[tuple[CaseSpec | None, Experiment]]:
        """The enabled cases, each as a whole experiment (its tables replacing the experiment's,
        no cases of its own); without cases, [(None, self)]."""
        if not self.cases:
            return [(None, self)]
        out: list[tuple[CaseSpec | None, Experiment]] = []
        keys = ("plant", "environment", "sensors", "controller", "levels", "simulation")
        for c in self.cases:
            if c.enabled:
                upd = {k: getattr(c, k) for k in keys if getattr(c, k) is not None}
                upd["cases"] = []
                out.append((c, self.model_copy(update=upd)))
        return out
