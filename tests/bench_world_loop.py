"""Per-step cost of the compound worlds' sites loop: the Python loop against the compiled world
loop (engine/world_loop.py), on the bilateral pair centralized and split over a 2 ms link.

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_world_loop.py --benchmark-columns=median,min,rounds

Each benchmark stores ``us_per_step`` (median wall time of one run / control steps) in its
``extra_info``; the ratio of the two engines is the speed-up of ``engine="compiled"``.
"""

from __future__ import annotations

import warnings

import pytest

from slidingmodes.engine import simulate_sites
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning

#: simulated time of one benchmarked run [s] (the default scenario runs 40 s)
DURATIONS = {"reference": 0.5, "compiled": 8.0}


@pytest.mark.parametrize("delay", [0.0, 0.002])
@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_bilateral_sites_loop_per_step(benchmark, engine, delay):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        p = load_builtin("bilateral-1dof").build({"duration": DURATIONS[engine], "delay": delay})

    def run():
        return simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link,
                              tau_init=p.tau_init, engine=engine)

    run()  # warm-up (numba cache load)
    traj = benchmark.pedantic(run, rounds=3 if engine == "reference" else 10, iterations=1)
    n_steps = traj.n
    benchmark.extra_info["control_steps"] = n_steps
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / n_steps * 1e6
