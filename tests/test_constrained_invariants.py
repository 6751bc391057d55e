"""The five-bar's constrained dynamics and control against independent references.

* eqs. (15)-(16) (physics notes §E.1) against Pinocchio's own ``constraintDynamics`` with a
  relative rigid CONTACT_3D constraint between the two chain tips, and against the KKT system;
* the invariants of physics notes §E (J M^-1 N^T = 0, projector idempotence, J_T M^-1 J_phi^T = 0,
  the task unaffected by N_T^T tau0 and by J_phi^T f), on seeded random consistent states;
* the controller with the constrained model (P = N_phi M^-1, a0 = -J~ J' v) realizes eq. (36);
* with the exact model, the closed-loop errors follow their designed dynamics: the task on the
  closed chain, and the virtual constraint (23) on the open chain (physics notes §E.5 table);
* the negative tests: the OCR sign of the J' term in (15) and (36) without its minus sign fail.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.constrained_actuation import ConstrainedActuation
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.reaching import Linear
from slidingmodes.core.model import Context
from slidingmodes.core.types import Measurement
from slidingmodes.manifolds.tracking import TrackingManifold
from slidingmodes.plants.five_bar import (
    ACTUATED,
    PASSIVE,
    ConstrainedRigidBodyModel,
    FiveBarPlant,
    LoopClosure,
    PlanarFramePosition,
    actuated_basis,
    constraint_terms,
    home_actuated,
)
from slidingmodes.references import Constant
from slidingmodes.sim.constrained_world import ConstrainedWorld, constrained_dynamics
from slidingmodes.sim.simulate import simulate_continuous

RTOL = 1e-10  # algebraic identities and dynamics comparisons (physics notes §E.5)
RTOL_VC = 1e-8  # integrated virtual-constraint trajectory
NEG = 1e-3  # negative tests must exceed this
N_STATES = 20
G_VC = np.array([20.0, 25.0])
D_VC = np.array([50.0, 60.0])


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


class PinReference:
    """Pinocchio's constrained dynamics of the closed five-bar (the independent reference)."""

    def __init__(self, plant: FiveBarPlant) -> None:
        self.model = plant.pin_model
        self.data = self.model.createData()
        fa = self.model.frames[self.model.getFrameId("tip_1")]
        fb = self.model.frames[self.model.getFrameId("tip_2")]
        self.joint_a = fa.parentJoint
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D, self.model, fa.parentJoint, fa.placement,
            fb.parentJoint, fb.placement, pin.ReferenceFrame.LOCAL,
        )
        self.cms = pin.StdVec_RigidConstraintModel()
        self.cms.append(cm)
        self.cds = pin.StdVec_RigidConstraintData()
        self.cds.append(cm.createData())
        pin.initConstraintDynamics(self.model, self.data, self.cms, self.cds)
        self.prox = pin.ProximalSettings(1e-14, 1e-10, 50)
        self.rot = fa.placement.rotation

    def __call__(self, q, v, tau):
        """q'' (nv,) and the multiplier in world x-y axes (2,)."""
        a = pin.constraintDynamics(self.model, self.data, q, v, tau, self.cms, self.cds, self.prox)
        # the contact force is expressed in the LOCAL frame of the contact on chain 1
        R = self.data.oMi[self.joint_a].rotation @ self.rot
        lam = R @ self.data.lambda_c
        return np.array(a), lam[:2]


@pytest.fixture(scope="module")
def plant() -> FiveBarPlant:
    # vertical plane (gravity along -y) as in the §E.5 reference example; no friction so that
    # the plant is exactly the rigid-body model Pinocchio knows
    return FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0)


@pytest.fixture(scope="module")
def ref(plant: FiveBarPlant) -> PinReference:
    return PinReference(plant)


@pytest.fixture(scope="module")
def states(plant: FiveBarPlant):
    """Seeded random closed configurations, consistent velocities (J_phi v = 0), torques."""
    rng = np.random.default_rng(20261213)
    model = plant.true_model()
    out = []
    for _ in range(N_STATES):
        qa = home_actuated() + np.radians(rng.uniform(-10.0, 10.0, 2))
        q = plant.closed_configuration(qa)
        ms = model.evaluate(q, np.zeros(4))
        v = actuated_basis(constraint_terms(ms).J) @ rng.normal(0.0, 2.0, 2)
        tau = rng.normal(0.0, 0.3, 4)
        out.append((q, v, tau))
    return out


