"""Where a run is assembled: the engine chosen for the loop and for the controller's step.

:func:`simulate` is :func:`slidingmodes.sim.simulate.simulate` with the compiled engine:

* ``engine="auto"`` (default): the compiled 1-DOF closed loop (:mod:`.loop`) or, for a Panda
  world (``MultibodyWorld``), the compiled multibody loop (:mod:`.multibody`) when it covers the
  configuration, else the Python loop of :mod:`slidingmodes.sim.simulate`;
* ``engine="compiled"``: the compiled loop, or a ParameterError naming what it does not cover;
* ``engine="reference"``: the Python loop.

In the Python loop the controller's own ``engine`` setting (a plain string of
:class:`~slidingmodes.control.controller.SlidingModeController`) chooses its step: ``"auto"``
the compiled step of :mod:`.step` (of :mod:`.constrained_step` on a five-bar's constrained
model or bilateral-xy's compound one) when it supports the controller (else the reference step),
``"compiled"`` that step or a ParameterError, ``"reference"`` the Python step.
:func:`simulate_sites` does the same for the sites of a split controller; with
``engine="compiled"`` it runs the compiled world loop of :mod:`.world_loop` instead.

Both install the compiled integrator of :mod:`.constrained` on a five-bar world
(``ConstrainedWorld``, or a ``TeleoperatorWorld``'s master, with the teleoperator's compiled
sensor ticks of :mod:`.teleop_ticks`) for the Python loop unless
``engine="reference"`` (or, in :func:`simulate`, ``compiled=False``) asks for the definition;
the values agree with the Python world's to rounding.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..errors import ParameterError
from ..sim import link as sim_link
from ..sim import simulate as sim
from ..sim.sensors import Sensor
from ..sim.stability import check_integration_step
from ..sim.world import World
from .constrained_step import for_run
from .loop import compile_loop, unsupported_reason
from .world_loop import compile_world_loop
from .world_loop import unsupported_reason as world_unsupported_reason

ENGINES = ("auto", "compiled", "reference")
#: the module of the five-bar world (imported wherever one was built)
_CONSTRAINED_WORLD = __name__.rsplit(".", 2)[0] + ".sim.constrained_world"
#: the modules of the Panda worlds (the compiled multibody loop's, and the MuJoCo backend's)
_MULTIBODY_WORLDS = tuple(__name__.rsplit(".", 2)[0] + f".sim.{m}"
                          for m in ("multibody_world", "mujoco_backend"))


def simulate(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: sim.Timing,
    *,
    seed: int = 0,
    tau_init: ArrayLike | None = None,
    record: str = "control",
    progress: sim.ProgressFn | None = None,
    compiled: bool = True,
    meta: dict[str, Any] | None = None,
    engine: str = "auto",
) -> Trajectory:
    """Run a sampled-data closed loop on the engine chosen (module docstring).

    Arguments as for :func:`slidingmodes.sim.simulate.simulate`; ``compiled=False`` asks for the
    reference integrator, which also rules out the compiled loop.
    """
    if engine not in ENGINES:
        raise ParameterError("engine", engine, f"one of {ENGINES}")
    sim.check_run(controller, sensors, timing, record)
    check_integration_step(world, timing.control_period, timing.integration_step)
    if engine != "reference":
        loop: Any = None
        if compiled:
            loop = compile_loop(
                world, controller, sensors, timing, record=record, tau_init=tau_init, seed=seed
            )
            if loop is None and _multibody(world):
                from . import multibody

                loop = multibody.compile_multibody(world, controller, sensors, timing,
                                                   record=record, tau_init=tau_init, seed=seed)
        # the loop runs in chunks whenever it reports progress: Ctrl-C (KeyboardInterrupt) is
        # seen between chunks, so a run without a progress bar still reports to a no-op
        chunked = progress if progress is not None else _no_progress
        traj = None if loop is None else loop.run(progress=chunked, meta=meta)
        if traj is not None:
            return traj
        if engine == "compiled" and loop is None:
            reason = (
                _unsupported(world, controller, sensors, timing, record, tau_init)
                if compiled
                else "compiled=False asks for the reference integrator"
            )
            raise ParameterError(
                "engine", engine, "a configuration the compiled loop supports",
                hint=f"not supported: {reason}; use engine='auto' or 'reference'",
            )
    _install_constrained(world, on=engine != "reference" and compiled)
    return sim.simulate(
        world, for_run(controller), sensors, timing, seed=seed, tau_init=tau_init, record=record,
        progress=progress, compiled=compiled, meta=meta,
    )


def _multibody(world: Any) -> bool:
    """A Panda world (the analytic MultibodyWorld, or the MuJoCo backend's): the compiled
    multibody loop of :mod:`.multibody` is tried, or names why not."""
    return any(sys.modules.get(m) is not None and type(world).__module__ == m
               for m in _MULTIBODY_WORLDS)


def _unsupported(world: Any, controller: SlidingModeController, sensors: Sequence[Sensor],
                 timing: sim.Timing, record: str, tau_init: ArrayLike | None) -> str | None:
    """Why no compiled loop covers this run: the multibody loop's reason for a Panda world,
    the 1-DOF loop's otherwise."""
    if _multibody(world):
        from . import multibody

        return multibody.unsupported_reason(world, controller, sensors, timing, record=record,
                                            tau_init=tau_init)
    return unsupported_reason(world, controller, sensors, timing, tau_init=tau_init)


def _install_constrained(world: Any, on: bool) -> None:
    """The compiled integrator of :mod:`.constrained` on the five-bar worlds inside ``world``
    (on) or off; nothing to do (and nothing imported) where no five-bar world was ever built."""
    if sys.modules.get(_CONSTRAINED_WORLD) is None:
        return
    from . import constrained

    constrained.install(world, on)


def _no_progress(fraction: float) -> None:
    """Progress nobody shows (the compiled loop still runs in chunks)."""


def simulate_sites(world: Any, sites: Sequence[sim_link.Site], sensors: Sequence[Sensor],
                   timing: sim.Timing, *, engine: str = "auto", **kw: Any) -> Trajectory:
    """:func:`slidingmodes.sim.link.simulate_sites` on the engine chosen; keywords as there.

    * ``engine="auto"`` (default): the compiled world loop (:mod:`.world_loop`: world, sensors,
      link and every site's controller in numba) when it covers the configuration, else the
      Python loop;
    * ``engine="compiled"``: the compiled world loop, or a ParameterError naming what it does
      not cover (a run whose very first step faults goes to the Python loop, as in
      :func:`simulate`);
    * ``engine="reference"``: the Python loop, each site's controller stepped by the engine its
      own ``engine`` setting chooses (module docstring).

    The world loop agrees with the Python loop to rounding (about 1e-9 of each channel's scale
    over 300 control steps), not bit for bit: the compound worlds' 2 x 2 and 3 x 3 levels are
    ill-conditioned (mass ratio 1e7) and the kernel's eigen-solve rounds differently from
    LAPACK's, and the slave's encoder quantizes, so over a full run the metrics differ from the
    Python loop's by up to a few 1e-3 -- the size of the Python loop's own change under a 1e-13
    change of the master's nominal mass (docs/performance.md).
    """
    if engine not in ENGINES:
        raise ParameterError("engine", engine, f"one of {ENGINES}")
    if engine != "reference":
        loop = compile_world_loop(world, sites, sensors, timing, link=kw.get("link"),
                                  seed=kw.get("seed", 0), tau_init=kw.get("tau_init"))
        if loop is None and engine == "compiled":
            reason = world_unsupported_reason(world, sites, sensors, timing, link=kw.get("link"))
            raise ParameterError("engine", engine, "a configuration the compiled loop supports",
                                 hint=f"not supported: {reason}; use engine='auto' or 'reference'")
        if loop is not None:
            progress = kw.get("progress")
            traj = loop.run(progress=progress if progress is not None else _no_progress,
                            meta=kw.get("meta"))
            if traj is not None:
                return traj
    _install_constrained(world, on=engine != "reference")
    run_sites = [dataclasses.replace(s, controller=for_run(s.controller)) for s in sites]
    return sim_link.simulate_sites(world, run_sites, sensors, timing, **kw)
