"""The first run's kernels started compiling as soon as the run is known (issue 9, target 2).

After a fresh install the first run compiles its kernels, half of them in a helper process
(:mod:`slidingmodes.engine.precompile`). The run itself reaches them only after the design
check (a linearization, several seconds cold) and the build; :func:`start_compiling`, called by
``slidingmodes run`` right after the parameters are validated, builds the experiment (a few
milliseconds) and starts that helper then, so that those seconds overlap its compile. Only the
compiled 1-DOF loop is started this way (:func:`slidingmodes.engine.loop.start_compiling`);
every other run starts its helper where it reaches its kernels, as before. With the kernels
cached (every run after the first) nothing is built or started.
"""

from __future__ import annotations

from typing import Any

from .built import BuiltRun


def start_compiling(scenario: Any, params: Any) -> bool:
    """Start compiling the kernels of the run of ``scenario`` with the validated ``params``
    (a pydantic model of its parameters) when they are not cached; True when a helper's
    kernels were handed out (or already cached), False when the run is not the compiled 1-DOF
    loop or could not be built here (the run then reports its own errors)."""
    from ..engine import loop, precompile

    experiment_of = getattr(scenario, "experiment", None)
    if experiment_of is None:
        return False
    if precompile.cached("loop") and precompile.cached("step"):
        return True  # a warm cache: nothing to start, nothing to build
    from .build import build_experiment

    try:
        exp = experiment_of(params)
        if exp.simulation.engine == "reference":
            return False
        parts = build_experiment(exp, getattr(scenario, "base_dir", None))
    except Exception:  # best effort only: the run builds again and says why, in its own words
        return False
    if not isinstance(parts, BuiltRun):
        return False
    return loop.start_compiling(parts.world, parts.controller, parts.sensors, parts.timing,
                                record=exp.timing.record, tau_init=parts.tau_init)