def _terms(plant: FiveBarPlant, q, v):
    ms = plant.true_model().evaluate(q, v)
    return ms, constraint_terms(ms)


# ---- eqs. (15)-(16) against Pinocchio and the KKT system ----------------------------------
def test_eqs_15_16_match_pinocchio_constraint_dynamics(plant, ref, states):
    """q'' and lambda of (15)-(16) vs constraintDynamics, the KKT system and reduced
    coordinates; J q'' + J' v = 0."""
    worst_a = worst_l = worst_kkt = worst_c = worst_red = 0.0
    for q, v, tau in states:
        ms, ct = _terms(plant, q, v)
        qdd, lam = constrained_dynamics(ms.M, ms.n, tau, ct.J, ct.Jdot_v)
        a_ref, lam_ref = ref(q, v, tau)
        worst_a = max(worst_a, rel(qdd, a_ref))
        worst_l = max(worst_l, rel(lam, lam_ref))
        # KKT [M -J^T; J 0] [q''; lambda] = [tau - h; -J' v]
        K = np.block([[ms.M, -ct.J.T], [ct.J, np.zeros((2, 2))]])
        sol = np.linalg.solve(K, np.concatenate([tau - ms.n, -ct.Jdot_v]))
        worst_kkt = max(worst_kkt, rel(np.concatenate([qdd, lam]), sol))
        # reduced coordinates: v = S v_a, q'' = S a_a + c, c = [0; -J_p^-1 J' v] on the passive
        # rows, M_r a_a = S^T (tau - h - M c), M_r = S^T M S
        S = actuated_basis(ct.J)
        c = np.zeros(4)
        c[list(PASSIVE)] = -np.linalg.solve(ct.J[:, list(PASSIVE)], ct.Jdot_v)
        a_a = np.linalg.solve(S.T @ ms.M @ S, S.T @ (tau - ms.n - ms.M @ c))
        worst_red = max(worst_red, rel(qdd, S @ a_a + c))
        # the constraint holds at the acceleration level: J q'' + J' v = 0
        worst_c = max(worst_c, float(np.linalg.norm(ct.J @ qdd + ct.Jdot_v)
                                     / np.linalg.norm(ct.Jdot_v)))
    assert worst_a < RTOL
    assert worst_l < RTOL
    assert worst_kkt < RTOL
    assert worst_red < RTOL
    assert worst_c < RTOL


def test_world_dynamics_match_pinocchio(plant, ref, states):
    """The world's q'' and multiplier signal (Baumgarte off: the constraint holds exactly)."""
    world = ConstrainedWorld(plant, baumgarte=0.0)
    for q, v, tau in states:
        u = tau[list(ACTUATED)]
        tau_a = np.zeros(4)
        tau_a[list(ACTUATED)] = u
        y = np.concatenate([q, v])
        dy = world.derivative(0.0, y, u)
        a_ref, lam_ref = ref(q, v, tau_a)
        assert rel(dy[4:], a_ref) < RTOL
        assert_allclose(dy[:4], v, rtol=0, atol=0)
        lam = world.signals(np.array([0.0]), y[None, :])["lambda"][0]
        assert rel(lam, lam_ref) < RTOL


def test_ocr_sign_of_jdot_term_in_15_is_detectably_wrong(plant, ref, states):
    """Negative test: lambda = -L J M^-1 (tau - h) + L J' v (the OCR's sign) is wrong."""
    worst = 0.0
    for q, v, tau in states:
        ms, ct = _terms(plant, q, v)
        Minv = np.linalg.inv(ms.M)
        L = np.linalg.inv(ct.J @ Minv @ ct.J.T)
        lam_ocr = -L @ (ct.J @ Minv @ (tau - ms.n)) + L @ ct.Jdot_v
        _, lam_ref = ref(q, v, tau)
        worst = max(worst, rel(lam_ocr, lam_ref))
    assert worst > NEG


