"""Speed-up of a sweep on 2 local workers over 1: the issue's pzt-force-limit sweep.

Not collected by default. Run with::

    .venv/bin/pytest tests/bench_sweep.py --benchmark-columns=min,rounds -s

Each benchmark is one whole sweep as ``slidingmodes sweep`` runs it (cluster start, the 12 runs
F_r in {8, 11.5, 15, 22.5} N x 3 seeds at the scenario's full duration, the table and the metric
figures), in a fresh folder. ``extra_info`` holds the wall time; the 2-worker benchmark also stores
``speedup_over_1_worker`` (and prints it) when the 1-worker one ran before it in the session.
``SLIDINGMODES_BENCH_DURATION`` [s] shortens the simulated time for a quick look.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from slidingmodes.sweep.plan import build_plan
from slidingmodes.sweep.resolve import resolve_scenario
from slidingmodes.sweep.runner import run_sweep

_WALL: dict[int, float] = {}


def _plan():
    fixed = {"position_noise": 1e-9}  # the seed reaches the sensor noise
    if os.environ.get("SLIDINGMODES_BENCH_DURATION"):
        fixed["duration"] = float(os.environ["SLIDINGMODES_BENCH_DURATION"])
    return build_plan(resolve_scenario("pzt-force-limit"), {"F_r": [8, 11.5, 15, 22.5]},
                      fixed=fixed, seeds=3)


@pytest.mark.parametrize("workers", [1, 2])
def test_sweep_workers(benchmark, tmp_path: Path, workers: int) -> None:
    plan = _plan()
    folders = iter(tmp_path / f"round{i}" for i in range(100))

    def sweep() -> None:
        t0 = time.perf_counter()
        s = run_sweep(plan, next(folders), workers=workers)
        _WALL[workers] = time.perf_counter() - t0
        if s.done != len(plan.runs):
            raise RuntimeError(f"{s.failed} runs failed")

    benchmark.pedantic(sweep, rounds=1, iterations=1)
    benchmark.extra_info["wall_time_s"] = _WALL[workers]
    benchmark.extra_info["runs"] = len(plan.runs)
    if workers == 2 and 1 in _WALL:
        ratio = _WALL[1] / _WALL[2]
        benchmark.extra_info["speedup_over_1_worker"] = ratio
        print(f"\nsweep of {len(plan.runs)} runs: 1 worker {_WALL[1]:.1f} s, 2 workers "
              f"{_WALL[2]:.1f} s, speed-up {ratio:.2f}")
