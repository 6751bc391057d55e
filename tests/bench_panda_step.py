"""One controller step of panda-plane (3 levels: 1-D plane constraint, 3-D hand position, 7-D
posture) against Pinocchio's ``computeAllTerms`` for the same configuration, in the same process.

Not collected by default. Run with::

    .venv/bin/python -m pytest tests/bench_panda_step.py --benchmark-only -p no:xdist \\
        --benchmark-columns=median,min,rounds

Benchmarks (each stores ``us_per_step`` and ``ratio_to_computeAllTerms`` in its ``extra_info``;
``computeAllTerms`` is timed again inside every benchmark, so each ratio is a same-process ratio):

* ``computeAllTerms`` -- the Pinocchio call alone (the unit of the ratios);
* ``pinocchio_floor`` -- the binding calls the Python reference makes for this controller:
  computeAllTerms, updateFramePlacements, computeMinverse, getFrameJacobian and
  getFrameClassicalAcceleration (the frame's, once, as the model caches them);
* ``step_dynamics`` -- the Pinocchio calls the compiled step makes instead (``crba`` in the world
  convention and ``rnea(q, v, 0)``: what the kernel reads, bit for bit as computeAllTerms gives it);
* ``reference`` -- ``SlidingModeController.step`` with ``engine="reference"``;
* ``compiled_step`` -- ``step`` with the compiled engine: Measurement in, ``ControlOutput``
  with the full channel dict (59 channels) out, as the simulator uses it;
* ``compiled_law`` -- :meth:`FastStep.compute <slidingmodes.engine.step.FastStep.compute>`:
  the step's Pinocchio calls plus the kernel, arrays in, command array out (what a
  real-time loop needs);
* ``kernel`` -- the numba kernel alone (through its Python entry), with the Pinocchio calls of
  the step already made;
* ``limited_step`` -- one step of panda-limits' LimitedController (30 limits, torque box), both
  engines.
"""

from __future__ import annotations

import statistics
import timeit
import warnings
from typing import Any

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from slidingmodes.core.types import Measurement  # noqa: E402
from slidingmodes.engine import CompiledController  # noqa: E402
from slidingmodes.experiment.files import load_builtin  # noqa: E402

ROUNDS = 40
ITERATIONS = 250


def _controller(engine: str) -> dict[str, Any]:
    """The panda-plane controller at its configuration: home, reset, one step taken."""
    parts = load_builtin("panda-plane").build({})
    ctl = parts.controller
    ctl.engine = engine
    c = CompiledController(ctl) if engine == "compiled" else ctl
    q0 = parts.plant.q0.copy()
    v0 = np.zeros(q0.size)
    m0 = Measurement(0.0, {"q": q0, "v": v0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c.reset(m0, parts.tau_init)
        c.step(m0)  # first step: rank-loss warnings, caches
    return {"controller": c, "q": q0, "v": v0 + 0.01, "model": c.model}


def _cat_us(model: Any, q: Any, v: Any) -> float:
    """Median time of one computeAllTerms [us], measured now, in this process."""
    m, d = model.pin_model, model.data
    f = pin.computeAllTerms
    runs = timeit.repeat(lambda: f(m, d, q, v), number=2000, repeat=7)
    return statistics.median(runs) / 2000 * 1e6


def _record(benchmark: Any, setup: dict[str, Any]) -> None:
    us = benchmark.stats.stats.median * 1e6  # pedantic(iterations=n) reports one call
    cat = _cat_us(setup["model"], setup["q"], setup["v"])
    benchmark.extra_info["us_per_step"] = us
    benchmark.extra_info["computeAllTerms_us"] = cat
    benchmark.extra_info["ratio_to_computeAllTerms"] = us / cat


def _run(benchmark: Any, fn: Any, rounds: int = ROUNDS, iterations: int = ITERATIONS) -> None:
    benchmark.pedantic(fn, rounds=rounds, iterations=iterations, warmup_rounds=2)


def test_computeAllTerms(benchmark: Any) -> None:
    s = _controller("reference")
    m, d = s["model"].pin_model, s["model"].data
    q, v = s["q"], s["v"]
    _run(benchmark, lambda: pin.computeAllTerms(m, d, q, v))
    _record(benchmark, s)


def test_pinocchio_floor(benchmark: Any) -> None:
    s = _controller("reference")
    m, d = s["model"].pin_model, s["model"].data
    q, v = s["q"], s["v"]
    fid = m.getFrameId("panda_hand_tcp")
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def calls() -> None:
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacements(m, d)
        pin.computeMinverse(m, d, q)
        pin.getFrameJacobian(m, d, fid, lwa)
        pin.getFrameClassicalAcceleration(m, d, fid, lwa)

    _run(benchmark, calls)
    _record(benchmark, s)


def test_step_dynamics(benchmark: Any) -> None:
    s = _controller("compiled")
    fast = s["controller"].fast
    q, v = s["q"], s["v"]
    _run(benchmark, lambda: fast._dynamics(q, v))
    _record(benchmark, s)


@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_step(benchmark: Any, engine: str) -> None:
    s = _controller(engine)
    c = s["controller"]
    assert (getattr(c, "fast", None) is not None) == (engine == "compiled")
    sig = {"q": s["q"], "v": s["v"]}
    clock = iter(range(1, 10**9))
    T = c.period

    def step() -> None:
        c.step(Measurement(next(clock) * T, sig))

    if engine == "reference":  # about 100 times slower: fewer steps
        _run(benchmark, step, rounds=10, iterations=20)
    else:
        _run(benchmark, step)
    _record(benchmark, s)


def test_compiled_law(benchmark: Any) -> None:
    s = _controller("compiled")
    fast = s["controller"].fast
    q, v = s["q"], s["v"]
    clock = iter(range(1, 10**9))
    T = s["controller"].period
    _run(benchmark, lambda: fast.compute(next(clock) * T, q, v))
    assert np.all(np.isfinite(fast.u))
    _record(benchmark, s)


def test_kernel(benchmark: Any) -> None:
    from slidingmodes.engine.kernels import array_args, step_address, step_entry

    s = _controller("compiled")
    fast = s["controller"].fast
    q, v = s["q"], s["v"]
    F = np.zeros(3)
    fast._dynamics(q, v)  # the Pinocchio calls of the step
    args = (*array_args(fast.iw, fast.fw), step_address())
    step_kernel = step_entry()
    clock = iter(range(1, 10**9))
    T = s["controller"].period
    _run(benchmark, lambda: step_kernel(next(clock) * T, q, v, F, *args))
    _record(benchmark, s)


@pytest.mark.parametrize("engine", ["reference", "compiled"])
def test_limited_step(benchmark: Any, engine: str) -> None:
    """One step of panda-limits' LimitedController (30 limits, torque and rate box) at home,
    reference step against the compiled step (engine/limited.py)."""
    parts = load_builtin("panda-limits").build({})
    ctl = parts.controller
    ctl.engine = engine
    c = CompiledController(ctl) if engine == "compiled" else ctl
    q0 = parts.plant.q0.copy()
    m0 = Measurement(0.0, {"q": q0, "v": np.zeros(q0.size)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c.reset(m0, parts.tau_init)
        c.step(m0)
    sig = {"q": q0, "v": np.full(q0.size, 0.01)}
    clock = iter(range(1, 10**9))
    T = c.period

    def step() -> None:
        c.step(Measurement(next(clock) * T, sig))

    if engine == "reference":
        _run(benchmark, step, rounds=10, iterations=20)
    else:
        _run(benchmark, step)
    _record(benchmark, {"controller": c, "q": q0, "v": sig["v"], "model": c.model})