# ---- invariants of §E ----------------------------------------------------------------------
def test_projector_invariants(plant, states):
    for q, v, _ in states:
        ms, ct = _terms(plant, q, v)
        M, Minv, J, N = ms.M, np.linalg.inv(ms.M), ct.J, ct.N
        NT = N.T
        s = np.linalg.norm(J) * np.linalg.norm(Minv)
        assert np.linalg.norm(J @ Minv @ NT) < RTOL * s  # tau0 cannot move phi
        assert np.linalg.norm(NT @ J.T) < RTOL * np.linalg.norm(J)  # constraint forces vanish
        assert np.linalg.norm(NT @ NT - NT) < RTOL * np.linalg.norm(NT)  # idempotent
        assert np.linalg.norm(N @ Minv - Minv @ NT) < RTOL * np.linalg.norm(Minv)
        # the model's P is N_phi M^-1, symmetric
        assert_allclose(ms.P, N @ Minv, rtol=0, atol=RTOL * np.linalg.norm(Minv))
        assert_allclose(ms.P, ms.P.T, rtol=0, atol=RTOL * np.linalg.norm(Minv))
        assert np.linalg.norm(M @ ms.P @ J.T) < RTOL * np.linalg.norm(J)


def test_task_jacobian_invariants(plant, states):
    """J_T = J_xT N_phi: J_T M^-1 J_phi^T = 0; J_T v = J_xT v on phi = 0; J_T M^-1 J_T^T equals
    the reduced-coordinate operational-space inverse inertia J_r M_r^-1 J_r^T."""
    model = plant.true_model()
    handle = PlanarFramePosition(model, "handle")
    for q, v, _ in states:
        ms = model.evaluate(q, v)
        ct = constraint_terms(ms)
        Minv = np.linalg.inv(ms.M)
        Jx = handle.at(ms).J
        JT = Jx @ ct.N
        scale = np.linalg.norm(Jx) * np.linalg.norm(Minv) * np.linalg.norm(ct.J)
        assert np.linalg.norm(JT @ Minv @ ct.J.T) < RTOL * scale
        assert_allclose(JT @ v, Jx @ v, rtol=0, atol=RTOL * np.linalg.norm(Jx @ v))
        S = actuated_basis(ct.J)
        Jr = Jx @ S
        Mr = S.T @ ms.M @ S
        A_proj = JT @ Minv @ JT.T
        A_red = Jr @ np.linalg.solve(Mr, Jr.T)
        assert_allclose(A_proj, A_red, rtol=RTOL, atol=RTOL * np.linalg.norm(A_red))


def test_model_accelerations_are_eq_16(plant, ref, states):
    """The controller's model q'' = P (tau - n) + a0 is Pinocchio's constrained q''."""
    model = plant.nominal_model()
    for q, v, tau in states:
        ms = model.evaluate(q, v)
        a_model = ms.P @ (tau - ms.n) + ms.a0
        a_ref, _ = ref(q, v, tau)
        assert rel(a_model, a_ref) < RTOL


def test_constraint_forces_and_passive_free_torques_do_not_change_motion(plant, ref, states):
    """q''(tau + J_phi^T mu) = q''(tau) and the actuated-only equivalent tau' (§E.4)."""
    rng = np.random.default_rng(7)
    model = plant.nominal_model()
    assert isinstance(model, ConstrainedRigidBodyModel)
    act = ConstrainedActuation(model, ACTUATED)
    for q, v, tau in states:
        ms = model.evaluate(q, v)
        J = constraint_terms(ms).J
        a0, _ = ref(q, v, tau)
        a_mu, _ = ref(q, v, tau + J.T @ rng.normal(0.0, 1.0, 2))
        assert rel(a_mu, a0) < RTOL
        tp = act.passive_free(tau, ms)
        assert_allclose(tp[list(PASSIVE)], 0.0, rtol=0, atol=1e-14)
        tau_applied = act.applied_force(act.command(tau, ms), ms)
        a_act, _ = ref(q, v, tau_applied)
        assert rel(a_act, a0) < RTOL


