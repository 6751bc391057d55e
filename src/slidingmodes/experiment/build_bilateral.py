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

The devices, environment and world are built in :mod:`.build_devices`, the coupling manifolds and
the design rules in :mod:`.build_couplings`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..control.actuation import Actuation, DirectActuation
from ..control.controller import Level, SlidingModeController
from ..core.types import FloatArray
from ..errors import ConfigError, ParameterError
from ..manifolds.base import Manifold
from ..sim.link import Link, Site
from ..sim.sampling import Timing, sensor_schedule
from ..sim.sensors import Sensor
from . import schema as s
from . import schema_bilateral as sb
from .build_couplings import Coupling, CouplingContext, coupling_objective, design_checks, teleoperation
from .build_devices import CompoundPlant, environment, world
from .build_parts import InitialState, estimator, law, objective, saturation
from .built import BuiltSites

# ------------------------------------------------------------------------------------ building
COUPLINGS = (sb.TeleoperationSpec, sb.PositionCouplingSpec, sb.ForceCouplingSpec,
             sb.LiteralForceSpec)


def build_compound(exp: s.Experiment, pspec: sb.CompoundPlantSpec, base_dir: Path
                   ) -> BuiltSites:
    """Every object of a compound-plant experiment (see :func:`.build.build_experiment`); the
    laws, estimators, saturations and joint-task objectives are those of :mod:`.build_parts`."""
    plant = CompoundPlant(pspec)
    c = exp.controller
    if c.position_signal != "q" or c.velocity_signal is not None:
        raise ConfigError("controller: a compound plant's positions q are assembled by the world "
                          "from the position sensors: position_signal = 'q', no velocity_signal")
    if exp.timing.record != "control":
        raise ConfigError("timing.record: a compound plant runs the sampled loop of the sites "
                          "(record = 'control')")
    scales = plant.mass_scales(c.model.mass_scale, "controller.model.mass_scale")
    ops, walls = environment(exp, plant)
    w = world(exp, plant, ops, walls)
    T = exp.timing.control_period
    lk = exp.simulation.link
    link = Link(lk.delay, lk.loss, lk.seed)
    link.delay_steps(T)
    if lk.delay >= exp.timing.duration:
        raise ParameterError("simulation.link.delay", lk.delay,
                             f"a one-way delay shorter than the run ({exp.timing.duration:g} s: "
                             "nothing would arrive)")
    cmd_default, tau_default = plant.default_names()
    couplings: list[Coupling] = []
    checked: list[dict[str, float]] = []

    def factory(first: bool = False) -> tuple[SlidingModeController, Any, list[Level], Any]:
        mdl, task, master_model = _model(plant, scales)
        cc = CouplingContext(plant, task)
        start = InitialState(plant, mdl, T)
        levels = []
        for i, lv in enumerate(exp.levels):
            mans: list[Manifold] = []
            for j, o in enumerate(lv.objectives):
                where = f"levels[{i}].objectives[{j}]"
                if isinstance(o, sb.TeleoperationSpec):
                    made, info = teleoperation(o, cc, where)
                    if first:
                        couplings.append(info)
                        if o.design_checks:
                            checked.append(design_checks(o, info, exp, plant, scales, ops,
                                                         walls, master_model, where))
                    mans += made
                elif isinstance(o, COUPLINGS):
                    mans += coupling_objective(o, cc, where)
                elif isinstance(o.task, s.JointTaskSpec):
                    mans.append(objective(o, mdl, plant.nv, True, start, where=where))
                else:
                    raise ConfigError(f"{where}: a compound plant takes coupling objectives and "
                                      "joint tasks")
            levels.append(Level(lv.name, mans, law(lv.law)))
        act = _actuation(c.actuation, plant, master_model)
        ctrl = SlidingModeController(
            mdl, levels, estimator=estimator(c.estimator), actuation=act, period=T,
            position_signal="q", command_names=c.command_names or cmd_default,
            torque_names=c.torque_names or tau_default, rank_tol=c.rank_tol, damping=c.damping,
            engine=c.engine)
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
    sensor_schedule(sensors, timing)  # periods dividing T, checked before the run
    q0, v0, _ = plant.initial_state()
    tau_init = _initial_force(c.initial_force, plant, mdl, w, q0, v0)
    return BuiltSites(model=mdl, world=w, controller=controller, actuation=act, sensors=sensors,
                      timing=timing, tau_init=tau_init, levels=levels, base_dir=base_dir,
                      plant=plant, sites=sites, link=link, couplings=couplings, operators=ops,
                      walls=walls, bounds=plant.effort_limit.tolist(), design=checked)


def _model(plant: CompoundPlant, scales: dict[str, float]) -> tuple[Any, Any, Any]:
    """(controller model, handle task or None, five-bar nominal model or None): a fresh copy."""
    fb = plant.five_bar
    if fb is None:
        from ..plants.models import ConstantInertiaModel

        masses = [d.mass * scales[d.name] for d in plant.devices]
        return ConstantInertiaModel(np.diag(np.asarray(masses, dtype=float))), None, None
    from ..plants.compound import HandleTask, TeleoperatorModel
    from ..plants.five_bar import ConstrainedRigidBodyModel

    mm = fb.plant.nominal_model(mass_scale=scales[fb.name])
    if not isinstance(mm, ConstrainedRigidBodyModel):  # pragma: no cover - by construction
        raise ConfigError("the five-bar's nominal model must be constrained")
    model = TeleoperatorModel(mm, [d.mass * scales[d.name] for d in plant.devices[1:]])
    return model, HandleTask(mm, model.nv), mm


def _actuation(spec: Any, plant: CompoundPlant, master_model: Any) -> Actuation:
    sat = saturation(spec.saturation, plant)
    fb = plant.five_bar
    if fb is None:
        if not isinstance(spec, s.DirectActuation):
            raise ConfigError("controller.actuation: a compound plant of axes takes 'direct' "
                              "(one force per device)")
        return DirectActuation(sat)
    if not isinstance(spec, s.ConstrainedActuationSpec):
        raise ConfigError("controller.actuation: a five-bar master takes 'constrained' (its base "
                          "torques tau_a = J_r^T F; the stages' forces directly)")
    from ..control.constrained_actuation import ConstrainedActuation, TeleoperatorActuation
    from ..plants.five_bar import ACTUATED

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
