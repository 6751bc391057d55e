"""Per-step cost of the PZT closed loop: Python reference loop against the compiled loop.

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_loops.py --benchmark-columns=median,min,rounds

Each benchmark stores ``us_per_step`` (median wall time of one run / control steps) in its
``extra_info``; the ratio of the two is the speed-up of ``engine="compiled"``. The compiled one
also stores ``kernel_cpu_us_per_step``: the CPU time (``time.process_time``) spent inside the
loop's kernel ``loop_kernels.loop_run`` per control step, median over the rounds -- the loop
itself, without building the run's arrays and assembling the trajectory (issue 9, target 3).
"""

from __future__ import annotations

import statistics
import time

import pytest

from slidingmodes.engine import compile_loop, loop_kernels, simulate
from slidingmodes.experiment.files import load_builtin

#: simulated time of one benchmarked run [s] (the default scenario runs 10 pi s)
DURATIONS = {"reference": 0.1, "compiled": 3.0}


def _parts(engine: str):
    # contact from t = 0 and a faster reference: contact, force mode and free motion all occur
    return load_builtin("pzt-force-limit").build(
        {"duration": DURATIONS[engine], "contact_time": 0.0, "x_r_omega": 20.0})


@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_pzt_loop_per_step(benchmark, engine, monkeypatch):
    parts = _parts(engine)
    args = (parts.world, parts.controller, parts.sensors, parts.timing)
    loop = compile_loop(*args, tau_init=parts.tau_init)
    assert loop is not None, "the PZT loop must be supported by the compiled engine"
    n_steps = loop.n_steps
    simulate(*args, tau_init=parts.tau_init, engine=engine)  # warm-up (numba cache load)
    kernel_cpu: list[float] = []  # CPU seconds in loop_run, per round
    inner = loop_kernels.loop_run

    def timed_loop_run(*a):
        c0 = time.process_time()
        status = inner(*a)
        kernel_cpu[-1] += time.process_time() - c0
        return status

    monkeypatch.setattr(loop_kernels, "loop_run", timed_loop_run)

    def run():
        kernel_cpu.append(0.0)
        return simulate(*args, tau_init=parts.tau_init, engine=engine)

    traj = benchmark.pedantic(run, rounds=5 if engine == "reference" else 10, iterations=1)
    assert traj.n == n_steps
    benchmark.extra_info["control_steps"] = n_steps
    benchmark.extra_info["us_per_step"] = benchmark.stats.stats.median / n_steps * 1e6
    if engine == "compiled":
        benchmark.extra_info["kernel_cpu_us_per_step"] = (
            statistics.median(kernel_cpu) / n_steps * 1e6)