# ---- task control (36) ---------------------------------------------------------------------
def _handle_controller(model, reference, G, D):
    task = TrackingManifold(PlanarFramePosition(model, "handle"), reference, G, name="handle")
    ctrl = SlidingModeController(
        model, [Level("handle", [task], Linear(D))], estimator=ExactModel(),
        actuation=ConstrainedActuation(model, ACTUATED), period=None,
        position_signal="q", velocity_signal="v",
    )
    return ctrl, task


def _sigma_rate(task, model, q, v, qdd, t=0.0):
    """sigma and sigma' = J_xT q'' + drift of the task at (q, v) for true accelerations q''."""
    ms = model.evaluate(q, v)
    ctx = Context(t, None, q, v, {}, ms)
    ev = task.evaluate(ctx, task.new_state())
    return ev.sigma, ev.J @ qdd + ev.drift


def test_controller_realizes_eq_36_on_the_closed_chain(plant, ref, states):
    """The unchanged controller + hierarchy on the constrained model: sigma' + D sigma = 0 with
    Pinocchio's true constrained accelerations; N_T^T tau0 and J_phi^T f do not change it; (36)
    without its minus sign fails."""
    model = plant.nominal_model()
    rng = np.random.default_rng(11)
    P0 = plant.handle_position(home_actuated())
    reference = Constant(P0 + np.array([0.004, -0.003]))
    G, D = np.array([20.0, 25.0]), np.array([50.0, 60.0])
    ctrl, task = _handle_controller(model, reference, G, D)
    worst = worst_null = worst_phi = 0.0
    worst_neg = np.inf
    for q, v, _ in states:
        meas = Measurement(0.0, {"q": q, "v": v})
        ctrl.continuous_init(meas)
        u, _, _ = ctrl.continuous_output(meas, np.zeros(0))
        tau = np.zeros(4)
        tau[list(ACTUATED)] = u
        a, _ = ref(q, v, tau)
        sigma, sdot = _sigma_rate(task, model, q, v, a)
        scale = np.linalg.norm(D * sigma)
        worst = max(worst, float(np.linalg.norm(sdot + D * sigma) / scale))
        # eq. (36) by hand: tau_T = -J_T^T (J_T M^-1 J_T^T)^-1 (d_T + D sigma)
        ms = model.evaluate(q, v)
        ct = constraint_terms(ms)
        Minv = np.linalg.inv(ms.M)
        ev = task.evaluate(Context(0.0, None, q, v, {}, ms), task.new_state())
        JT = ev.J @ ct.N
        LamT = np.linalg.inv(JT @ Minv @ JT.T)
        dT = -JT @ Minv @ ms.n + ev.drift - ev.J @ ct.Jt @ ct.Jdot_v
        tauT = -JT.T @ LamT @ (dT + D * sigma)
        NTt = np.eye(4) - JT.T @ LamT @ JT @ Minv
        extra = NTt @ rng.normal(0.0, 1.0, 4) + ct.J.T @ rng.normal(0.0, 1.0, 2)
        for t_applied, bucket in ((tauT, "plain"), (tauT + extra, "null")):
            a2, _ = ref(q, v, t_applied)
            _, sdot2 = _sigma_rate(task, model, q, v, a2)
            err = float(np.linalg.norm(sdot2 + D * sigma) / scale)
            if bucket == "plain":
                worst = max(worst, err)
            else:
                worst_null = max(worst_null, err)
        # ... and the loop closure is untouched by the task torque: J q'' + J' v = 0
        worst_phi = max(worst_phi, float(np.linalg.norm(ct.J @ a + ct.Jdot_v)
                                         / np.linalg.norm(ct.Jdot_v)))
        a_neg, _ = ref(q, v, -tauT)  # the OCR's (36) without the minus sign
        _, sdot_neg = _sigma_rate(task, model, q, v, a_neg)
        worst_neg = min(worst_neg, float(np.linalg.norm(sdot_neg + D * sigma) / scale))
    assert worst < RTOL
    assert worst_null < RTOL
    assert worst_phi < RTOL
    assert worst_neg > NEG


# ---- designed closed-loop dynamics with the exact model ---------------------------------------
def _analytic(e0, ed0, G, D, t):
    """Solution of e'' + (G + D) e' + G D e = 0 per component (physics notes §E.5)."""
    s0 = G * e0 + ed0
    tt = t[:, None]
    return e0 * np.exp(-G * tt) + s0 * (np.exp(-D * tt) - np.exp(-G * tt)) / (G - D)


