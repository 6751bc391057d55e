"""Per-step cost of the Panda worlds: the Python loop on the Python world (sim/multibody_world.py,
the controller's compiled step) against the compiled multibody loop (engine/multibody.py), in
panda-plane's and panda-contact's default configuration, and one evaluation of the right-hand
side (the world's ``derivative`` against the loop's ``computeAllTerms`` + stage kernel).

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_world_multibody.py --benchmark-columns=median,min,rounds

Each loop benchmark stores ``us_per_step`` (median wall time of one run / control steps) in its
``extra_info``; the evaluation benchmark ``us_per_evaluation``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.engine import multibody, simulate
from slidingmodes.experiment.files import load_builtin

#: simulated time of one benchmarked run [s]
DURATION = 0.5


def _build(name: str, duration: float = DURATION):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_builtin(name).build({"duration": duration})


@pytest.mark.parametrize("engine", ["reference", "auto"])
@pytest.mark.parametrize("name", ["panda-plane", "panda-contact"])
def test_panda_loop_per_step(benchmark, name, engine):
    p = _build(name)

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if engine == "reference":  # the Python loop and world, the compiled controller step
                return simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                                compiled=False)
            return simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init)

    run()  # warm-up (numba cache load)
    traj = benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["control_steps"] = traj.n
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / traj.n * 1e6


@pytest.mark.parametrize("compiled", [False, True])
def test_panda_evaluation(benchmark, compiled):
    p = _build("panda-contact", 0.01)
    world = p.world
    y = world.initial_state()
    y[9] = 0.3
    u = np.linspace(-1.0, 1.0, 7)
    f = (multibody.CompiledMultibodyLoop(world, p.controller, p.sensors, p.timing, None, 0)
         .derivative if compiled else world.derivative)

    def run():
        for _ in range(16):
            f(0.0, y, u)

    run()
    benchmark.pedantic(run, rounds=200, iterations=5)
    benchmark.extra_info["us_per_evaluation"] = benchmark.stats.stats.median / 16 * 1e6
