"""Per-step cost of the PZT closed loop: Python reference loop against the compiled loop.

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_loops.py --benchmark-columns=median,min,rounds

Each benchmark stores ``us_per_step`` (median wall time of one run / control steps) in its
``extra_info``; the ratio of the two is the speed-up of ``engine="compiled"``.
"""

from __future__ import annotations

import pytest

from slidingmodes.engine import compile_loop, simulate
from slidingmodes.experiment.files import load_builtin

#: simulated time of one benchmarked run [s] (the default scenario runs 10 pi s)
DURATIONS = {"reference": 0.1, "compiled": 3.0}


def _parts(engine: str):
    # contact from t = 0 and a faster reference: contact, force mode and free motion all occur
    return load_builtin("pzt-force-limit").build(
        {"duration": DURATIONS[engine], "contact_time": 0.0, "x_r_omega": 20.0})


@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_pzt_loop_per_step(benchmark, engine):
    parts = _parts(engine)
    args = (parts.world, parts.controller, parts.sensors, parts.timing)
    loop = compile_loop(*args, tau_init=parts.tau_init)
    assert loop is not None, "the PZT loop must be supported by the compiled engine"
    n_steps = loop.n_steps
    simulate(*args, tau_init=parts.tau_init, engine=engine)  # warm-up (numba cache load)

    def run():
        return simulate(*args, tau_init=parts.tau_init, engine=engine)

    traj = benchmark.pedantic(run, rounds=5 if engine == "reference" else 10, iterations=1)
    assert traj.n == n_steps
    benchmark.extra_info["control_steps"] = n_steps
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / n_steps * 1e6
