"""From an :class:`~slidingmodes.experiment.schema.Experiment` to objects, and running it.

:func:`build_experiment` is the inspectable build step (plant, world, model, controller, sensors,
timing, the force held before t = 0); :func:`run_experiment` simulates it. Built-in scenarios that
are single experiments are written as experiments and built here, so that a scenario and the file
``slidingmodes export`` writes for it are the same thing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..control.actuation import Actuation
from ..control.actuation import DirectActuation as DirectAct
from ..control.actuation import GainActuation as GainAct
from ..control.controller import Level, SlidingModeController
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
)
from ..control.saturation import ClipSaturation, NormSaturation, NoSaturation, Saturation
from ..core.model import TaskMap
from ..environment.contact import UnilateralSpring
from ..errors import ConfigError, ModelError, ParameterError
from ..manifolds.base import Manifold
from ..manifolds.force_limit import ForceLimitedTracking
from ..manifolds.tracking import JointTask, TrackingManifold
from ..references import Circle, Constant, Ramp, Reference, Sinusoid, SumReference, Waypoints
from ..sim.sampling import Timing
from ..sim.sensors import Sensor
from . import schema as s
from .build_checks import (
    FIVE_BAR_MIN_SINGULAR,
    check_five_bar_workspace,
    generic_metrics,
    preset_options,
)
from .build_run import run_experiment

__all__ = [
    "FIVE_BAR_MIN_SINGULAR", "InitialState", "build_experiment", "check_five_bar_workspace",
    "generic_metrics", "preset_options", "reference", "run_experiment",
]


def reference(spec: Any, offset: np.ndarray | None = None, *, where: str = "reference"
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


def plant(spec: Any, base_dir: Path) -> Any:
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


def model(exp: s.Experiment, pl: Any) -> Any:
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


def _is_one_dof(exp: s.Experiment) -> bool:
    return isinstance(exp.plant, (s.AxisPlant, s.PiezoPlant))


class InitialState:
    """Where the plant starts: frame poses (true kinematics) and task values (the controller's
    model) at its initial configuration q_0 -- what ``"initial"`` means in a file."""

    def __init__(self, pl: Any, mdl: Any, period: float) -> None:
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
        from ..core.model import Context

        ms = self.model.evaluate(self.q0, self.v0)
        ctx = Context(0.0, self.period, self.q0, self.v0, {}, ms)
        return np.array(tk.compute(ctx).x, dtype=float)


def task(spec: Any, mdl: Any, nv: int, one_dof: bool, start: InitialState) -> TaskMap:
    if isinstance(spec, s.JointTaskSpec):
        idx = list(range(nv)) if spec.indices == "all" else spec.indices
        unit = spec.unit or ("m" if one_dof else "rad")
        return JointTask(idx, nv, unit=unit)
    if one_dof:
        raise ConfigError(f"task type '{spec.type}' needs a rigid-body plant (robot, urdf, "
                          "five_bar); a 1-DOF plant has only 'joint' tasks")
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


def objective(spec: Any, mdl: Any, nv: int, one_dof: bool, start: InitialState,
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


def law(spec: Any) -> ReachingLaw:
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
    raise ConfigError(f"unknown law {spec!r}")  # pragma: no cover - schema-checked


def estimator(spec: Any) -> Estimator:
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


def saturation(spec: Any, pl: Any) -> Saturation:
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


def actuation(spec: Any, pl: Any, mdl: Any) -> Actuation:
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

        actuated = getattr(pl, "actuated", None)
        if actuated is None:
            raise ConfigError("controller.actuation: 'constrained' needs a closed-chain plant")
        return ConstrainedActuation(mdl, actuated, sat, q_ref=pl.q0)
    raise ConfigError(f"unknown actuation {spec!r}")  # pragma: no cover - schema-checked


def table(exp: s.Experiment, start: InitialState) -> Any:
    """The experiment's :class:`~slidingmodes.environment.frame_contact.Table`, or None; a point
    given relative to the contact frame is made absolute here."""
    from ..environment.frame_contact import Table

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


def world(exp: s.Experiment, pl: Any, h: float, tau_hold: np.ndarray, tb: Any = None) -> Any:
    """The simulated world; ``tb``: the table of :func:`table` (robots)."""
    env = exp.environment
    springs = [e for e in env if isinstance(e, s.SpringContact)]
    tables = [e for e in env if isinstance(e, s.TableSpec)]
    pushes = [e for e in env if isinstance(e, s.PushSpec) and any(x != 0.0 for x in e.force)]
    if _is_one_dof(exp):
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


def hold_force(pl: Any) -> np.ndarray:
    """The generalized force that holds the plant still at its initial state (b + g + ...)."""
    q0, v0, z0 = pl.initial_state()
    return np.asarray(pl.bias(q0, v0, z0, 0.0), dtype=float)


def check_parameters(exp: s.Experiment) -> None:
    """The file's ``[[checks]]``: a false condition is a ParameterError naming its parameter."""
    for chk in exp.checks:
        if not chk.condition:
            raise ParameterError(chk.parameter, chk.value, chk.allowed)


def initial_force(exp: s.Experiment, pl: Any, mdl: Any, start: InitialState) -> np.ndarray:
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


