"""Interaction at task level: the table contact of the multibody world against Pinocchio's own
external-force dynamics, the interaction manifolds' algebra and switching rule, and the closed-loop
force tracking and compliance against their analytic solutions (continuous time)."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.reaching import Linear
from slidingmodes.core.model import Context, ControlModel, ModelState
from slidingmodes.environment.frame_contact import Table
from slidingmodes.errors import ParameterError, RankLossWarning
from slidingmodes.manifolds.frame import FrameOrientation, FramePosition
from slidingmodes.manifolds.interaction import (
    CompliantForceTracking,
    CompliantMotion,
    ContactSwitch,
    ForceTracking,
    InteractionManifold,
)
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.models import ConstantInertiaModel
from slidingmodes.plants.rigid_body import RigidBodyModel, RigidBodyPlant
from slidingmodes.references import Constant, Ramp
from slidingmodes.sim.multibody_world import MultibodyWorld, Push, table_force
from slidingmodes.sim.simulate import simulate_continuous

TCP = "panda_hand_tcp"


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


# ---------------------------------------------------------------------------------------------
# the analytic contact
def test_table_force_law() -> None:
    tab = Table([0, 0, 1.0], (0, 0, 2.0), stiffness=1e4, damping=50.0, tangential_damping=20.0)
    assert_allclose(table_force(tab, np.array([0.1, 0, 1.001]), np.zeros(3)), 0.0, atol=0)
    F = table_force(tab, np.array([0.3, 0.2, 0.998]), np.array([0.1, -0.2, -0.01]))
    # delta = 2 mm, delta' = +0.01 m/s: f_n = 1e4 * 2e-3 + 50 * 0.01 = 20.5 N; friction -20 v_t
    assert_allclose(F, [-2.0, 4.0, 20.5], rtol=1e-12, atol=1e-12)
    # leaving fast: the damper would pull, the contact never does
    assert_allclose(table_force(tab, np.array([0, 0, 0.999]), np.array([1.0, 0, 1.0])), 0.0,
                    atol=0)


def test_world_contact_dynamics_against_pinocchio_fext(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    fid = panda.frame_id(TCP)
    m = panda.pin_model
    d = m.createData()
    p0 = panda.frame_position(panda.q0, fid)
    tab = Table(p0 + np.array([0, 0, 0.01]), (0, 0.2, 1.0), stiffness=2e4, damping=30.0,
                tangential_damping=15.0)
    push = Push("panda_link6", (3.0, -2.0, 5.0), 0.0, 1.0, profile="constant")
    world = MultibodyWorld(panda, tab, contact_frame=TCP, push=push)
    for _ in range(3):
        q = panda.q0 + 0.003 * rng.standard_normal(7)
        v = 0.05 * rng.standard_normal(7)
        u = 5 * rng.standard_normal(7)
        y = np.concatenate([q, v])
        acc = world.derivative(0.5, y, u)[7:]
        sig = world.sample(0.5, y)
        p = panda.frame_position(q, fid)
        pd = panda.frame_state(q, v, fid)[1]
        Fc = table_force(tab, p, pd)
        assert Fc @ tab.normal > 0  # in contact
        # the same forces as spatial forces on the parent joints, through Pinocchio's ABA
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        fext = pin.StdVec_Force()
        for _ in range(m.njoints):
            fext.append(pin.Force.Zero())
        for frame, F in ((fid, Fc), (panda.frame_id("panda_link6"), np.array(push.force))):
            jid = m.frames[frame].parentJoint
            pw = d.oMf[frame].translation
            fw = pin.Force(F, np.cross(pw, F))  # about the world origin, world axes
            fext[jid] = fext[jid] + d.oMi[jid].actInv(fw)
        ref = pin.aba(m, d, q, v, u, fext)
        assert_allclose(acc, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        assert_allclose(sig["F_e"], -Fc, rtol=0, atol=0)
        assert_allclose(sig["F_n"], [-(tab.normal @ sig["F_e"])], rtol=0, atol=0)
        assert sig["F_n"][0] > 0
        assert_allclose(sig["p_ee"], p, rtol=0, atol=1e-15)


def test_world_signals_and_push_profile(panda: RigidBodyPlant) -> None:
    push = Push(TCP, (0.0, 0.0, 10.0), 1.0, 0.5)
    assert_allclose(push.value(0.99), 0.0, atol=0)
    assert_allclose(push.value(1.25), [0, 0, 10.0], rtol=1e-15)
    assert_allclose(push.value(1.125), [0, 0, 10 * np.sin(np.pi / 4)], rtol=1e-15)
    assert_allclose(push.value(1.5), 0.0, atol=0)
    world = MultibodyWorld(panda, None, contact_frame=TCP, push=push)
    y = world.initial_state()
    Y = np.vstack([y, y])
    s = world.signals(np.array([0.0, 1.25]), Y)
    assert set(s) >= {"q", "v", "F_e", "p_ee", "F_n"}
    assert_allclose(s["F_push"][1], [0, 0, 10.0], rtol=1e-15)
    assert_allclose(s["F_e"], 0.0, atol=0)
    one = world.sample(1.25, y)
    for k in ("q", "v", "F_e", "p_ee", "F_push"):
        assert_allclose(one[k], s[k][1], rtol=0, atol=0)
    with pytest.raises(ParameterError, match=r"push\.duration"):
        Push(TCP, (0, 0, 1.0), 0.0, 0.0)
    with pytest.raises(ParameterError, match=r"push\.profile"):
        Push(TCP, (0, 0, 1.0), 0.0, 1.0, profile="square")


# ---------------------------------------------------------------------------------------------
# the manifolds' algebra and switching rule (a 3-DOF joint-space stand-in for the task)
def _ctx(t: float, x: np.ndarray, v: np.ndarray, F: np.ndarray) -> Context:
    ms = ConstantInertiaModel(np.eye(3)).evaluate(x, v)
    return Context(t, None, x, v, {"F_e": F}, ms)


def _manifold(fref, lost_time: float = 0.1) -> InteractionManifold:  # type: ignore[no-untyped-def]
    ref = Ramp([0.0, 0.0, 0.0], [0.1, 0.2, 0.3], 0.0, 1.0)
    return CompliantForceTracking(
        JointTask([0, 1, 2], 3), ref, [10.0, 20.0, 30.0],
        compliance=[0.01, 0.0, 0.0], force_axes=[2], force_reference=fref, admittance=0.005,
        switch=ContactSwitch(f_on=1.0, f_off=0.1, lost_time=lost_time), name="c",
    )


def test_sigma_and_drift_in_both_modes() -> None:
    man = _manifold(Constant([8.0]))
    st = man.new_state()
    x = np.array([0.01, -0.02, 0.03])
    v = np.array([0.1, 0.2, -0.3])
    F = np.array([2.0, 0.5, 0.4])  # below f_on on the force axis: free
    ev = man.evaluate(_ctx(0.5, x, v, F), st)
    r, rd, rdd = man.reference.evaluate(0.5)
    e, ed = x - r, v - rd
    G = np.array([10.0, 20.0, 30.0])
    assert ev.channels["contact_c"] == 0.0
    assert_allclose(ev.sigma, G * e + ed + np.array([0.01 * 2.0, 0, 0]), rtol=1e-14, atol=1e-15)
    assert_allclose(ev.drift, G * ed - rdd, rtol=1e-14, atol=1e-15)
    assert_allclose(ev.J, np.eye(3), atol=0)
    F2 = np.array([2.0, 0.5, 3.0])  # contact detected
    ev2 = man.evaluate(_ctx(0.501, x, v, F2), st)
    assert ev2.channels["contact_c"] == 1.0
    r2, rd2, _ = man.reference.evaluate(0.501)
    s_expected = G * (x - r2) + (v - rd2) + np.array([0.01 * 2.0, 0, 0])
    s_expected[2] = v[2] + 0.005 * (3.0 - 8.0)  # x' + eta_F D_F (g - f_ref)
    assert_allclose(ev2.sigma, s_expected, rtol=1e-14, atol=1e-15)
    # sigma_{k-1} under the new (force) definition: the previous sample's values
    prev = G * e + ed + np.array([0.01 * 2.0, 0, 0])
    prev[2] = v[2] + 0.005 * (0.4 - 8.0)
    assert ev2.sigma_prev is not None
    assert_allclose(ev2.sigma_prev, prev, rtol=1e-14, atol=1e-15)
    assert_allclose(ev2.drift[2], 0.0, atol=0)  # J' v = 0, f_ref' = 0


def test_switching_rule_sequence() -> None:
    # force reference 10 N until t = 1 s, then ramping to -1 N by t = 1.1 s (a release)
    man = _manifold(Ramp([10.0], [-1.0], 1.0, 0.1), lost_time=0.1)
    st = man.new_state()
    x = np.zeros(3)
    v = np.zeros(3)

    def mode(t: float, fz: float) -> float:
        return man.evaluate(_ctx(t, x, v, np.array([0.0, 0.0, fz])), st).channels["contact_c"]

    assert mode(0.00, 0.5) == 0.0  # below f_on
    assert mode(0.01, 1.0) == 1.0  # detected (>= f_on)
    assert mode(0.02, 0.0) == 1.0  # lost since 0.02
    assert mode(0.05, 0.5) == 1.0  # back above f_off: the loss timer restarts
    assert mode(0.06, 0.05) == 1.0  # lost since 0.06
    assert mode(0.15, 0.0) == 1.0  # 0.09 s < lost_time
    assert mode(0.17, 0.0) == 0.0  # 0.11 s >= lost_time: free motion
    assert mode(0.50, 5.0) == 1.0  # re-detected
    assert mode(1.05, 5.0) == 1.0  # f_ref still > 0
    assert mode(1.10, 5.0) == 0.0  # f_ref <= 0: commanded release
    assert mode(1.20, 5.0) == 0.0  # no re-entry while f_ref <= 0


def test_interaction_bad_input() -> None:
    task = JointTask([0, 1, 2], 3)
    ref = Constant(np.zeros(3))
    with pytest.raises(ParameterError, match="force_axes"):
        ForceTracking(task, ref, 10.0, force_axes=[3], force_reference=5.0, admittance=0.01)
    with pytest.raises(ParameterError, match="force_axes"):
        ForceTracking(task, ref, 10.0, force_axes=[], force_reference=5.0, admittance=0.01)
    with pytest.raises(ParameterError, match="admittance"):
        InteractionManifold(task, ref, 10.0, force_axes=[2], force_reference=5.0)
    with pytest.raises(ParameterError, match="compliance"):
        CompliantMotion(task, ref, 10.0, compliance=[-1.0, 0, 0])
    with pytest.raises(ParameterError, match="force_reference"):
        ForceTracking(task, ref, 10.0, force_axes=[2], force_reference=Constant([1.0, 2.0]),
                      admittance=0.01)
    with pytest.raises(ParameterError, match="f_off"):
        ContactSwitch(f_on=1.0, f_off=1.0)
    with pytest.raises(ParameterError, match="force_map"):
        CompliantMotion(JointTask([0, 1], 3), Constant(np.zeros(2)), 10.0, compliance=0.1)


# ---------------------------------------------------------------------------------------------
# closed loops against analytic solutions
class KnownContactModel(ControlModel):
    """The exact model *with* the contact force as a known force (so ExactModel is exact)."""

    def __init__(self, inner: RigidBodyModel, table: Table, frame: str) -> None:
        self.inner = inner
        self.table = table
        self.fid = inner.frame_id(frame)
        self.nq, self.nv = inner.nq, inner.nv

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> ModelState:
        ms = self.inner.evaluate(q, v)
        J = self.inner.frame_jacobian(ms, self.fid)[:3]
        Fc = table_force(self.table, self.inner.frame_position(ms, self.fid), J @ v)
        ms.n = ms.n - J.T @ Fc
        return ms


def designed(e0: float, ed0: float, G: float, D: float, t: np.ndarray) -> np.ndarray:
    s0 = G * e0 + ed0
    return e0 * np.exp(-G * t) + s0 * (np.exp(-D * t) - np.exp(-G * t)) / (G - D)


def _levels(model: RigidBodyModel, contact, plant: RigidBodyPlant):  # type: ignore[no-untyped-def]
    R0 = plant.frame_rotation(plant.q0, plant.frame_id(TCP))
    return [
        Level("contact", [contact], Linear(60.0)),
        Level("ori", [TrackingManifold(FrameOrientation(model, TCP, base_rotation=R0),
                                       Constant(np.zeros(3)), 20.0, name="ori")], Linear(60.0)),
        Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"),
                                           Constant(plant.q0), 5.0, name="posture")],
              Linear(20.0)),
    ]


def _run(plant, table, contact, model, duration=0.25):  # type: ignore[no-untyped-def]
    ctrl = SlidingModeController(KnownContactModel(model, table, TCP),
                                 _levels(model, contact, plant), estimator=ExactModel(),
                                 period=None, velocity_signal="v")
    world = MultibodyWorld(plant, table, contact_frame=TCP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        return simulate_continuous(world, ctrl, duration=duration, integration_step=5e-4)


def test_force_tracking_closed_loop_matches_analytic(panda: RigidBodyPlant) -> None:
    """On sigma = x_n' + a (f - f_ref) with f = K delta: (f - f_ref)'' + (aK + D)(f - f_ref)'
    + aK D (f - f_ref) = 0, from f(0) = 6 N at rest."""
    K, a, D, f0, fr = 2e4, 0.005, 60.0, 6.0, 10.0
    model = panda.nominal_model()
    p0 = panda.frame_position(panda.q0, panda.frame_id(TCP))
    table = Table(p0 + np.array([0, 0, f0 / K]), (0, 0, 1.0), stiffness=K)  # TCP f0/K into the table
    S = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    contact = ForceTracking(FramePosition(model, TCP, directions=S), Constant(S @ p0), 20.0,
                            force_axes=[2], force_reference=fr, admittance=a,
                            contact_stiffness=K, name="contact")
    tr = _run(panda, table, contact, model)
    assert np.all(tr["contact_contact"] == 1.0)
    ef = tr["F_n"] - fr
    ref = designed(f0 - fr, 0.0, a * K, D, tr.t)
    assert_allclose(ef, ref, rtol=0, atol=1e-6 * abs(f0 - fr))
    # the tangential axes stay on their references
    assert np.abs(tr.stack("e_contact")[:, :2]).max() < 1e-9


def test_compliance_closed_loop_matches_analytic(panda: RigidBodyPlant) -> None:
    """A wall at x_w, reference 5 mm into it, compliance Gamma along x: on sigma = G e + e' +
    Gamma K (x - x_w) the position converges to (G x_r + Gamma K x_w) / (G + Gamma K) with the
    poles -(G + Gamma K), -D."""
    K, gamma, G, D = 2000.0, 0.01, 20.0, 60.0
    model = panda.nominal_model()
    p0 = panda.frame_position(panda.q0, panda.frame_id(TCP))
    xw = p0[0] - 1e-3  # the TCP starts 1 mm into the wall (normal -x: the robot side is x < x_w)
    table = Table([xw, 0, 0], (-1.0, 0, 0), stiffness=K)
    xr = xw + 5e-3
    ref = Constant([xr, p0[1], p0[2]])
    contact = InteractionManifold(FramePosition(model, TCP), ref, G, compliance=[gamma, 0, 0],
                                  contact_stiffness=[K, 0, 0], name="contact")
    tr = _run(panda, table, contact, model)
    lam = G + gamma * K
    xss = (G * xr + gamma * K * xw) / lam
    x = tr["p_ee_0"]
    assert np.all(tr["F_n"] > 0)
    ref_x = xss + designed(x[0] - xss, 0.0, lam, D, tr.t)
    assert_allclose(x, ref_x, rtol=0, atol=1e-6 * abs(x[0] - xss))
    assert abs(x[-1] - xss) < 0.05 * abs(x[0] - xss)  # it settles where the design says
