"""The step kernel's blocks compiled on their own (``engine/parts.py``): a program calls, and so
compiles, only the blocks it uses. The blocks' numbers are checked against the reference by
tests/test_engine_step.py and tests/test_engine_loop.py (every block is used there)."""

from __future__ import annotations

from typing import Any

import pytest

from slidingmodes.engine import parts, program
from slidingmodes.experiment.files import load_builtin


def _used(name: str) -> list[str]:
    return parts.parts_used(program.encode(load_builtin(name).build({}).controller).iw)


def test_one_dof_joint_controller_uses_no_block() -> None:
    # pzt-force-limit: one scalar joint level, a constant model, sinusoid / constant references
    assert _used("pzt-force-limit") == []


def test_panda_plane_uses_the_multibody_blocks() -> None:
    # plane, hand and posture levels on Pinocchio: frames, Cartesian task maps, the 7 x 7
    # hierarchy, the model and the hand's timed reference; no interaction manifold
    assert _used("panda-plane") == ["frames", "task", "hierarchy", "model", "terms"]


def _controller(name: str) -> Any:
    built = load_builtin(name).build({"duration": 0.2})
    sites = getattr(built, "sites", None)
    return sites[0].controller if sites else built.controller


def test_blocks_bound_names_every_block_bind_parts_binds(monkeypatch: pytest.MonkeyPatch) -> None:
    # what a run's precompile helper is given (blocks_bound) is what the binding then loads:
    # a constrained model's blocks (fivebar-task), a compound one's frames and task blocks
    # (bilateral-xy), and the plain programs' blocks
    asked: list[str] = []
    monkeypatch.setattr(parts, "part_address", lambda name: asked.append(name) or 1)
    expected = {
        "fivebar-task": {"constrained_model", "constrained_manifold"},
        "bilateral-xy": {"constrained_model", "constrained_manifold", "compound_frames", "task"},
        "panda-plane": {"frames", "task", "hierarchy", "model", "terms"},
        "pzt-force-limit": set(),
    }
    for name, must in expected.items():
        iw = program.encode(_controller(name)).iw
        asked.clear()
        parts.bind_parts(iw)
        bound = parts.blocks_bound(iw)
        assert set(asked) == set(bound), name
        assert must | set(parts.ALWAYS) <= set(bound), name


def test_each_estimator_binds_its_own_block_only() -> None:
    # the estimators with a state are blocks of their own (engine/estimators.py), bound at
    # H_ADDR_EST by the program's estimator: a program with one never compiles the other; the
    # exact model and no estimate have none (address 0, never called)
    from slidingmodes.control.estimators import (
        DisturbanceObserver,
        EquivalentControlEstimate,
        ExactModel,
        NoEstimate,
    )
    from slidingmodes.engine import layout as K

    ctl = load_builtin("pzt-force-limit").build({}).controller
    cases = [(DisturbanceObserver(300.0), ["dob"]), (EquivalentControlEstimate(), ["equivalent"]),
             (ExactModel(), []), (NoEstimate(), [])]
    addresses = set()
    for est, block in cases:
        ctl.estimator = est
        iw = program.encode(ctl).iw
        assert parts.estimate_block(iw) == block, est
        assert set(parts.blocks_bound(iw)) - set(parts.parts_used(iw)) - set(parts.ALWAYS) \
            == set(block), est
        parts.bind_parts(iw)
        addr = int(iw[K.H_ADDR_EST])
        assert (addr == 0) == (not block), est
        addresses.add(addr)
    assert len(addresses) == 3  # two blocks, and 0