def test_closed_chain_task_error_follows_designed_dynamics():
    """simulate_continuous on the closed five-bar (friction-free, vertical plane) with the exact
    constrained model: e(t) of the handle matches the analytic solution to 1e-6 relative."""
    plant = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0,
                         v_a0=(0.4, -0.3))
    world = ConstrainedWorld(plant, baumgarte=50.0)
    model = plant.nominal_model()
    P0 = plant.handle_position(home_actuated())
    target = P0 + np.array([0.004, -0.003])
    ctrl, _ = _handle_controller(model, Constant(target), G_VC, D_VC)
    traj = simulate_continuous(world, ctrl, duration=0.3, integration_step=2e-4)
    t = traj["t"]
    e = traj.stack("p_handle") - target
    ed0 = traj.stack("v_handle")[0]
    e_an = _analytic(e[0], ed0, G_VC, D_VC, t)
    assert np.max(np.abs(e - e_an)) < 1e-6 * np.max(np.abs(e_an))
    assert np.max(np.abs(traj.stack("phi"))) < 1e-9  # the loop stayed closed
    # the multiplier channel of a continuous-time run is Pinocchio's, with the recorded torques
    ref = PinReference(plant)
    Q, V, TAU, LAM = (traj.stack(k) for k in ("q", "v", "tau", "lambda"))
    for k in (0, 10, 500, traj.n - 1):
        _, lam_ref = ref(Q[k], V[k], TAU[k])
        assert_allclose(LAM[k], lam_ref, rtol=1e-8, atol=1e-12)


def test_virtual_constraint_on_open_five_bar_matches_analytic():
    """Eq. (23) on the OPEN five-bar (4 joints actuated): phi(t) vs
    phi_0 e^-Gt + sigma_0 (e^-Dt - e^-Gt)/(G - D), G = diag(20, 25), D = diag(50, 60), 0.3 s; a
    lower-priority handle task in the null space moves the handle but not phi."""
    base = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0)
    q0 = base.q0 + np.array([0.0, 0.03, 0.0, -0.02])  # open the loop: phi_0 != 0
    v0 = np.array([0.3, -0.5, 0.2, 0.4])
    runs = {}
    for with_task, duration in ((False, 0.3), (True, 0.1)):
        plant = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0,
                             coulomb_friction=0.0, q0=q0, v0=v0)
        world = ConstrainedWorld(plant, closed=False)
        model = plant.nominal_model(constrained=False)
        phi = TrackingManifold(LoopClosure(model), Constant(np.zeros(2)), G_VC, name="phi")
        levels = [Level("phi", [phi], Linear(D_VC))]
        if with_task:
            P0 = base.handle_position(home_actuated())
            hand = TrackingManifold(PlanarFramePosition(model, "handle"),
                                    Constant(P0 + np.array([0.02, -0.02])), 20.0, name="handle")
            levels.append(Level("handle", [hand], Linear(50.0)))
        ctrl = SlidingModeController(model, levels, estimator=ExactModel(), period=None,
                                     position_signal="q", velocity_signal="v")
        runs[with_task] = simulate_continuous(world, ctrl, duration=duration,
                                              integration_step=1e-4)
    tr = runs[False]
    t = tr["t"]
    phi_sim = tr.stack("phi")
    lc = LoopClosure(base.nominal_model(constrained=False))
    J = lc.at(lc.model.evaluate(q0, v0)).J
    phi_an = _analytic(phi_sim[0], J @ v0, G_VC, D_VC, t)
    err = np.max(np.abs(phi_sim - phi_an))
    assert err < RTOL_VC * np.max(np.abs(phi_an))
    # the null-space task leaves phi unchanged and moves the handle (first 0.1 s)
    n2 = runs[True].n
    d_phi = np.max(np.abs(runs[True].stack("phi") - phi_sim[:n2]))
    d_hand = np.max(np.abs(runs[True].stack("p_handle") - tr.stack("p_handle")[:n2]))
    assert d_phi < RTOL_VC * np.max(np.abs(phi_an))
    assert d_hand > 1e-3
