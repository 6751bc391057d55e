"""The step kernel's blocks compiled on their own (``engine/parts.py``): a program calls, and so
compiles, only the blocks it uses. The blocks' numbers are checked against the reference by
tests/test_engine_step.py and tests/test_engine_loop.py (every block is used there)."""

from __future__ import annotations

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
