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


def test_the_helper_gets_every_kernel_but_the_runs_own_the_longest_first() -> None:
    # the 1-DOF loop: this process compiles the step kernel, the helper the others, the loop's
    # kernel first (what the run takes back when it waits is the end of the list: the shortest)
    tasks = ["loop_init", "loop", "step", "part:manifold"]
    helper = precompile.order(tasks, here=["step"])
    assert helper == ["loop", "part:manifold", "loop_init"]
    assert precompile.order(["step"], here=["step"]) == []


def test_each_kernel_is_claimed_by_one_process(tmp_path: Path) -> None:
    assert precompile.claim(str(tmp_path), "part:frames") is True
    assert precompile.claim(str(tmp_path), "part:frames") is False  # the other process has it
    assert precompile.claim(str(tmp_path / "gone"), "step") is False  # the run stopped waiting


def test_the_run_takes_back_what_the_helper_has_not_begun(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # a helper that has claimed its first kernel and is still compiling it: the run compiles
    # the rest itself, from the end of the list, and the helper then skips them (claimed)
    compiled: list[str] = []
    monkeypatch.setattr(precompile, "_compile", lambda task: compiled.append(task))
    helper = precompile.Helper([])
    helper.tasks = ["part:hierarchy", "part:task", "part:frames"]
    helper.claims = str(tmp_path)
    helper.proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert precompile.claim(helper.claims, "part:hierarchy")  # the helper's first
        assert helper.take_back() is True
        assert compiled == ["part:frames", "part:task"] == helper.taken
        assert not precompile.claim(helper.claims, "part:task")  # the helper would skip it
    finally:
        helper.stop()
    assert helper.claims == "" and not tmp_path.exists()  # the claim folder removed


def test_a_helper_skips_the_kernels_its_run_claimed(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    compiled: list[str] = []
    monkeypatch.setattr(precompile, "_compile", lambda task: compiled.append(task))
    monkeypatch.setenv(precompile.CLAIMS, str(tmp_path))
    monkeypatch.delenv(precompile.PARENT, raising=False)
    assert precompile.claim(str(tmp_path), "part:task")
    assert precompile.main(["part:hierarchy", "part:task", "part:frames"]) == 0
    assert compiled == ["part:hierarchy", "part:frames"]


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
    # (what it takes back from a killed helper is nothing: it compiles those on first use)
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
    early.proc.wait()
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
    # loop does not cover (a Panda) hands out the blocks its program binds, the same list as
    # the run's own FastStep would; a warm cache builds nothing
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
    assert warmup.start_compiling(panda, panda.parameters({})) is True
    assert len(started) == 2
    tasks, here = started[1]
    built = panda.build({})
    from slidingmodes.engine import parts, step

    monkeypatch.setenv(precompile.ENV, "0")  # the step below compiles here, starts no helper
    blocks = parts.blocks_bound(step.FastStep(built.controller).iw)
    worlds = precompile.WORLD_KERNELS["MultibodyWorld"]  # the multibody loop's own kernels
    assert tasks == ["step", *("part:" + b for b in blocks), *worlds] and here == ["step"]
    monkeypatch.setattr(precompile, "cached", lambda task: True)
    monkeypatch.setattr(warmup, "BuiltRun", None)  # would fail if anything were built
    assert warmup.start_compiling(pzt, pzt.parameters({})) is True
    assert len(started) == 2
