"""The pieces of an experiment, one builder each: plant, model, tasks and objectives, reaching
laws, estimators, saturations, actuations, the table and the world, the force held before t = 0.

:func:`~slidingmodes.experiment.build.build_experiment` assembles a single-plant experiment from
them and :mod:`.build_bilateral` a compound one; neither is imported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..control.actuation import Actuation
from ..control.actuation import DirectActuation as DirectAct
from ..control.actuation import GainActuation as GainAct
from ..control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    Estimator,
    ExactModel,
    NoEstimate,
    TaskDisturbanceObserver,
)
from ..control.reaching import (
    BoundaryLayerRelay,
    FiniteTime,
    Linear,
    ReachingLaw,
    Relay,
    SampledLinear,
    SuperTwisting,
)
from ..control.saturation import ClipSaturation, NormSaturation, NoSaturation, Saturation
from ..core.model import ControlModel
from ..environment.contact import UnilateralSpring
from ..environment.frame_contact import Table
from ..errors import ConfigError, ModelError, ParameterError
from ..manifolds.base import Manifold
from ..manifolds.force_limit import ForceLimitedTracking
from ..manifolds.tracking import JointTask, TaskMap, TrackingManifold
from ..plants.base import Plant
from ..references import Circle, Constant, Ramp, Reference, Sinusoid, SumReference, Waypoints
from ..sim.world import World
from . import schema as s


def reference(spec: s.RefSpec, offset: np.ndarray | None = None, *, where: str = "reference"
              ) -> Reference:
    """The reference of ``spec``, plus ``offset`` (its dim,) when given (``reference_origin =
    "initial"``). The offset is folded into the parameters of the reference (a constant's value,
    a sinusoid's offset, a circle's centre, a ramp's ends, waypoints; the first term of a sum),
    so the values are exactly those of the same reference written with absolute numbers."""

    def sh(v: Any) -> Any:
        if offset is None:
            return v
        a = np.asarray(v, dtype=float)
        if a.ndim > 0 and a.shape[-1] not in (1, offset.size):
            raise ConfigError(f"{where}: {a.shape[-1]} components, but the task has "
                              f"{offset.size} (reference_origin = 'initial' adds x(q_0))")
        return a + offset

    if isinstance(spec, s.ConstantRef):
        return Constant(sh(spec.value))
    if isinstance(spec, s.SinusoidRef):
        return Sinusoid(sh(spec.offset), spec.amplitude, spec.omega, spec.phase)
    if isinstance(spec, s.CircleRef):
        return Circle(sh(spec.center), spec.radius, spec.omega, phase=spec.phase, u=spec.u,
                      w=spec.w)
    if isinstance(spec, s.WaypointsRef):
        return Waypoints(spec.times, sh(spec.points))
    if isinstance(spec, s.RampRef):
        return Ramp(sh(spec.start), sh(spec.end), spec.t0, spec.duration)
    if isinstance(spec, s.SumRef):
        return SumReference(tuple(reference(p, offset if i == 0 else None, where=where)
                                  for i, p in enumerate(spec.parts)))
    raise ConfigError(f"unknown reference {spec!r}")  # pragma: no cover - schema-checked


def plant(spec: s.PlantSpec, base_dir: Path) -> Plant:
    if isinstance(spec, s.AxisPlant):
        from ..plants.axis import Axis1D

        return Axis1D(spec.mass, damping=spec.damping, stiffness=spec.stiffness,
                      sin_gain=spec.sin_gain, coulomb=spec.coulomb,
                      coulomb_speed=spec.coulomb_speed, disturbances=spec.disturbances,
                      x0=spec.x0, v0=spec.v0)
    if isinstance(spec, s.PiezoPlant):
        from ..plants.piezo import PiezoStack

        return PiezoStack(stroke=spec.stroke, blocking_force=spec.blocking_force,
                          v_max=spec.v_max, mass=spec.mass, damping_ratio=spec.damping_ratio,
                          hysteresis=spec.hysteresis, amplifier_bandwidth=spec.amplifier_bandwidth,
                          x0=spec.x0)
    if isinstance(spec, s.RobotPlant):
        from ..plants.rigid_body import RigidBodyPlant

        kw: dict[str, Any] = {"viscous_friction": spec.viscous_friction}
        if spec.q0 is not None:
            kw["q0"] = spec.q0
        if spec.v0 is not None:
            kw["v0"] = spec.v0
        return RigidBodyPlant.from_robot(spec.name, **kw)
    if isinstance(spec, s.UrdfPlant):
        from ..plants.rigid_body import RigidBodyPlant

        path = Path(spec.path)
        if not path.is_absolute():
            path = base_dir / path
        if not path.is_file():
            raise ModelError(f"plant.path: URDF file not found: {path}")
        return RigidBodyPlant.from_urdf(path, lock_joints=spec.lock_joints, q0=spec.q0,
                                        v0=spec.v0, viscous_friction=spec.viscous_friction)
    if isinstance(spec, s.FiveBarPlantSpec):
        from ..plants.five_bar import FiveBarPlant

        return FiveBarPlant(gravity=spec.gravity, viscous_friction=spec.viscous_friction,
                            coulomb_friction=spec.coulomb_friction,
                            coulomb_velocity=spec.coulomb_velocity, q_a0=spec.q_a0,
                            tau_max=spec.tau_max)
    raise ConfigError(f"unknown plant {spec!r}")  # pragma: no cover - schema-checked


def model(exp: s.Experiment, pl: Plant) -> ControlModel:
    m = exp.controller.model
    if isinstance(m.mass_scale, dict):
        raise ConfigError("controller.model.mass_scale: a table of devices is for compound "
                          "plants; give one number")
    if isinstance(exp.plant, s.PiezoPlant):
        return pl.nominal_model(mass_scale=m.mass_scale,
                                stiffness_feedforward=m.stiffness_feedforward)
    if isinstance(exp.plant, s.AxisPlant):
        return pl.nominal_model(mass_scale=m.mass_scale)
    return pl.nominal_model(mass_scale=m.mass_scale, feedforward=m.feedforward)


def is_one_dof(exp: s.Experiment) -> bool:
    return isinstance(exp.plant, (s.AxisPlant, s.PiezoPlant))


class InitialState:
    """Where the plant starts: frame poses (true kinematics) and task values (the controller's
    model) at its initial configuration q_0 -- what ``"initial"`` means in a file."""

    def __init__(self, pl: Any, mdl: ControlModel, period: float) -> None:
        self.plant, self.model, self.period = pl, mdl, period
        self.q0, self.v0, _ = pl.initial_state()

    def frame_position(self, frame: str) -> np.ndarray:
        """The frame's origin at q_0 [m], world axes, (3,)."""
        return np.asarray(self.plant.frame_position(self.q0, self.plant.frame_id(frame)))

    def frame_rotation(self, frame: str) -> np.ndarray:
        """The frame's rotation at q_0 (world <- frame), (3, 3)."""
        return np.asarray(self.plant.frame_rotation(self.q0, self.plant.frame_id(frame)))

    def task_value(self, tk: TaskMap) -> np.ndarray:
        """x(q_0) of a task map, (dim,), from the controller's model."""
        from ..manifolds.base import Context

        ms = self.model.evaluate(self.q0, self.v0)
        ctx = Context(0.0, self.period, self.q0, self.v0, {}, ms)
        return np.array(tk.compute(ctx).x, dtype=float)


def task(spec: s.TaskSpec, mdl: ControlModel, nv: int, one_dof: bool, start: InitialState) -> TaskMap:
    if isinstance(spec, s.JointTaskSpec):
        idx = list(range(nv)) if spec.indices == "all" else spec.indices
        unit = spec.unit or ("m" if one_dof else "rad")
        return JointTask(idx, nv, unit=unit)
    if one_dof:
        raise ConfigError(f"task type '{spec.type}' needs a rigid-body plant (robot, urdf, "
                          "five_bar); a 1-DOF plant has only 'joint' tasks")
    from ..plants.rigid_body import RigidBodyModel

    if not isinstance(mdl, RigidBodyModel):
        raise ConfigError(f"task type '{spec.type}' needs a rigid-body model (robot, urdf, "
                          f"five_bar); this plant's model is a {type(mdl).__name__}")
    if isinstance(spec, s.FramePositionSpec):
        from ..manifolds.frame import FramePosition

        return FramePosition(mdl, spec.frame, directions=spec.directions)
    if isinstance(spec, s.FrameOrientationSpec):
        from ..manifolds.frame import FrameOrientation

        return FrameOrientation(mdl, spec.frame, base_rotation=_rotation(spec, start))
    if isinstance(spec, s.FramePoseSpec):
        from ..manifolds.frame import FramePose

        return FramePose(mdl, spec.frame, base_rotation=_rotation(spec, start))
    if isinstance(spec, s.PointOnPlaneSpec):
        from ..manifolds.virtual_constraint import PointOnPlane

        point = (start.frame_position(spec.frame) if spec.point == "initial" else spec.point)
        return PointOnPlane(mdl, spec.frame, point=point, normal=spec.normal)
    if isinstance(spec, s.FrameDistanceSpec):
        from ..manifolds.virtual_constraint import FrameDistance

        return FrameDistance(mdl, spec.frame_a, spec.frame_b, distance=spec.distance)
    if isinstance(spec, s.AxisAlignmentSpec):
        from ..manifolds.virtual_constraint import AxisAlignment

        return AxisAlignment(mdl, spec.frame, axis=spec.axis, direction=spec.direction)
    if isinstance(spec, s.PlanarFramePositionSpec):
        from ..plants.five_bar import PlanarFramePosition

        return PlanarFramePosition(mdl, spec.frame)
    raise ConfigError(f"unknown task {spec!r}")  # pragma: no cover - schema-checked


def _rotation(spec: Any, start: InitialState) -> Any:
    if spec.base_rotation == "initial":
        return start.frame_rotation(spec.frame)
    return spec.base_rotation


def objective(spec: s.ObjectiveSpec, mdl: ControlModel, nv: int, one_dof: bool, start: InitialState,
              where: str = "objective") -> Manifold:
    if not hasattr(spec, "task"):
        raise ConfigError(f"{where}: objective type '{spec.type}' needs a compound plant "
                          "(plant.type = 'compound')")
    tk = task(spec.task, mdl, nv, one_dof, start)
    offset = None
    if getattr(spec, "reference_origin", "absolute") == "initial":
        offset = start.task_value(tk)

    def reference_of(r: Any) -> Reference:
        return reference(r, offset, where=f"{where}.reference")

    if isinstance(spec, s.TrackingSpec):
        return TrackingManifold(tk, reference_of(spec.reference), spec.G,
                                error_rate=spec.error_rate, name=spec.name)
    if isinstance(spec, s.VirtualConstraintSpec):
        return TrackingManifold(tk, Constant(np.zeros(tk.dim)), spec.G,
                                error_rate=spec.error_rate, name=spec.name)
    if isinstance(spec, s.ForceLimitedSpec):
        return ForceLimitedTracking(tk, reference_of(spec.reference), spec.G,
                                    force_signal=spec.force_signal, F_r=spec.F_r,
                                    eta_F=spec.eta_F, D_F=spec.D_F, delta_x=spec.delta_x,
                                    delta_F=spec.delta_F,
                                    error_rate=spec.error_rate, name=spec.name)
    if isinstance(spec, s.InteractionSpec):
        from ..manifolds.interaction import (
            CompliantForceTracking,
            CompliantMotion,
            ContactSwitch,
            ForceTracking,
        )

        sw = ContactSwitch(spec.switch.f_on, spec.switch.f_off, spec.switch.lost_time)
        fr: Any = spec.force_reference
        if fr is not None and not isinstance(fr, (int, float)):
            fr = reference(fr)
        common: dict[str, Any] = {"force_signal": spec.force_signal, "force_map": spec.force_map,
                                  "error_rate": spec.error_rate, "name": spec.name}
        ref = reference_of(spec.reference)
        if spec.type == "compliance":
            if spec.compliance is None:
                raise ConfigError(f"objective '{spec.name}': compliance needs 'compliance'")
            return CompliantMotion(tk, ref, spec.G, compliance=spec.compliance, **common)
        if fr is None or spec.admittance is None or not spec.force_axes:
            raise ConfigError(f"objective '{spec.name}': {spec.type} needs force_axes, "
                              "force_reference and admittance")
        if spec.type == "force_tracking":
            return ForceTracking(tk, ref, spec.G, force_axes=spec.force_axes,
                                 force_reference=fr, admittance=spec.admittance,
                                 contact_stiffness=spec.contact_stiffness, switch=sw, **common)
        if spec.compliance is None:
            raise ConfigError(f"objective '{spec.name}': compliant_force_tracking needs "
                              "'compliance'")
        return CompliantForceTracking(tk, ref, spec.G, compliance=spec.compliance,
                                      force_axes=spec.force_axes, force_reference=fr,
                                      admittance=spec.admittance,
                                      contact_stiffness=spec.contact_stiffness, switch=sw,
                                      **common)
    raise ConfigError(f"{where}: objective type '{spec.type}' needs a compound plant "
                      "(plant.type = 'compound')")


def law(spec: s.LawSpec) -> ReachingLaw:
    if isinstance(spec, s.LinearLaw):
        return Linear(spec.D)
    if isinstance(spec, s.SampledLaw):
        return SampledLinear(spec.c)
    if isinstance(spec, s.FiniteTimeLaw):
        return FiniteTime(rho=spec.rho, delta=spec.delta)
    if isinstance(spec, s.RelayLaw):
        return Relay(spec.K)
    if isinstance(spec, s.BoundaryLayerLaw):
        return BoundaryLayerRelay(spec.K, spec.phi)
    if isinstance(spec, s.SuperTwistingLaw):
        return SuperTwisting(spec.k1, spec.k2)
    raise ConfigError(f"unknown law {spec!r}")  # pragma: no cover - schema-checked


def estimator(spec: s.EstimatorSpec) -> Estimator:
    if isinstance(spec, s.SelectEstimatorSpec):
        return estimator(spec.options[spec.choice])
    if isinstance(spec, s.ExactSpec):
        return ExactModel()
    if isinstance(spec, s.NoEstimateSpec):
        return NoEstimate()
    if isinstance(spec, s.EqControlSpec):
        return EquivalentControlEstimate(g=spec.g, feedforward=spec.feedforward,
                                         include_drift=spec.include_drift)
    if isinstance(spec, s.TaskObserverSpec):
        return TaskDisturbanceObserver(spec.g, feedforward=spec.feedforward)
    if isinstance(spec, s.DobSpec):
        return DisturbanceObserver(spec.g, feedforward=spec.feedforward)
    raise ConfigError(f"unknown estimator {spec!r}")  # pragma: no cover - schema-checked


def saturation(spec: s.SatSpec, pl: Any) -> Saturation:
    if isinstance(spec, s.SelectSatSpec):
        return saturation(spec.options[spec.choice], pl)
    if isinstance(spec, s.NoSat):
        return NoSaturation()
    if isinstance(spec, s.NormSat):
        return NormSaturation(spec.bound)
    if isinstance(spec, s.ClipSat):
        return ClipSaturation(spec.lower, spec.upper)
    if isinstance(spec, s.EffortSat):
        lim = getattr(pl, "tau_max", None)  # a closed chain's motor bound (its URDF has none)
        if lim is None:
            lim = getattr(pl, "effort_limit", None)
        if lim is None:
            raise ConfigError("controller.actuation.saturation: 'effort' needs a robot plant "
                              "with effort limits")
        b = np.broadcast_to(np.asarray(lim, dtype=float), (pl.n_u,))
        return ClipSaturation(-b, b)
    raise ConfigError(f"unknown saturation {spec!r}")  # pragma: no cover - schema-checked


def actuation(spec: s.ActuationSpec, pl: Any, mdl: ControlModel) -> Actuation:
    sat = saturation(spec.saturation, pl)
    if isinstance(spec, s.DirectActuation):
        return DirectAct(sat)
    if isinstance(spec, s.GainActuation):
        gain: Any = spec.gain
        if gain == "plant":
            gain = getattr(pl, "k_u", None)
            if gain is None:
                raise ConfigError("controller.actuation.gain: 'plant' needs a plant with an "
                                  "input gain (piezo); give the gain")
        return GainAct(gain, sat)
    if isinstance(spec, s.ConstrainedActuationSpec):
        from ..control.constrained_actuation import ConstrainedActuation
        from ..plants.five_bar import ConstrainedRigidBodyModel

        actuated = getattr(pl, "actuated", None)
        if actuated is None or not isinstance(mdl, ConstrainedRigidBodyModel):
            raise ConfigError("controller.actuation: 'constrained' needs a closed-chain plant")
        return ConstrainedActuation(mdl, actuated, sat, q_ref=pl.q0)
    raise ConfigError(f"unknown actuation {spec!r}")  # pragma: no cover - schema-checked


def table(exp: s.Experiment, start: InitialState) -> Table | None:
    """The experiment's :class:`~slidingmodes.environment.frame_contact.Table`, or None; a point
    given relative to the contact frame is made absolute here."""
    tables = [e for e in exp.environment if isinstance(e, s.TableSpec)]
    if not tables:
        return None
    tb = tables[0]
    point = np.asarray(tb.point, dtype=float)
    if tb.origin == "contact_frame":
        frame = exp.simulation.contact_frame
        if frame is None:
            raise ConfigError("environment: a table with origin = 'contact_frame' needs "
                              "simulation.contact_frame")
        point = point + start.frame_position(frame)
    return Table(point, tb.normal, stiffness=tb.stiffness, damping=tb.damping,
                 tangential_damping=tb.tangential_damping, friction=tb.friction)


def world(exp: s.Experiment, pl: Any, h: float, tau_hold: np.ndarray, tb: Table | None = None
          ) -> World:
    """The simulated world; ``tb``: the table of :func:`table` (robots)."""
    env = exp.environment
    springs = [e for e in env if isinstance(e, s.SpringContact)]
    tables = [e for e in env if isinstance(e, s.TableSpec)]
    pushes = [e for e in env if isinstance(e, s.PushSpec) and any(x != 0.0 for x in e.force)]
    if is_one_dof(exp):
        from ..sim.world import OneDofWorld

        if tables or pushes:
            raise ConfigError("environment: a 1-DOF plant takes 'spring_contact' only")
        if len(springs) > 1:
            raise ConfigError("environment: at most one 'spring_contact' on a 1-DOF plant")
        c = springs[0] if springs else None
        contact = UnilateralSpring(c.x_e, c.k_e, c.c_e, t_on=c.t_on) if c else None
        return OneDofWorld(pl, contact)
    if springs:
        raise ConfigError("environment: 'spring_contact' is for 1-DOF plants; robots touch a "
                          "'table'")
    if isinstance(exp.plant, s.FiveBarPlantSpec):
        from ..sim.constrained_world import ConstrainedWorld

        if tables or pushes:
            raise ConfigError("environment: the five-bar world has no table or push")
        return ConstrainedWorld(pl, baumgarte=exp.simulation.baumgarte,
                                projection=exp.simulation.projection,
                                projection_tol=exp.simulation.projection_tol)
    if len(tables) > 1 or len(pushes) > 1:
        raise ConfigError("environment: at most one table and one push")
    frame = exp.simulation.contact_frame
    if frame is None:
        raise ConfigError("simulation.contact_frame: name the robot frame that touches the "
                          "table and is reported as p_ee (e.g. 'panda_hand_tcp')")
    push: Any = None
    if pushes:
        from ..sim.multibody_world import Push

        ps = pushes[0]
        push = Push(ps.frame, tuple(ps.force), ps.start, ps.duration,  # type: ignore[arg-type]
                    profile=ps.profile)
    if exp.simulation.backend == "mujoco":
        try:
            from ..sim.mujoco_backend import MujocoPandaWorld
        except ImportError as exc:
            raise ModelError(f"simulation.backend 'mujoco' is not available ({exc}); install "
                             "slidingmodes[mujoco] or use backend = 'analytic'") from exc
        return MujocoPandaWorld(pl, tb, contact_frame=frame, timestep=h,
                                initial_command=tau_hold, push=push)
    from ..sim.multibody_world import MultibodyWorld

    return MultibodyWorld(pl, tb, contact_frame=frame, push=push)


def hold_force(pl: Plant) -> np.ndarray:
    """The generalized force that holds the plant still at its initial state (b + g + ...)."""
    q0, v0, z0 = pl.initial_state()
    return np.asarray(pl.bias(q0, v0, z0, 0.0), dtype=float)


def initial_force(exp: s.Experiment, pl: Plant, mdl: ControlModel, start: InitialState) -> np.ndarray:
    """The generalized force applied before t = 0 (``controller.initial_force``), (nv,)."""
    c = exp.controller
    nv = pl.nv
    if c.initial_force == "hold":
        return hold_force(pl)
    if c.initial_force == "zero":
        return np.zeros(nv)
    if c.initial_force == "model":
        return np.array(mdl.evaluate(start.q0, start.v0).n, dtype=float)
    tau = np.asarray(c.initial_force, dtype=float)
    if tau.shape != (nv,):
        raise ParameterError("controller.initial_force", c.initial_force,
                             f"'hold', 'zero', 'model' or {nv} values [N or N m]")
    return tau
