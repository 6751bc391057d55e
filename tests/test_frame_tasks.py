"""Frame task maps: finite-difference checks of x, J and J' v; the SO(3) log chart against
independent formulas; bad input."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.core.model import Context
from slidingmodes.errors import ModelError, ParameterError, UnknownNameError
from slidingmodes.manifolds.frame import (
    FrameOrientation,
    FramePose,
    FramePosition,
    left_jacobian_inverse,
    left_jacobian_inverse_rate,
)
from slidingmodes.plants.rigid_body import RigidBodyPlant

#: central differences with h = 1e-6: truncation ~ h^2 |x'''|, rounding ~ 1e-16 / h
RTOL_FD = 1e-6
H = 1e-6


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def ctx_at(model, q, v) -> Context:  # type: ignore[no-untyped-def]
    return Context(0.0, None, q, v, {}, model.evaluate(q, v))


def _random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    w = rng.standard_normal(3)
    return pin.exp3(angle * w / np.linalg.norm(w))


def _check_task(task, model, q, v, rng) -> None:  # type: ignore[no-untyped-def]
    te = task.compute(ctx_at(model, q, v))
    assert te.x.shape == (task.dim,) and te.J.shape == (task.dim, 7)
    scale_J = np.abs(te.J).max()
    for _ in range(2):
        dq = rng.standard_normal(7)
        xp = task.compute(ctx_at(model, q + H * dq, v)).x
        xm = task.compute(ctx_at(model, q - H * dq, v)).x
        assert_allclose((xp - xm) / (2 * H), te.J @ dq, rtol=RTOL_FD, atol=RTOL_FD * scale_J)
    # J' v = d/dt (J(q + t v) v) at t = 0 (q'' = 0)
    Jp = task.compute(ctx_at(model, q + H * v, v)).J
    Jm = task.compute(ctx_at(model, q - H * v, v)).J
    fd = (Jp - Jm) @ v / (2 * H)
    assert_allclose(te.Jdot_v, fd, rtol=RTOL_FD, atol=RTOL_FD * max(np.abs(fd).max(), 1e-3))


def test_frame_maps_finite_differences(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    model = panda.nominal_model()
    fr = "panda_hand_tcp"
    for _ in range(4):
        q = panda.q0 + 0.4 * rng.standard_normal(7)
        v = rng.standard_normal(7)
        R_here = panda.frame_rotation(q, panda.frame_id(fr))
        R0 = _random_rotation(rng, 1.2) @ R_here  # 1.2 rad from the chart origin
        dirs = np.linalg.qr(rng.standard_normal((3, 3)))[0][:2]
        for task in (
            FramePosition(model, fr),
            FramePosition(model, fr, directions=dirs),
            FrameOrientation(model, fr, base_rotation=R0),
            FramePose(model, "panda_link6", base_rotation=R0),
        ):
            _check_task(task, model, q, v, rng)


def test_orientation_chart_against_independent_formulas(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    model = panda.nominal_model()
    fid = panda.frame_id("panda_hand")
    for angle in (1e-5, 0.2, 0.31, 1.5, 2.9):
        q = panda.q0 + 0.3 * rng.standard_normal(7)
        R = panda.frame_rotation(q, fid)
        R0 = _random_rotation(rng, angle).T @ R
        x = FrameOrientation(model, "panda_hand", base_rotation=R0).compute(
            ctx_at(model, q, np.zeros(7))).x
        # the angle between R and R0 from the trace; R = exp3(x) R0
        cos = (np.trace(R @ R0.T) - 1.0) / 2.0
        assert_allclose(np.linalg.norm(x), math.acos(np.clip(cos, -1, 1)), rtol=1e-7, atol=1e-8)
        assert_allclose(pin.exp3(x) @ R0, R, rtol=0, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-6, 0.05, 0.2999, 0.3001, 1.0, 2.0, 3.0])
def test_left_jacobian_inverse_against_pinocchio(angle: float, rng: np.random.Generator) -> None:
    w = rng.standard_normal(3)
    x = angle * w / np.linalg.norm(w)
    # Pinocchio's Jlog3 is the right Jacobian inverse; Jl^-1(x) = Jr^-1(x)^T
    assert_allclose(left_jacobian_inverse(x), pin.Jlog3(pin.exp3(x)).T, rtol=0, atol=1e-12)
    xd = rng.standard_normal(3)
    h = 1e-6
    fd = (left_jacobian_inverse(x + h * xd) - left_jacobian_inverse(x - h * xd)) / (2 * h)
    assert_allclose(left_jacobian_inverse_rate(x, xd), fd, rtol=0, atol=1e-8)


def test_orientation_rate_is_exact(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    """x' = J v holds exactly (not only near x = 0): compare with the log of the rotation."""
    model = panda.nominal_model()
    fid = panda.frame_id("panda_hand_tcp")
    q = panda.q0 + 0.3 * rng.standard_normal(7)
    v = rng.standard_normal(7)
    R0 = _random_rotation(rng, 2.5) @ panda.frame_rotation(q, fid)
    task = FrameOrientation(model, "panda_hand_tcp", base_rotation=R0)
    te = task.compute(ctx_at(model, q, v))

    def logx(qq: np.ndarray) -> np.ndarray:
        return pin.log3(panda.frame_rotation(qq, fid) @ R0.T)

    fd = (logx(q + H * v) - logx(q - H * v)) / (2 * H)
    assert_allclose(te.J @ v, fd, rtol=RTOL_FD, atol=1e-8)


def test_bad_frame_inputs(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    with pytest.raises(UnknownNameError, match="panda_hand"):
        FramePosition(model, "panda_hnd")
    with pytest.raises(ParameterError, match="directions"):
        FramePosition(model, "panda_hand", directions=[[1, 0, 0], [2, 0, 0]])
    with pytest.raises(ParameterError, match="directions"):
        FramePosition(model, "panda_hand", directions=np.ones((4, 3)))
    with pytest.raises(ParameterError, match="base_rotation"):
        FrameOrientation(model, "panda_hand", base_rotation=2 * np.eye(3))
    with pytest.raises(ParameterError, match="base_rotation"):
        FrameOrientation(model, "panda_hand", base_rotation=np.diag([1.0, 1.0, -1.0]))


def test_orientation_chart_singularity_is_refused(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    fid = panda.frame_id("panda_hand")
    q = panda.q0
    R = panda.frame_rotation(q, fid)
    R0 = pin.exp3(np.array([0.0, 0.0, math.pi - 1e-4])).T @ R  # pi - 1e-4 rad away
    task = FrameOrientation(model, "panda_hand", base_rotation=R0)
    with pytest.raises(ModelError, match="singular at pi"):
        task.compute(ctx_at(model, q, np.zeros(7)))
