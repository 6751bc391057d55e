"""Per-step cost of the five-bar worlds: the Python world (sim/constrained_world.py) against its
compiled integrator (engine/constrained.py), in fivebar-task's Python loop and bilateral-xy's
Python sites' loop, fivebar-task's Python controller against its compiled step
(engine/constrained_step.py), and the integrator alone (16 evaluations: 4 RK4 steps).

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_world_constrained.py --benchmark-columns=median,min,rounds

Each loop benchmark stores ``us_per_step`` (median wall time of one run / control steps) in its
``extra_info``; the integrator benchmark ``us_per_evaluation``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.engine import constrained, simulate, simulate_sites
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning
from slidingmodes.plants.five_bar import FiveBarPlant
from slidingmodes.sim.constrained_world import ConstrainedWorld

#: simulated time of one benchmarked run [s]
DURATION = 0.5


def _build(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        return load_builtin(name).build({"duration": DURATION})


@pytest.mark.parametrize("engine", ["reference", "auto"])
@pytest.mark.parametrize("name", ["fivebar-task", "bilateral-xy"])
def test_five_bar_loop_per_step(benchmark, name, engine):
    p = _build(name)

    def run():
        if name == "bilateral-xy":
            return simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link,
                                  tau_init=p.tau_init, engine=engine)
        return simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                        engine=engine)

    run()  # warm-up (numba cache load)
    traj = benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["control_steps"] = traj.n
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / traj.n * 1e6


@pytest.mark.parametrize("step", ["python", "compiled"])
def test_fivebar_task_controller_step(benchmark, step):
    """fivebar-task's Python loop (compiled integrator) with the Python controller or the
    compiled constrained step (engine/constrained_step.py), CPU time per control step."""
    import time

    from slidingmodes.engine import constrained_step
    from slidingmodes.sim import simulate as sim

    def run():
        p = _build("fivebar-task")
        constrained.install(p.world)
        ctrl = constrained_step.for_run(p.controller) if step == "compiled" else p.controller
        t0 = time.process_time()
        traj = sim.simulate(p.world, ctrl, p.sensors, p.timing, tau_init=p.tau_init)
        run.cpu.append(time.process_time() - t0)
        return traj

    run.cpu = []  # type: ignore[attr-defined]
    run()  # warm-up (numba cache load)
    traj = benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["control_steps"] = traj.n
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / traj.n * 1e6
    benchmark.extra_info["cpu_us_per_step_min"] = min(run.cpu[1:]) / traj.n * 1e6  # type: ignore[attr-defined]


@pytest.mark.parametrize("compiled", [False, True])
def test_five_bar_integrator_per_evaluation(benchmark, compiled):
    world = ConstrainedWorld(FiveBarPlant())
    if compiled:
        constrained.install(world)
    y0 = world.initial_state()
    u = np.array([0.05, -0.03])

    def run():
        return world.integrate(y0, 0.0, u, 2.5e-4, 4)

    run()
    benchmark.pedantic(run, rounds=200, iterations=5)
    benchmark.extra_info["us_per_evaluation"] = benchmark.stats.stats.median / 16 * 1e6