def _single_plant_only(exp: s.Experiment) -> None:
    """Teleoperation parts given to a plant that is not compound: a clear error."""
    if exp.simulation.link != s.LinkSpec():
        raise ConfigError("simulation.link: a link splits the controller of a compound plant "
                          "(plant.type = 'compound') into a master and a slave side")
    for k, e in enumerate(exp.environment):
        if isinstance(e, s.OperatorSpec) or (isinstance(e, s.SpringContact)
                                             and e.device is not None):
            raise ConfigError(f"environment[{k}]: operators and walls on a device are for "
                              "compound plants (plant.type = 'compound')")
    for k, x in enumerate(exp.sensors):
        if x.quantization == "encoder":
            raise ConfigError(f"sensors[{k}].quantization = 'encoder' reads a device of a "
                              "compound plant; give the resolution")


def build_experiment(exp: s.Experiment, base_dir: Path | None = None) -> dict[str, Any]:
    """Every object of the experiment, ready to simulate (nothing has run).

    Returns a dict: plant, model, world, controller, actuation, sensors, timing, tau_init,
    levels, table (or None), base_dir. The ``[[checks]]`` run first and the preset's name is
    looked up, so a bad file fails here, before any work.

    A compound plant (teleoperation, :mod:`.build_bilateral`) adds ``sites`` and ``link`` (the
    run goes through :func:`~slidingmodes.sim.link.simulate_sites`), ``couplings``,
    ``operators``, ``walls`` and ``bounds``. An experiment with ``[[cases]]`` returns
    ``{"cases": [{"name", "prefix", "experiment", "parts"}, ...], "base_dir"}``, one entry per
    enabled case, every case built."""
    check_parameters(exp)
    if exp.preset is not None:
        from .presets import get_preset

        get_preset(exp.preset)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if exp.cases:
        cases = []
        for case, sub in exp.case_experiments():
            if case is None:  # pragma: no cover - an experiment with cases has named ones
                raise ConfigError("cases: a case without a name")
            try:
                built = build_experiment(sub, base)
            except ConfigError as exc:
                raise ConfigError(f"case '{case.name}': {exc}") from None
            cases.append({"name": case.name, "prefix": case.channel_prefix, "experiment": sub,
                          "parts": built})
        return {"cases": cases, "base_dir": base}
    if isinstance(exp.plant, s.CompoundPlantSpec):
        from .build_bilateral import build_compound

        parts = build_compound(exp, exp.plant)
        parts["base_dir"] = base
        return parts
    _single_plant_only(exp)
    pl = plant(exp.plant, base)
    mdl = model(exp, pl)
    one_dof = _is_one_dof(exp)
    nv = pl.nv
    start = InitialState(pl, mdl, exp.timing.control_period)
    levels = [Level(lv.name, [objective(o, mdl, nv, one_dof, start,
                                        where=f"levels[{i}].objectives[{j}]")
                              for j, o in enumerate(lv.objectives)], law(lv.law))
              for i, lv in enumerate(exp.levels)]
    if isinstance(exp.plant, s.FiveBarPlantSpec):
        for i, lv in enumerate(exp.levels):
            for j, o in enumerate(lv.objectives):
                ref = getattr(levels[i].manifolds[j], "reference", None)
                tk = getattr(o, "task", None)
                if (isinstance(tk, s.PlanarFramePositionSpec) and tk.frame == "handle"
                        and isinstance(ref, Reference)
                        and not isinstance(o, s.VirtualConstraintSpec)):
                    check_five_bar_workspace(pl, ref, exp.timing.duration,
                                             f"levels[{i}].objectives[{j}].reference")
    c = exp.controller
    act = actuation(c.actuation, pl, mdl)
    _, v0, _ = pl.initial_state()
    controller = SlidingModeController(
        mdl, levels, estimator=estimator(c.estimator), actuation=act,
        period=exp.timing.control_period, position_signal=c.position_signal,
        velocity_signal=c.velocity_signal, command_names=c.command_names,
        torque_names=c.torque_names, rank_tol=c.rank_tol, damping=c.damping,
        initial_velocity=v0 if c.velocity_signal is None else None, engine=c.engine,
    )
    sensors = [Sensor(x.signal, name=x.name, period=x.period,
                      quantization=float(x.quantization), noise_std=x.noise_std,
                      average=x.average, faults=tuple(x.faults))
               for x in exp.sensors]
    measured = [x.label for x in sensors]
    for field, sig in (("controller.position_signal", c.position_signal),
                       ("controller.velocity_signal", c.velocity_signal)):
        if sig is not None and sig not in measured:
            raise ConfigError(f"{field} = '{sig}' is not measured by any sensor; measured: "
                              f"{', '.join(measured)} (add a [[sensors]] table)")
    T = exp.timing.control_period
    periods = [x.period if x.period is not None else T for x in exp.sensors]
    h = min(periods) / exp.timing.substeps
    timing = Timing(T, h, exp.timing.duration)
    tau_init = initial_force(exp, pl, mdl, start)
    tb = None if one_dof or isinstance(exp.plant, s.FiveBarPlantSpec) else table(exp, start)
    w = world(exp, pl, h, tau_init, tb)
    return {"plant": pl, "model": mdl, "world": w, "controller": controller, "actuation": act,
            "sensors": sensors, "timing": timing, "tau_init": tau_init, "levels": levels,
            "table": tb, "base_dir": base}
