"""From an :class:`~slidingmodes.experiment.schema.Experiment` to objects (nothing runs here).

:func:`build_experiment` is the inspectable build step: plant, world, model, controller, sensors,
timing, the force held before t = 0, as a typed result (:mod:`.built`);
:func:`~slidingmodes.experiment.build_run.run_experiment` simulates it. Built-in scenarios that
are single experiments are written as experiments and built here, so that a scenario and the file
``slidingmodes export`` writes for it are the same thing. The pieces are built in
:mod:`.build_parts`, a compound (teleoperation) plant in :mod:`.build_bilateral`.
"""

from __future__ import annotations

from pathlib import Path

from ..control.controller import Level
from ..errors import ConfigError, ParameterError
from ..references import Reference
from ..sim.sensors import Sensor
from ..sim.simulate import Timing
from . import schema as s
from .build_bilateral import build_compound
from .build_checks import check_five_bar_workspace
from .build_limits import check_velocity_noise
from .build_limits import controller as limited_controller
from .build_parts import (
    InitialState,
    actuation,
    estimator,
    initial_force,
    is_one_dof,
    law,
    model,
    objective,
    plant,
    table,
    world,
)
from .built import Built, BuiltCase, BuiltCases, BuiltRun, BuiltSites
from .presets import find_preset


def check_parameters(exp: s.Experiment) -> None:
    """The file's ``[[checks]]``: a false condition is a ParameterError naming its parameter."""
    for chk in exp.checks:
        if not chk.condition:
            raise ParameterError(chk.parameter, chk.value, chk.allowed)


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


def build_experiment(exp: s.Experiment, base_dir: Path | None = None) -> Built:
    """Every object of the experiment, ready to simulate (nothing has run).

    Returns a :class:`~.built.BuiltRun` (a single plant), a :class:`~.built.BuiltSites` (a
    compound plant: its sites, link, couplings, operators, walls and force bounds; the run goes
    through :func:`~slidingmodes.sim.link.simulate_sites`) or, for an experiment with
    ``[[cases]]``, a :class:`~.built.BuiltCases` with every enabled case built. The ``[[checks]]``
    run first and the preset is found, so a bad file fails here, before any work. Relative
    paths (a URDF, a preset) are relative to ``base_dir`` (default: the working folder)."""
    check_parameters(exp)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if exp.preset is not None:
        find_preset(exp.preset, base)
    if exp.cases:
        return _build_cases(exp, base)
    if isinstance(exp.plant, s.CompoundPlantSpec):
        if exp.limits is not None and exp.limits.enabled:
            raise ConfigError("limits: a [limits] table needs a single robot plant (type = "
                              "'robot' or 'urdf'); a compound plant has its force bounds")
        return build_compound(exp, exp.plant, base)
    return _build_single(exp, base)


def _build_cases(exp: s.Experiment, base: Path) -> BuiltCases:
    cases = []
    for case, sub in exp.case_experiments():
        if case is None:  # pragma: no cover - an experiment with cases has named ones
            raise ConfigError("cases: a case without a name")
        try:
            built = build_experiment(sub, base)
        except ConfigError as exc:
            raise ConfigError(f"case '{case.name}': {exc}") from None
        if isinstance(built, BuiltCases):  # pragma: no cover - a case has no cases
            raise ConfigError(f"case '{case.name}': cases do not nest")
        cases.append(BuiltCase(case.name, case.channel_prefix, sub, built))
    return BuiltCases(cases, base)


def _check_five_bar_references(exp: s.Experiment, pl: object, levels: list[Level]) -> None:
    """A five-bar handle reference stays in the workspace (:func:`check_five_bar_workspace`)."""
    for i, lv in enumerate(exp.levels):
        for j, o in enumerate(lv.objectives):
            ref = getattr(levels[i].manifolds[j], "reference", None)
            tk = getattr(o, "task", None)
            if (isinstance(tk, s.PlanarFramePositionSpec) and tk.frame == "handle"
                    and isinstance(ref, Reference)
                    and not isinstance(o, s.VirtualConstraintSpec)):
                check_five_bar_workspace(pl, ref, exp.timing.duration,
                                         f"levels[{i}].objectives[{j}].reference")


def _build_single(exp: s.Experiment, base: Path) -> BuiltRun:
    """A single-plant experiment (1-DOF, robot, URDF, five-bar)."""
    _single_plant_only(exp)
    pl = plant(exp.plant, base)
    mdl = model(exp, pl)
    one_dof = is_one_dof(exp)
    nv = pl.nv
    start = InitialState(pl, mdl, exp.timing.control_period)
    levels = [Level(lv.name, [objective(o, mdl, nv, one_dof, start,
                                        where=f"levels[{i}].objectives[{j}]")
                              for j, o in enumerate(lv.objectives)], law(lv.law))
              for i, lv in enumerate(exp.levels)]
    if isinstance(exp.plant, s.FiveBarPlantSpec):
        _check_five_bar_references(exp, pl, levels)
    c = exp.controller
    act = actuation(c.actuation, pl, mdl)
    _, v0, _ = pl.initial_state()
    controller = limited_controller(
        exp.limits, mdl, levels, start, estimator=estimator(c.estimator), actuation=act,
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
    for k, x in enumerate(sensors):
        if x.label == c.position_signal:
            check_velocity_noise(controller, x.quantization, f"sensors[{k}].quantization",
                                 start.q0)
    T = exp.timing.control_period
    periods = [x.period if x.period is not None else T for x in exp.sensors]
    h = min(periods) / exp.timing.substeps
    timing = Timing(T, h, exp.timing.duration)
    tau_init = initial_force(exp, pl, mdl, start)
    tb = None if one_dof or isinstance(exp.plant, s.FiveBarPlantSpec) else table(exp, start)
    w = world(exp, pl, h, tau_init, tb)
    return BuiltRun(model=mdl, world=w, controller=controller, actuation=act, sensors=sensors,
                    timing=timing, tau_init=tau_init, levels=levels, base_dir=base, plant=pl,
                    table=tb)


__all__ = ["Built", "BuiltCase", "BuiltCases", "BuiltRun", "BuiltSites", "build_experiment"]
