"""The first run's kernels compiled on both cores (engine/precompile.py): the helper process
fills numba's cache with exactly the kernels a run then loads, and a failing, slow or
interrupted helper never changes a run (this process compiles what is missing itself)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from slidingmodes.engine import loop, loop_kernels, precompile


def _in_fresh_process(code: str, cache: Path) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), SLIDINGMODES_PRECOMPILE="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=600, check=True)
    return out.stdout.strip()


def test_the_helper_fills_the_cache_the_run_then_loads(tmp_path: Path) -> None:
    probe = "from slidingmodes.engine import precompile; print(precompile.cached('part:frames'))"
    assert _in_fresh_process(probe, tmp_path) == "False"  # an empty cache
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    rc = subprocess.run([sys.executable, "-m", "slidingmodes.engine.precompile", "part:frames"],
                        env=env, timeout=600).returncode
    assert rc == 0
    assert _in_fresh_process(probe, tmp_path) == "True"
    # a process that needs the block now loads it: numba reports a cache hit, not a compile
    hits = ("from numba import cfunc; from slidingmodes.engine import parts; "
            "f = cfunc(parts.PART_C_SIGNATURE, cache=True, error_model='numpy')"
            "(parts.PARTS['frames'][0]); print(f.cache_hits)")
    assert _in_fresh_process(hits, tmp_path) == "1"


def test_a_failing_task_is_reported_not_raised() -> None:
    assert precompile.main(["no-such-kernel"]) == 1
    helper = precompile.Helper(["no-such-kernel"])
    assert helper.wait() is False  # the run then compiles what it needs itself


def test_a_helper_past_its_time_is_stopped() -> None:
    helper = precompile.Helper(["step"])
    assert helper.proc is not None
    assert helper.wait(timeout=0.01) is False
    assert helper.proc.poll() is not None  # killed, not left running


def test_the_split_gives_the_longest_kernels_to_the_less_loaded_process() -> None:
    # the 1-DOF loop: this process compiles the step kernel, the helper the loop's kernel
    tasks = ["loop", "loop_init", "step", "part:manifold"]
    helper = precompile.split(tasks, here=["step"])
    assert helper[0] == "loop" and "step" not in helper
    here = sum(precompile.COST[t] for t in tasks if t not in helper)
    there = sum(precompile.COST[t] for t in helper)
    # balanced: moving any one kernel the other way would not make the longer side shorter
    assert abs(here - there) <= min(precompile.COST[t] for t in tasks)
    assert precompile.split(["step"], here=["step"]) == []


def test_no_helper_when_turned_off_busy_or_already_seen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(precompile.ENV, "0")
    assert precompile.start(["loop", "step"]).proc is None
    monkeypatch.delenv(precompile.ENV)
    monkeypatch.setattr(precompile.os, "getloadavg", lambda: (99.0, 99.0, 99.0))
    monkeypatch.setattr(precompile, "cached", lambda task: False)
    assert precompile.start(["part:frames"]).tasks == []  # no core to spare
    monkeypatch.setattr(precompile, "_seen", {"loop", "step"})
    assert precompile.start(["loop", "step"]).tasks == []


def test_a_run_compiles_the_loop_for_the_helper_signature_only() -> None:
    from slidingmodes.experiment.files import load_builtin

    built = load_builtin("pzt-force-limit").build({"duration": 0.01})
    for record in ("control", "integration"):
        compiled = loop.compile_loop(built.world, built.controller, built.sensors, built.timing,
                                     record=record)
        assert compiled is not None and compiled.run() is not None
    run_sig, init_sig = loop_kernels.loop_signatures()
    assert [tuple(s) for s in loop_kernels.loop_run.signatures] == [tuple(run_sig)]
    assert [tuple(s) for s in loop_kernels.loop_init.signatures] == [tuple(init_sig)]


def test_a_run_waits_for_the_helper_started_before_it(monkeypatch: pytest.MonkeyPatch) -> None:
    # start_early (the command line, before the design check) hands out the kernels; the run's
    # own start then starts no second helper, leaves those kernels to the first and waits for it
    monkeypatch.setenv(precompile.ENV, "1")
    monkeypatch.setattr(precompile, "_seen", set())
    monkeypatch.setattr(precompile, "_running", [])
    monkeypatch.setattr(precompile, "cached", lambda task: False)
    monkeypatch.setattr(precompile, "_compile", lambda task: compiled.append(task))
    compiled: list[str] = []
    tasks = ["loop", "loop_init", "step", "part:manifold"]
    precompile.start_early(tasks, here=["step"])
    (early,) = precompile._running
    assert early.proc is not None and "loop" in early.tasks
    early.proc.kill()  # its kernels do not matter here (a killed helper: the run compiles them)
    run = precompile.start(tasks, here=["step"])
    assert run.proc is None and run.earlier == [early] and run.all_tasks() == early.tasks
    run.compile_others(tasks)
    assert compiled == [t for t in tasks if t not in early.tasks]
    assert run.wait() is False  # the killed helper did not succeed: reported, not raised
    assert precompile._running == [] and early.proc.poll() is not None


def test_the_command_line_starts_the_loop_kernels_before_the_design_check(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # experiment/warmup.start_compiling (slidingmodes run, before check_design): the 1-DOF
    # loop's kernels are handed out, with the step kernel left to the run; a world the compiled
    # loop does not cover (a Panda) starts nothing; a warm cache builds nothing
    from slidingmodes.experiment import warmup
    from slidingmodes.experiment.files import load_builtin

    started: list[tuple[list[str], list[str]]] = []
    monkeypatch.setattr(precompile, "start_early",
                        lambda tasks, here=(): started.append((list(tasks), list(here))))
    monkeypatch.setattr(precompile, "cached", lambda task: False)
    pzt = load_builtin("pzt-force-limit")
    assert warmup.start_compiling(pzt, pzt.parameters({"duration": 0.01})) is True
    assert len(started) == 1
    tasks, here = started[0]
    assert {"loop", "loop_init", "step", "part:manifold"} <= set(tasks) and here == ["step"]
    panda = load_builtin("panda-plane")
    assert warmup.start_compiling(panda, panda.parameters({})) is False
    assert len(started) == 1
    monkeypatch.setattr(precompile, "cached", lambda task: True)
    monkeypatch.setattr(warmup, "BuiltRun", None)  # would fail if anything were built
    assert warmup.start_compiling(pzt, pzt.parameters({})) is True
    assert len(started) == 1
