"""What the compiled rigid-body step reads from Pinocchio, and which blocks a program with limits
binds (engine/step.py, engine/parts.py).

The step calls ``crba`` (world convention) and ``rnea(q, v, 0)`` instead of ``computeAllTerms``;
the module docstring of engine/step.py says they give computeAllTerms' M, b + g, joint Jacobians,
placements and velocities bit for bit. That is checked here against computeAllTerms on a second
Data, at random states of the Panda (the controllers of panda-plane and panda-limits). The frames'
J' v (from ``a_gf + R^T g``) is checked against Pinocchio's getFrameClassicalAcceleration for
several robots by tests/test_engine_step.py (``check_binding``).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.core.types import Measurement
from slidingmodes.engine import CompiledController, parts, program
from slidingmodes.engine import layout as K
from slidingmodes.experiment.files import load_builtin

pin = pytest.importorskip("pinocchio")


@pytest.mark.parametrize("name", ["panda-plane", "panda-limits"])
def test_the_step_reads_what_computeAllTerms_gives_bit_for_bit(name: str) -> None:
    built = load_builtin(name).build({})
    ctl = built.controller
    ctl.engine = "compiled"
    c = CompiledController(ctl)
    q0 = built.plant.q0.copy()
    m0 = Measurement(0.0, {"q": q0, "v": np.zeros(q0.size)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c.reset(m0, built.tau_init)
    fast = c.fast
    assert fast is not None
    m, d = fast._pm, fast._pd
    ref = m.createData()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = np.asarray(pin.randomConfiguration(m), dtype=float)
        v = 3.0 * rng.standard_normal(m.nv)
        fast._dynamics(q, v)
        pin.computeAllTerms(m, ref, q, v)
        assert np.array_equal(np.triu(d.M), np.triu(ref.M))
        assert np.array_equal(d.tau, ref.nle)  # the kernel's b + g (rnea(q, v, 0))
        assert np.array_equal(d.J, ref.J)
        for j in range(1, m.njoints):
            assert np.array_equal(d.oMi[j].homogeneous, ref.oMi[j].homogeneous)
            assert np.array_equal(d.v[j].vector, ref.v[j].vector)
            # the bias acceleration without gravity, as the frames derive it: ~1e-15 m/s^2
            R = d.oMi[j].rotation
            a = np.concatenate([d.a_gf[j].linear + R.T @ m.gravity.linear, d.a_gf[j].angular])
            assert np.allclose(a, ref.a[j].vector, rtol=0.0, atol=1e-12)


def test_a_program_with_limits_binds_the_hierarchy_and_task_blocks() -> None:
    # engine.limited calls the hierarchy and the task maps by address (hierarchy.hierarchy,
    # kinematics.eval_task), so its program must bind both blocks, even where its own levels
    # would not need them
    iw = program.encode(load_builtin("panda-limits").build({}).controller).iw
    used = parts.parts_used(iw)
    assert {"limited", "hierarchy", "task"} <= set(used)
    parts.bind_parts(iw)
    assert iw[K.H_ADDR_HIER] != 0 and iw[K.H_ADDR_TASK] != 0 and iw[K.H_ADDR_LIMITS] != 0
