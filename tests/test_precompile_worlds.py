"""The world loops' kernels the first run's helper compiles (engine/precompile.py ``JIT``): the
signature it compiles is the one a run of each compiled world calls (so the run loads it from
numba's cache), and a run reaching a kernel the helper has begun waits for it instead of
compiling it a second time."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

from slidingmodes.engine import precompile
from slidingmodes.experiment import warmup
from slidingmodes.experiment.build import build_experiment
from slidingmodes.experiment.build_run import run_experiment
from slidingmodes.experiment.built import BuiltCases
from slidingmodes.experiment.files import load_builtin


@pytest.mark.parametrize("name", ["fivebar-task", "panda-plane", "bilateral-1dof", "bilateral-xy"])
def test_the_helper_compiles_the_signatures_a_run_calls(name: str) -> None:
    sc = load_builtin(name)
    exp = sc.experiment(sc.parameters({}))
    built = build_experiment(exp, sc.base_dir)
    tasks = [t for t in warmup.kernels_of(built) if t in precompile.JIT]
    world = type(built.world).__name__
    assert tasks == precompile.WORLD_KERNELS[world]  # what warmup hands out for this world
    parts = [c.parts for c in built.cases] if isinstance(built, BuiltCases) else [built]
    for p in parts:  # a short run: the same kernels, the same argument types
        p.timing = dataclasses.replace(p.timing, duration=20 * p.timing.control_period)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the short run's rank warnings
        run_experiment(exp, sc.base_dir, parts=built)
    for t in tasks:
        sigs = [tuple(s) for s in precompile.dispatcher(t).signatures]
        assert precompile.signature(t) in sigs, (t, sigs)


def test_a_run_waits_for_a_kernel_the_helper_has_begun(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    helper = precompile.Helper([])
    helper.tasks = ["jit:world_run", "jit:world_init"]
    helper.claims = str(tmp_path)
    helper.proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert precompile.claim(helper.claims, "jit:world_run")  # the helper compiles it
        done: list[float] = []

        def finish() -> None:  # the helper's marker, 0.3 s later
            time.sleep(0.3)
            done.append(time.perf_counter())
            precompile.claim(helper.claims, precompile.DONE + "jit:world_run")

        th = threading.Thread(target=finish)
        th.start()
        helper.claim_or_wait("jit:world_run")
        assert done and time.perf_counter() >= done[0]  # returned after the marker
        th.join()
        helper.claim_or_wait("jit:world_init")  # not begun: this process claims it
        assert helper.taken == ["jit:world_init"]
        assert not precompile.claim(helper.claims, "jit:world_init")  # the helper skips it
    finally:
        helper.stop()


def test_the_first_compile_of_a_helpers_kernel_asks_the_helper_first(
        monkeypatch: pytest.MonkeyPatch) -> None:
    asked: list[str] = []
    helper = precompile.Helper([])
    monkeypatch.setattr(helper, "claim_or_wait", lambda task: asked.append(task))
    fn = precompile.dispatcher("jit:tt_read")
    precompile._first_use(fn, "jit:tt_read", helper)
    fn.compile(precompile.signature("jit:tt_read"))  # loads or compiles, after asking
    fn.compile(precompile.signature("jit:tt_read"))  # the hook has removed itself
    assert asked == ["jit:tt_read"] and "compile" not in fn.__dict__
