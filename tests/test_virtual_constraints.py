"""Virtual constraints: values against independent formulas, finite-difference J and J' v, the
closed-loop constraint error against the analytic solution of physics notes E.5, and bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.reaching import Linear
from slidingmodes.core.model import Context
from slidingmodes.errors import ModelError, ParameterError
from slidingmodes.manifolds.frame import FramePosition
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.manifolds.virtual_constraint import (
    AxisAlignment,
    ConstraintFunction,
    FrameDistance,
    PointOnPlane,
    virtual_constraint,
)
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.references import Circle, Constant
from slidingmodes.sim.multibody_world import MultibodyWorld
from slidingmodes.sim.simulate import simulate_continuous

RTOL_FD = 1e-6
H = 1e-6
TCP = "panda_hand_tcp"


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def ctx_at(model, q, v) -> Context:  # type: ignore[no-untyped-def]
    return Context(0.0, None, q, v, {}, model.evaluate(q, v))


def _unit(rng: np.random.Generator) -> np.ndarray:
    u = rng.standard_normal(3)
    return u / np.linalg.norm(u)


def _check_fd(task, model, q, v, rng) -> None:  # type: ignore[no-untyped-def]
    te = task.compute(ctx_at(model, q, v))
    dq = rng.standard_normal(7)
    xp = task.compute(ctx_at(model, q + H * dq, v)).x
    xm = task.compute(ctx_at(model, q - H * dq, v)).x
    sj = np.abs(te.J).max()
    assert_allclose((xp - xm) / (2 * H), te.J @ dq, rtol=RTOL_FD, atol=RTOL_FD * sj)
    fd = (task.compute(ctx_at(model, q + H * v, v)).J
          - task.compute(ctx_at(model, q - H * v, v)).J) @ v / (2 * H)
    assert_allclose(te.Jdot_v, fd, rtol=RTOL_FD, atol=RTOL_FD * max(np.abs(fd).max(), 1e-3))


def test_builtin_constraints_values_and_derivatives(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    model = panda.nominal_model()
    ft, f5 = panda.frame_id(TCP), panda.frame_id("panda_link3")
    for _ in range(4):
        q = panda.q0 + 0.4 * rng.standard_normal(7)
        v = rng.standard_normal(7)
        n, a, u = _unit(rng), _unit(rng), _unit(rng)
        p0 = rng.standard_normal(3)
        plane = PointOnPlane(model, TCP, point=p0, normal=3 * n)
        dist = FrameDistance(model, TCP, "panda_link3", distance=0.3)
        axis = AxisAlignment(model, TCP, axis=a, direction=u)
        ctx = ctx_at(model, q, v)
        pt, p5 = panda.frame_position(q, ft), panda.frame_position(q, f5)
        assert_allclose(plane.compute(ctx).x, [n @ (pt - p0)], rtol=1e-12, atol=1e-14)
        assert_allclose(dist.compute(ctx).x, [np.linalg.norm(pt - p5) - 0.3], rtol=1e-12,
                        atol=1e-14)
        c = panda.frame_rotation(q, ft) @ a
        phi = axis.compute(ctx).x
        # |phi| = sin(angle between R a and u); phi is orthogonal to u in world coordinates
        assert_allclose(np.linalg.norm(phi), np.sqrt(max(0.0, 1 - (u @ c) ** 2)), rtol=1e-10,
                        atol=1e-12)
        assert_allclose(axis.B @ u, 0.0, rtol=0, atol=1e-14)
        for task in (plane, dist, axis):
            _check_fd(task, model, q, v, rng)


def test_axis_alignment_zero_when_aligned(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    q = panda.q0
    R = panda.frame_rotation(q, panda.frame_id(TCP))
    axis = AxisAlignment(model, TCP, axis=[0, 0, 1], direction=R[:, 2])
    assert_allclose(axis.compute(ctx_at(model, q, np.zeros(7))).x, 0.0, rtol=0, atol=1e-14)


def test_user_constraint_fd_jdotv_against_pinocchio(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    """A user function phi = z of the TCP - c: its finite-difference J' v must match Pinocchio's
    classical acceleration (an independent computation)."""
    m = panda.pin_model
    d = m.createData()
    fid = panda.frame_id(TCP)

    def phi(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(m, d, q)
        return np.array([d.oMf[fid].translation[2] - 0.4])

    def jac(q: np.ndarray) -> np.ndarray:
        return pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)[2:3].copy()

    user = ConstraintFunction(phi, jac, nv=7, q_check=panda.q0)
    model = panda.nominal_model()
    ref = PointOnPlane(model, TCP, point=[0, 0, 0.4], normal=[0, 0, 1])
    for _ in range(4):
        q = panda.q0 + 0.4 * rng.standard_normal(7)
        v = rng.standard_normal(7)
        a = user.compute(ctx_at(model, q, v))
        b = ref.compute(ctx_at(model, q, v))
        assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
        assert_allclose(a.J, b.J, rtol=1e-12, atol=1e-14)
        assert_allclose(a.Jdot_v, b.Jdot_v, rtol=1e-8, atol=1e-9)
    # an exact jdot_v is used as given, and a zero velocity gives zero
    exact = ConstraintFunction(phi, jac, nv=7, q_check=panda.q0,
                               jdot_v=lambda q, v: np.array([1.5]))
    assert exact.compute(ctx_at(model, panda.q0, np.ones(7))).Jdot_v[0] == 1.5
    assert user.compute(ctx_at(model, panda.q0, np.zeros(7))).Jdot_v[0] == 0.0


def test_user_constraint_shape_errors(panda: RigidBodyPlant) -> None:
    q0 = panda.q0
    with pytest.raises(ParameterError, match="jacobian"):
        ConstraintFunction(lambda q: q[:2], lambda q: np.ones((2, 6)), nv=7, q_check=q0)
    with pytest.raises(ParameterError, match="phi"):
        ConstraintFunction(lambda q: np.ones((2, 2)), lambda q: np.ones((2, 7)), nv=7,
                           q_check=q0)
    with pytest.raises(ParameterError, match="jdot_v"):
        ConstraintFunction(lambda q: q[:2], lambda q: np.ones((2, 7)), nv=7, q_check=q0,
                           jdot_v=lambda q, v: np.ones(3))
    with pytest.raises(ParameterError, match="integrate"):
        ConstraintFunction(lambda q: q[:2], lambda q: np.ones((2, 6)), nv=6, q_check=q0)


def test_builtin_constraint_bad_input(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    with pytest.raises(ParameterError, match="normal"):
        PointOnPlane(model, TCP, point=[0, 0, 0], normal=[0, 0, 0])
    with pytest.raises(ParameterError, match="frame_b"):
        FrameDistance(model, TCP, TCP, distance=0.1)
    with pytest.raises(ParameterError, match="distance"):
        FrameDistance(model, TCP, "panda_link5", distance=0.0)
    # panda_link8 and panda_hand share their origin: the distance has no gradient there
    same = FrameDistance(model, "panda_link8", "panda_hand", distance=0.1)
    with pytest.raises(ModelError, match="coincide"):
        same.compute(ctx_at(model, panda.q0, np.zeros(7)))


def analytic_phi(phi0: np.ndarray, sigma0: np.ndarray, G: np.ndarray, D: np.ndarray,
                 t: np.ndarray) -> np.ndarray:
    """phi(t) = phi0 e^(-G t) + sigma0 (e^(-D t) - e^(-G t)) / (G - D) (physics notes E.5)."""
    tt = t[:, None]
    return phi0 * np.exp(-G * tt) + sigma0 * (np.exp(-D * tt) - np.exp(-G * tt)) / (G - D)


def _constraint_run(plant: RigidBodyPlant, with_task: bool):  # type: ignore[no-untyped-def]
    model = plant.nominal_model()
    q0 = plant.q0
    fid = plant.frame_id(TCP)
    p0 = plant.frame_position(q0, fid)
    R0 = plant.frame_rotation(q0, fid)
    n = np.array([0.0, 0.3, 1.0]) / np.hypot(0.3, 1.0)
    plane = PointOnPlane(model, TCP, point=p0 + 0.01 * n, normal=n)  # starts 1 cm off
    u = pin.exp3(np.array([0.1, -0.05, 0.0])) @ R0[:, 2]  # tool axis 0.11 rad off u
    axis = AxisAlignment(model, TCP, axis=[0, 0, 1], direction=u)
    G = np.array([20.0, 25.0, 30.0])
    D = np.array([50.0, 60.0, 45.0])
    levels = [Level("phi", [virtual_constraint(plane, G[:1], name="plane"),
                            virtual_constraint(axis, G[1:], name="axis")], Linear(D))]
    if with_task:
        elbow = FramePosition(model, "panda_link4")
        pe = plant.frame_position(q0, plant.frame_id("panda_link4"))
        levels.append(Level("elbow", [TrackingManifold(
            elbow, Circle(pe, 0.05, 8.0, u=[1, 0, 0], w=[0, 1, 0]), 10.0, name="elbow")],
            Linear(20.0)))
    levels.append(Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"),
                                                     Constant(q0), 5.0, name="posture")],
                        Linear(10.0)))
    ctrl = SlidingModeController(model, levels, estimator=ExactModel(), period=None,
                                 velocity_signal="v")
    world = MultibodyWorld(plant, None, contact_frame=TCP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = simulate_continuous(world, ctrl, duration=0.3, integration_step=5e-4)
    phi = np.column_stack([tr["e_plane_0"], tr["e_axis_0"], tr["e_axis_1"]])
    sig = tr.stack("sigma_phi")
    return tr, phi, sig, G, D


def test_virtual_constraint_error_matches_analytic_solution(rng: np.random.Generator) -> None:
    plant = RigidBodyPlant.from_robot("panda", v0=0.2 * rng.standard_normal(7))
    tr, phi, sig, G, D = _constraint_run(plant, with_task=False)
    ref = analytic_phi(phi[0], sig[0], G, D, tr.t)
    assert np.abs(phi[0]).min() > 1e-3  # a real transient on every component
    assert_allclose(phi, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
    # the lower levels' torques N_phi^T tau_0 move the task but not the constraint
    tr2, phi2, _, _, _ = _constraint_run(plant, with_task=True)
    assert np.abs(phi2 - phi).max() < 1e-8 * np.abs(ref).max()
    moved = np.abs(tr2.stack("q") - tr.stack("q")).max()
    assert moved > 1e-3
