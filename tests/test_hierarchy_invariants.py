"""The strict hierarchy on the Panda: the invariants of physics notes E (to 1e-10), the torque
against the paper's closed form (eqs. (23), (29), (36)), the constrained dynamics (15)-(16) against
the KKT system, rank loss at a singular configuration and under a conflict, and each level's
closed-loop error against e'' + (G + D) e' + G D e = 0 (continuous time, exact model)."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.hierarchy import solve_hierarchy
from slidingmodes.control.reaching import Linear
from slidingmodes.core.model import Context
from slidingmodes.core.types import Measurement
from slidingmodes.errors import ParameterError, RankLossWarning
from slidingmodes.manifolds.frame import FrameOrientation, FramePose, FramePosition
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.manifolds.virtual_constraint import PointOnPlane, virtual_constraint
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.references import Circle, Constant
from slidingmodes.sim.multibody_world import MultibodyWorld
from slidingmodes.sim.simulate import simulate_continuous

RTOL = 1e-10
TCP = "panda_hand_tcp"
SINGULAR_Q = np.array([0.2, 0.0, 0.3, 0.0, 0.1, 0.0, 0.0])  # q2 = q4 = q6 = 0: pose rank 5


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def _terms(panda: RigidBodyPlant, q: np.ndarray, v: np.ndarray):  # type: ignore[no-untyped-def]
    model = panda.nominal_model()
    ms = model.evaluate(q, v)
    ctx = Context(0.0, None, q, v, {}, ms)
    n = np.array([0.0, 0.5, 1.0]) / np.hypot(0.5, 1.0)
    plane = PointOnPlane(model, TCP, point=np.zeros(3), normal=n).compute(ctx)
    elbow = FramePosition(model, "panda_link5").compute(ctx)
    hand = FramePosition(model, TCP).compute(ctx)
    return ms, plane, elbow, hand, n


def _rel(a: np.ndarray, scale: float) -> float:
    return float(np.abs(a).max() / scale)


def test_null_space_invariants(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    for _ in range(5):
        q = panda.q0 + 0.5 * rng.standard_normal(7)
        ms, _, _, hand, _ = _terms(panda, q, rng.standard_normal(7))
        Minv = ms.P
        J = hand.J
        sol = solve_hierarchy(Minv, [J], [rng.standard_normal(3)], projector=True)
        Nt = sol.Nt
        assert Nt is not None
        sc = np.abs(J @ Minv).max()
        assert _rel(J @ Minv @ Nt, sc) < RTOL  # J M^-1 N^T = 0
        assert _rel(Nt @ Nt - Nt, 1.0) < RTOL  # projector
        assert _rel(Nt @ J.T, np.abs(J).max()) < RTOL  # N^T J^T = 0
        # the independent closed form N^T = I - J^T (J M^-1 J^T)^-1 J M^-1
        Lam = np.linalg.inv(J @ Minv @ J.T)
        assert _rel(Nt - (np.eye(7) - J.T @ Lam @ J @ Minv), 1.0) < RTOL
        assert _rel(Nt.T @ Minv - Minv @ Nt, np.abs(Minv).max()) < RTOL  # N M^-1 = M^-1 N^T


def test_two_levels_against_paper_closed_form(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    for _ in range(5):
        q = panda.q0 + 0.5 * rng.standard_normal(7)
        ms, plane, elbow, _, _ = _terms(panda, q, rng.standard_normal(7))
        Minv = ms.P
        Jp, Jx = plane.J, elbow.J
        tp, tx = rng.standard_normal(1), rng.standard_normal(3)
        sol = solve_hierarchy(Minv, [Jp, Jx], [tp, tx], projector=True)
        # paper: tau_phi = J_phi^T L t_phi (23); J_T = J_x N_phi; tau_T = J_T^T Lambda_T r (36)
        L = np.linalg.inv(Jp @ Minv @ Jp.T)
        tau_p = Jp.T @ L @ tp
        Nphi = np.eye(7) - Minv @ Jp.T @ L @ Jp  # N_phi = I - J~_phi J_phi
        JT = Jx @ Nphi
        LamT = np.linalg.inv(JT @ Minv @ JT.T)
        tau_T = JT.T @ LamT @ (tx - Jx @ Minv @ tau_p)
        tau = tau_p + tau_T
        assert _rel(sol.tau - tau, np.abs(tau).max()) < 1e-9
        # strictness: each level gets exactly its target
        assert_allclose(Jp @ Minv @ sol.tau, tp, rtol=RTOL, atol=RTOL * np.abs(tp).max())
        assert_allclose(Jx @ Minv @ sol.tau, tx, rtol=1e-9, atol=1e-9 * np.abs(tx).max())
        # constraint forces do not act on the projected task: J_T M^-1 J_phi^T = 0
        assert _rel(JT @ Minv @ Jp.T, np.abs(Jx @ Minv @ Jp.T).max()) < RTOL
        # N_T^T tau_0 (what is left below both levels) moves neither level
        Nt = sol.Nt
        assert Nt is not None
        tau0 = 10 * rng.standard_normal(7)
        for Ji in (Jp, Jx):
            assert _rel(Ji @ Minv @ Nt @ tau0, np.abs(Ji @ Minv @ tau0).max()) < RTOL


def test_physically_constrained_dynamics_and_task(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    """The TCP held on a plane as a *physical* constraint: q'' from eq. (16) and lambda from (15)
    against the KKT system; eq. (36) through P = N_phi M^-1; J_phi^T f does not move anything."""
    for _ in range(5):
        q = panda.q0 + 0.5 * rng.standard_normal(7)
        v = rng.standard_normal(7)
        ms, plane, elbow, _, _ = _terms(panda, q, v)
        M, Minv = ms.M, ms.P
        Jp, jdv = plane.J, plane.Jdot_v
        L = np.linalg.inv(Jp @ Minv @ Jp.T)
        P = Minv - Minv @ Jp.T @ L @ Jp @ Minv  # N_phi M^-1
        a0 = -Minv @ Jp.T @ L @ jdv  # -J~_phi J_phi' v
        tau = 20 * rng.standard_normal(7)
        qdd = P @ (tau - ms.n) + a0  # eq. (16)
        lam = -L @ (Jp @ Minv @ (tau - ms.n) + jdv)  # eq. (15), corrected
        K = np.block([[M, -Jp.T], [Jp, np.zeros((1, 1))]])
        sol = np.linalg.solve(K, np.concatenate([tau - ms.n, -jdv]))
        assert_allclose(qdd, sol[:7], rtol=RTOL, atol=RTOL * np.abs(sol[:7]).max())
        assert_allclose(lam, sol[7:], rtol=1e-9, atol=1e-9 * abs(sol[7]))
        assert_allclose(Jp @ qdd, -jdv, rtol=0, atol=1e-9 * np.abs(jdv).max())
        f = rng.standard_normal(1)
        assert _rel(P @ Jp.T @ f, np.abs(Minv @ Jp.T @ f).max()) < RTOL  # J_phi^T f is absorbed
        tx = rng.standard_normal(3)
        s2 = solve_hierarchy(P, [elbow.J], [tx])
        assert_allclose(elbow.J @ P @ s2.tau, tx, rtol=1e-9, atol=1e-9 * np.abs(tx).max())


@pytest.mark.filterwarnings("ignore::slidingmodes.errors.RankLossWarning")
def test_rank_loss_at_a_singular_configuration(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    q, v = SINGULAR_Q, np.zeros(7)
    ms = model.evaluate(q, v)
    ctx = Context(0.0, None, q, v, {}, ms)
    R0 = panda.frame_rotation(q, panda.frame_id(TCP))
    pose = FramePose(model, TCP, base_rotation=R0).compute(ctx)
    elbow_plane = PointOnPlane(model, "panda_link4", point=np.zeros(3), normal=[1, 0, 0])
    ep = elbow_plane.compute(ctx)
    assert np.linalg.svd(pose.J, compute_uv=False)[-1] < 1e-12  # truly singular
    tp = np.array([0.7])
    sol = solve_hierarchy(ms.P, [ep.J, pose.J], [tp, np.ones(6)])
    assert sol.levels[0].rank_loss == 0
    assert sol.levels[1].rank_loss >= 1
    assert np.all(np.isfinite(sol.tau))
    assert_allclose(ep.J @ ms.P @ sol.tau, tp, rtol=RTOL, atol=0)  # the level above stays exact
    # the controller reports it: a warning naming the level and count, and a channel
    levels = [
        Level("pose", [TrackingManifold(FramePose(model, TCP, base_rotation=R0),
                                        Constant(np.zeros(6)), 5.0, name="pose")], Linear(20.0)),
        Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(q),
                                           2.0, name="posture")], Linear(5.0)),
    ]
    ctrl = SlidingModeController(model, levels, period=1e-3, velocity_signal="v")
    meas = Measurement(0.0, {"q": q.copy(), "v": v.copy()})
    ctrl.reset(meas)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = ctrl.step(meas)
    msgs = [str(w.message) for w in rec if issubclass(w.category, RankLossWarning)]
    assert out.channels["rank_loss_pose"] == 1.0
    assert any(re.search(r"level 'pose' lost 1 of 6 directions", m) for m in msgs), msgs
    assert out.channels["fault"] == 0.0 and np.all(np.isfinite(out.u))
    # away from the singularity the pose level is complete again
    q2 = panda.q0
    out2 = ctrl.step(Measurement(1e-3, {"q": q2.copy(), "v": v.copy()}))
    assert out2.channels["rank_loss_pose"] == 0.0


def test_rank_loss_for_a_task_conflicting_with_a_constraint(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    """A 3-D TCP position under a plane constraint on the same TCP: one direction is lost; the
    plane is exact and the in-plane part of the task keeps its target."""
    q = panda.q0 + 0.3 * rng.standard_normal(7)
    ms, plane, _, hand, n = _terms(panda, q, rng.standard_normal(7))
    tp, tx = np.array([0.3]), rng.standard_normal(3)
    sol = solve_hierarchy(ms.P, [plane.J, hand.J], [tp, tx])
    assert [ls.rank_loss for ls in sol.levels] == [0, 1]
    assert_allclose(plane.J @ ms.P @ sol.tau, tp, rtol=RTOL, atol=0)
    acc = hand.J @ ms.P @ sol.tau
    tangent = np.linalg.svd(n[None, :])[2][1:]  # two directions orthogonal to n
    # the kept directions carry the damped inverse's relative bias (mu / s)^2 <~ 1e-6
    assert_allclose(tangent @ acc, tangent @ tx, rtol=1e-5, atol=1e-5 * np.abs(tx).max())
    assert abs(n @ acc - n @ tx) > 1e-3  # the normal part of the task is given up


def test_level_exceeding_free_directions_is_refused(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    posture = TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(panda.q0), 5.0,
                               name="posture")
    hand = TrackingManifold(FramePosition(model, TCP), Constant(np.zeros(3)), 5.0, name="hand")
    with pytest.raises(ParameterError, match=r"levels\[1\] \('posture'\)"):
        SlidingModeController(model, [Level("hand", [hand], Linear(5.0)),
                                      Level("posture", [posture], Linear(5.0)),
                                      Level("hand2", [hand], Linear(5.0))],
                              period=1e-3, velocity_signal="v")


def designed(e0: np.ndarray, ed0: np.ndarray, G: np.ndarray, D: np.ndarray,
             t: np.ndarray) -> np.ndarray:
    """Solution of e'' + (G + D) e' + G D e = 0 per component (G != D)."""
    s0 = G * e0 + ed0
    tt = t[:, None]
    return e0 * np.exp(-G * tt) + s0 * (np.exp(-D * tt) - np.exp(-G * tt)) / (G - D)


