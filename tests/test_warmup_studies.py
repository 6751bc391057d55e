"""The studies' first run starts its kernels' helper before the study begins
(experiment/warmup.py ``first_point``): the point a study names is the simulation it runs first,
and ``start_compiling`` hands out that simulation's kernels (with an empty cache)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from slidingmodes.cli.common import resolve
from slidingmodes.engine import precompile, program
from slidingmodes.experiment import warmup

STUDIES = ("boundary-layer", "bilateral-delay")


class _First(Exception):
    """Raised by a stand-in for the study's first simulation, once it has its arguments."""


def _handed_out(monkeypatch: pytest.MonkeyPatch, name: str) -> list[list[str]]:
    """The kernel lists ``start_compiling`` gives the helper for study ``name`` with nothing
    cached (no helper is started)."""
    handed: list[list[str]] = []
    monkeypatch.setattr(precompile, "cached", lambda task: False)
    monkeypatch.setattr(precompile, "start_early",
                        lambda tasks, here=(): handed.append(list(tasks)))
    sc = resolve(name)
    assert warmup.start_compiling(sc, sc.parameters({}))
    return handed


def test_boundary_layer_names_its_first_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = resolve("boundary-layer")
    p = sc.parameters({"laws": ["fixed_D", "relay"], "T_values": [5e-4, 1e-4]})
    seen: list[dict[str, Any]] = []

    def first(*args: Any, **kw: Any) -> None:
        seen.append(kw)
        raise _First

    # the study's module as loaded from its home (experiment/homes.load_module)
    monkeypatch.setitem(type(sc.base).execute.__globals__, "simulate", first)  # type: ignore[attr-defined]
    with pytest.raises(_First):
        sc.run(p.model_dump())
    named = sc.base.first_point(p)  # type: ignore[attr-defined]
    run = seen[0]
    assert set(named) == set(run) == {"world", "controller", "sensors", "timing", "record"}
    assert named["timing"] == run["timing"] and named["timing"].control_period == 1e-4
    assert named["record"] == run["record"] == "integration"
    assert [s.signal for s in named["sensors"]] == [s.signal for s in run["sensors"]]
    a, b = program.encode(named["controller"]), program.encode(run["controller"])
    assert np.array_equal(a.iw, b.iw) and np.array_equal(a.fw, b.fw)  # fixed_D's program
    assert type(named["world"]) is type(run["world"])


def test_bilateral_delay_names_its_first_experiment(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = resolve("bilateral-delay")
    p = sc.parameters({"delays": [0.01, 0.0, 0.005]})
    seen: list[Any] = []

    def first(exp: Any, base_dir: Any, **kw: Any) -> None:
        seen.append((exp, base_dir))
        raise _First

    monkeypatch.setitem(type(sc.base).execute.__globals__, "run_experiment", first)  # type: ignore[attr-defined]
    with pytest.raises(_First):
        sc.run(p.model_dump())
    exp, base_dir = sc.base.first_point(p)  # type: ignore[attr-defined]
    assert seen[0] == (exp, base_dir)
    assert exp.simulation.link.delay == 0.0  # the smallest delay runs first


@pytest.mark.parametrize("name", STUDIES)
def test_a_study_hands_out_its_first_runs_kernels(monkeypatch: pytest.MonkeyPatch,
                                                  name: str) -> None:
    handed = _handed_out(monkeypatch, name)
    assert len(handed) == 1
    tasks = handed[0]
    assert "step" in tasks  # the run compiles it itself (here=["step"])
    assert "part:manifold" in tasks  # every program's block
    if name == "boundary-layer":  # the compiled 1-DOF loop's kernels
        assert {"loop", "loop_init"} <= set(tasks)
    else:  # the compound world's loop
        assert set(precompile.WORLD_KERNELS["CoupledAxesWorld"]) <= set(tasks)
