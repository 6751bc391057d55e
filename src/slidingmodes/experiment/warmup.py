"""The first run's kernels started compiling as soon as the run is known (issue 9, target 2).

After a fresh install the first run compiles its kernels, part of them in a helper process
(:mod:`slidingmodes.engine.precompile`). The run itself reaches them only after the design
check (a linearization, several seconds cold) and the build; :func:`start_compiling`, called by
``slidingmodes run`` right after the parameters are validated, builds the experiment (a few
milliseconds) and starts that helper then, so that those seconds overlap its compile: for the
compiled 1-DOF loop its kernels (:func:`slidingmodes.engine.loop.start_compiling`), for every
other compiled run (a robot's step, a five-bar, the sites of a compound world, each case of an
experiment with cases) the blocks each controller's program binds and the kernels its world's
loop calls (:func:`kernels_of`). Those the run reaches first (a world's kernels its design
check calls) it compiles itself, unless the helper has begun them (it then waits for it). The
run's own :func:`~slidingmodes.engine.precompile.start`, where it reaches its kernels, then
waits for that helper instead of starting another. With the kernels cached (every run after
the first) nothing is built or started.

A study (a scenario running many simulations, with no ``experiment`` of its own) names its
first simulation by a method ``first_point(params)``: the experiment of that point and the
folder its paths are relative to, ``(experiment, base_dir)`` (a study over a built-in
experiment: ``bilateral-delay``), or the keyword arguments of the
:func:`slidingmodes.engine.simulate` call it makes (``world``, ``controller``, ``sensors``,
``timing``, ``record``: a study that builds its parts itself, ``boundary-layer``); its kernels
are started then as an experiment's. The study's later points compile what they use beyond
the first's on their own first use.
"""

from __future__ import annotations

from typing import Any

from .built import BuiltCases, BuiltRun, BuiltSites


def kernels_of(built: Any) -> list[str]:
    """The kernels (:mod:`~slidingmodes.engine.precompile`'s names) of the compiled step, the
    blocks that the programs of ``built``'s controllers bind and the world loops' kernels
    (:data:`~slidingmodes.engine.precompile.WORLD_KERNELS`) of a
    :class:`~.built.BuiltRun`, :class:`~.built.BuiltSites` or :class:`~.built.BuiltCases`;
    the controllers the engine does not encode add nothing, and none at all gives []."""
    if isinstance(built, BuiltCases):
        runs: list[Any] = [c.parts for c in built.cases]
    else:
        runs = [built]
    controllers = []
    for r in runs:
        if isinstance(r, BuiltSites):
            controllers += [s.controller for s in r.sites]
        elif isinstance(r, BuiltRun):
            controllers.append(r.controller)
    return _kernels([r.world for r in runs], controllers)


def _kernels(worlds: list[Any], controllers: list[Any]) -> list[str]:
    """:func:`kernels_of` of these worlds and controllers."""
    from ..engine import parts, precompile, program

    kernels: list[str] = []
    for w in worlds:
        kernels += precompile.WORLD_KERNELS.get(type(w).__name__, [])
    blocks: list[str] = []
    for c in controllers:
        if program.unsupported_reason(c) is not None:
            continue
        blocks += ["part:" + name for name in parts.blocks_bound(program.encode(c).iw)]
    return list(dict.fromkeys(["step", *blocks, *kernels])) if blocks else []


def start_compiling(scenario: Any, params: Any) -> bool:
    """Start compiling the kernels of the run of ``scenario`` with the validated ``params``
    (a pydantic model of its parameters) when they are not cached -- a study's, those of its
    ``first_point`` (module docstring); True when a helper's kernels were handed out (or
    already cached), False when the run is not compiled or could not be built here (the run
    then reports its own errors)."""
    from ..engine import precompile
    from .files import StudyScenario

    experiment_of = getattr(scenario, "experiment", None)
    study = scenario.base if isinstance(scenario, StudyScenario) else scenario  # a study's file
    first_point = getattr(study, "first_point", None)
    if experiment_of is None and first_point is None:
        return False
    if precompile.cached("step"):
        return True  # a warm cache: nothing to build (a run's own blocks start where it is)
    from .build import build_experiment

    try:
        if experiment_of is not None:
            exp, base_dir = experiment_of(params), getattr(scenario, "base_dir", None)
        else:
            assert first_point is not None  # one of the two is there (checked above)
            point = first_point(params)
            if not isinstance(point, tuple):  # a study's own simulate() arguments
                return _start_simulation(**point)
            exp, base_dir = point
        if exp.simulation.engine == "reference":
            return False
        built = build_experiment(exp, base_dir)
        if isinstance(built, BuiltRun):
            return _start_simulation(built.world, built.controller, built.sensors, built.timing,
                                     record=exp.timing.record, tau_init=built.tau_init)
        tasks = kernels_of(built)
    except Exception:  # best effort only: the run builds again and says why, in its own words
        return False
    return _start(tasks)


def _start_simulation(world: Any, controller: Any, sensors: Any, timing: Any,
                      record: str = "control", tau_init: Any = None) -> bool:
    """:func:`start_compiling` of one :func:`slidingmodes.engine.simulate` call's arguments:
    the compiled 1-DOF loop's kernels, or the step's, the program's blocks and the world's."""
    from ..engine import loop

    if loop.start_compiling(world, controller, sensors, timing, record=record,
                            tau_init=tau_init):
        return True  # the compiled 1-DOF loop
    return _start(_kernels([world], [controller]))


def _start(tasks: list[str]) -> bool:
    """Hand ``tasks`` to the first run's helper (this process compiles the step kernel)."""
    from ..engine import precompile

    if not tasks:
        return False
    precompile.start_early(tasks, here=["step"])
    return True