def test_each_level_follows_its_designed_error_dynamics(rng: np.random.Generator) -> None:
    plant = RigidBodyPlant.from_robot("panda", v0=0.1 * rng.standard_normal(7))
    model = plant.nominal_model()
    q0 = plant.q0
    fid = plant.frame_id(TCP)
    p0, R0 = plant.frame_position(q0, fid), plant.frame_rotation(q0, fid)
    n = np.array([0.0, np.sin(0.3), np.cos(0.3)])
    t1 = np.array([1.0, 0.0, 0.0])
    t2 = np.cross(n, t1)
    spec = {  # level: (G, D)
        "plane": (np.array([20.0]), np.array([50.0])),
        "hand": (np.array([10.0, 12.0]), np.array([30.0, 40.0])),
        "ori": (np.array([15.0, 15.0, 15.0]), np.array([25.0, 35.0, 45.0])),
    }
    hand_ref = Circle(np.array([t1 @ p0 + 0.02, t2 @ p0]), 0.03, 2.0)
    levels = [
        Level("plane", [virtual_constraint(
            PointOnPlane(model, TCP, point=p0 + 0.01 * n, normal=n), spec["plane"][0],
            name="plane")], Linear(spec["plane"][1])),
        Level("hand", [TrackingManifold(FramePosition(model, TCP, directions=[t1, t2]),
                                        hand_ref, spec["hand"][0], name="hand")],
              Linear(spec["hand"][1])),
        Level("ori", [TrackingManifold(FrameOrientation(model, TCP, base_rotation=R0),
                                       Constant([0.02, -0.01, 0.015]), spec["ori"][0],
                                       name="ori")], Linear(spec["ori"][1])),
        Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(q0),
                                           5.0, name="posture")], Linear(10.0)),
    ]
    ctrl = SlidingModeController(model, levels, estimator=ExactModel(), period=None,
                                 velocity_signal="v")
    world = MultibodyWorld(plant, None, contact_frame=TCP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)  # the posture's structural loss
        tr = simulate_continuous(world, ctrl, duration=0.4, integration_step=1e-3)
    t = tr.t
    for name, (G, D) in spec.items():
        e = tr.stack(f"e_{name}")
        sig = np.column_stack([tr[f"sigma_{name}"]] if G.size == 1 else
                              [tr[f"sigma_{name}_{i}"] for i in range(G.size)])
        ref = designed(e[0], sig[0] - G * e[0], G, D, t)
        assert np.abs(ref).max() > 1e-3
        assert _rel(e - ref, np.abs(ref).max()) < 1e-6, name
        assert np.all(tr[f"rank_loss_{name}"] == 0)
    assert np.all(tr["rank_loss_posture"] == 6)
