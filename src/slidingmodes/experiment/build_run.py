"""Running a built experiment: one simulation (the core loop, or the sites' loop of a compound
plant over its link), or its ``[[cases]]`` one after the other merged into one trajectory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core.trajectory import Trajectory
from ..engine import simulate, simulate_sites
from ..errors import ConfigError, ModelError, RunFailedError
from ..sim.simulate import ProgressFn
from . import schema as s
from .build import build_experiment
from .built import Built, BuiltCases, BuiltRun, BuiltSites


def run_experiment(
    exp: s.Experiment,
    base_dir: Path | None = None,
    *,
    progress: ProgressFn | None = None,
    parts: Built | None = None,
) -> tuple[Trajectory, Built]:
    """Build (unless ``parts`` are given) and simulate; returns the trajectory and the parts.

    Several enabled ``[[cases]]`` run one after the other; their channels (all but ``t``) are
    prefixed with each case's prefix in one trajectory (one case: unprefixed)."""
    if parts is None:
        parts = build_experiment(exp, base_dir)
    if not isinstance(parts, BuiltCases):
        return _run_one(exp, parts, progress), parts
    cases = parts.cases
    n = len(cases)
    channels: dict[str, Any] = {}
    specs: dict[str, Any] = {}
    meta: dict[str, Any] = {"scenario": exp.name, "cases": [c.name for c in cases]}
    for i, c in enumerate(cases):

        def prog(f: float, i: int = i) -> None:
            if progress is not None:
                progress((i + f) / n)

        traj = _run_one(c.experiment, c.parts, prog if progress is not None else None)
        c.trajectory = traj
        pre = c.prefix if n > 1 else ""
        if "t" in channels and not np.array_equal(channels["t"], traj["t"]):
            raise ConfigError(f"case '{c.name}': its samples differ from the first case's "
                              "(the cases share the timing)")
        channels["t"] = traj["t"]
        specs["t"] = traj.specs["t"]
        for k in traj:
            if k != "t":
                channels[pre + k] = traj[k]
                if k in traj.specs:
                    specs[pre + k] = traj.specs[k]
        meta.update({k: v for k, v in traj.meta.items() if k != "scenario"})
    return Trajectory(channels, specs, meta), parts


def _run_one(exp: s.Experiment, parts: BuiltRun | BuiltSites, progress: ProgressFn | None
             ) -> Trajectory:
    """The simulated run; a model that stops it midway (a frame task's orientation chart
    reached at pi rad, a constraint losing rank where the world cannot integrate through)
    is a failed run (:class:`RunFailedError`, exit 3), not a set-up error."""
    try:
        return _simulate(exp, parts, progress)
    except ModelError as e:
        raise RunFailedError(f"{exp.name}: the simulation stopped: {e}") from e


def _simulate(exp: s.Experiment, parts: BuiltRun | BuiltSites, progress: ProgressFn | None
              ) -> Trajectory:
    if isinstance(parts, BuiltSites):
        return simulate_sites(parts.world, parts.sites, parts.sensors, parts.timing,
                              link=parts.link, seed=exp.seed, tau_init=parts.tau_init,
                              progress=progress, meta={"scenario": exp.name},
                              engine=exp.simulation.engine)
    return simulate(parts.world, parts.controller, parts.sensors, parts.timing,
                    seed=exp.seed, tau_init=parts.tau_init, record=exp.timing.record,
                    progress=progress, engine=exp.simulation.engine,
                    meta={"scenario": exp.name})
