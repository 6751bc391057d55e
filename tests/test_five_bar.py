"""The five-bar plant, its actuation map and its constrained world, against independent checks:
closed-form geometry, the analytic 2R mass matrix, finite differences, the physics notes §D.5
figures, energy conservation, static equilibrium by virtual work, and Pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.constrained_actuation import ConstrainedActuation
from slidingmodes.control.saturation import symmetric_clip
from slidingmodes.core.model import ModelState
from slidingmodes.errors import ModelError, ParameterError, UnknownNameError
from slidingmodes.plants.five_bar import (
    ACTUATED,
    ConstrainedRigidBodyModel,
    FiveBarGeometry,
    FiveBarPlant,
    LoopClosure,
    PlanarFramePosition,
    build_five_bar_model,
    closed_configuration,
    constraint_terms,
    handle_position,
    home_actuated,
    inverse_kinematics,
)
from slidingmodes.sim.constrained_world import ConstrainedWorld

GEO = FiveBarGeometry()
FD_RTOL = 1e-6  # central finite differences with step 1e-6


def tips(model, q):
    """World positions of tip_1 and tip_2 by Pinocchio's forward kinematics."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return (data.oMf[model.getFrameId("tip_1")].translation.copy(),
            data.oMf[model.getFrameId("tip_2")].translation.copy())


def random_actuated(rng, n, spread_deg=10.0):
    return [home_actuated() + np.radians(rng.uniform(-spread_deg, spread_deg, 2)) for _ in range(n)]


# ---- geometry ----------------------------------------------------------------------------
def test_home_handle_position_matches_the_geometry():
    """Home q1 = 110, q2 = 70 deg: by symmetry P_x = 0 and P_y = l1 sin 110 + sqrt(l2^2 - w^2)
    with w = s + l1 cos 70 (half the elbow distance): P = (0, 0.313) m (physics notes §D.5)."""
    l1, l2, s = 0.15, 0.20, 0.05
    w = s + l1 * math.cos(math.radians(70.0))
    py = l1 * math.sin(math.radians(110.0)) + math.sqrt(l2 * l2 - w * w)
    P = handle_position(home_actuated())
    assert_allclose(P, [0.0, py], rtol=0, atol=1e-15)
    assert_allclose(P, [0.0, 0.313], rtol=0, atol=5e-4)
    model = build_five_bar_model()
    t1, t2 = tips(model, closed_configuration(home_actuated()))
    assert_allclose(t1, t2, rtol=0, atol=1e-15)
    assert_allclose(t1[:2], P, rtol=0, atol=1e-15)


def test_closed_form_kinematics_close_the_pinocchio_loop(rng):
    model = build_five_bar_model()
    for qa in random_actuated(rng, 20, 20.0):
        q = closed_configuration(qa)
        t1, t2 = tips(model, q)
        assert_allclose(t1, t2, rtol=0, atol=1e-15)  # the loop closes
        assert_allclose(handle_position(qa), t1[:2], rtol=0, atol=1e-15)
        assert_allclose(inverse_kinematics(t1[:2]), qa, rtol=0, atol=1e-12)  # round trip


def test_mass_matrix_is_the_analytic_2r_chain(rng):
    """Each chain is a 2R arm of uniform rods: M11 = I_a + m1 l1^2/3 + m2 (l1^2 + l2^2/3 +
    l1 l2 cos e), M12 = m2 (l2^2/3 + l1 l2 cos e / 2), M22 = m2 l2^2 / 3; the chains decouple."""
    l1, l2, m1, m2, arm = 0.15, 0.20, 0.10, 0.12, 2e-5
    model = build_five_bar_model()
    data = model.createData()
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 4)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        Ma = np.zeros((4, 4))
        for b, e in ((0, 1), (2, 3)):
            c = math.cos(q[e])
            Ma[b, b] = arm + m1 * l1**2 / 3 + m2 * (l1**2 + l2**2 / 3 + l1 * l2 * c)
            Ma[b, e] = Ma[e, b] = m2 * (l2**2 / 3 + l1 * l2 * c / 2)
            Ma[e, e] = m2 * l2**2 / 3
        assert_allclose(M, Ma, rtol=1e-12, atol=1e-15)


def test_loop_closure_jacobian_and_velocity_product_by_finite_differences(rng):
    model = ConstrainedRigidBodyModel(build_five_bar_model())
    lc = LoopClosure(model)
    h = 1e-6
    for _ in range(5):
        q = closed_configuration(random_actuated(rng, 1)[0]) + rng.normal(0, 0.05, 4)
        v = rng.normal(0.0, 1.0, 4)
        te = lc.at(model.evaluate(q, v))

        def phi(qq, v=v):
            return lc.at(model.evaluate(qq, v)).x

        def jac(qq, v=v):
            return lc.at(model.evaluate(qq, v)).J.copy()

        Jfd = np.column_stack([(phi(q + h * e) - phi(q - h * e)) / (2 * h) for e in np.eye(4)])
        Jdv_fd = (jac(q + h * v) @ v - jac(q - h * v) @ v) / (2 * h)
        assert_allclose(te.J, Jfd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(Jfd).max())
        assert_allclose(te.Jdot_v, Jdv_fd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(Jdv_fd).max())


def test_handle_jacobian_by_finite_differences_of_the_closed_form(rng):
    """J_r = J_P S (from Pinocchio and the constraint) equals dP/dq_a of the closed-form FK."""
    plant = FiveBarPlant()
    h = 1e-6
    for qa in random_actuated(rng, 10):
        Jr = plant.handle_jacobian(closed_configuration(qa))
        Jfd = np.column_stack([(handle_position(qa + h * e) - handle_position(qa - h * e))
                               / (2 * h) for e in np.eye(2)])
        assert_allclose(Jr, Jfd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(Jfd).max())


def test_handle_inertia_and_jacobian_ranges_of_physics_notes():
    """Over +-8.6 deg around home: handle inertia eigenvalues 0.19-0.49 kg and singular values
    of J_r 0.066-0.16 m/rad (physics notes §D.5)."""
    plant = FiveBarPlant()
    model = plant.true_model()
    handle = PlanarFramePosition(model, "handle")
    eig, sv = [], []
    for d1 in np.linspace(-8.6, 8.6, 7):
        for d2 in np.linspace(-8.6, 8.6, 7):
            q = closed_configuration(home_actuated() + np.radians([d1, d2]))
            ms = model.evaluate(q, np.zeros(4))
            Jx = handle.at(ms).J
            Lam = np.linalg.inv(Jx @ ms.P @ Jx.T)  # (J_T M^-1 J_T^T)^-1
            eig += list(np.linalg.eigvalsh(Lam))
            sv += list(np.linalg.svd(plant.handle_jacobian(q), compute_uv=False))
    assert_allclose([min(eig), max(eig)], [0.19, 0.49], rtol=0, atol=0.005)
    assert_allclose([min(sv), max(sv)], [0.066, 0.16], rtol=0, atol=0.0025)


def test_bad_input_is_refused_with_the_field_named():
    with pytest.raises(ParameterError, match="distal_length"):
        FiveBarGeometry(distal_length=-0.2)
    with pytest.raises(ParameterError, match="gravity"):
        build_five_bar_model(gravity=(0.0, -9.81))
    with pytest.raises(ModelError, match="cannot close"):
        closed_configuration(np.radians([180.0, 0.0]))  # elbows 0.4 m apart = 2 l2
    with pytest.raises(ModelError, match="outside the workspace"):
        inverse_kinematics([0.0, 0.5])
    with pytest.raises(ParameterError, match="q_a"):
        closed_configuration([1.0, np.nan])
    with pytest.raises(UnknownNameError, match="tip_1"):
        LoopClosure(ConstrainedRigidBodyModel(build_five_bar_model()), "tip_3")
    with pytest.raises(ParameterError, match="coulomb_velocity"):
        FiveBarPlant(coulomb_velocity=0.0)
    with pytest.raises(ParameterError, match="q0"):
        FiveBarPlant(q0=np.zeros(4), q_a0=home_actuated())


# ---- actuation (physics notes §E.4) ---------------------------------------------------------
def test_actuated_torques_for_a_handle_force_are_jr_transpose_f(rng):
    """tau = J_P^T F mapped to the motors gives tau_a = J_r^T F, with J_r from finite
    differences of the closed-form FK (an independent Jacobian)."""
    plant = FiveBarPlant()
    model = plant.nominal_model()
    assert isinstance(model, ConstrainedRigidBodyModel)
    act = ConstrainedActuation(model, ACTUATED)
    handle = PlanarFramePosition(model, "handle")
    h = 1e-6
    for qa in random_actuated(rng, 10):
        ms = model.evaluate(closed_configuration(qa), np.zeros(4))
        F = rng.normal(0.0, 5.0, 2)
        tau_a = act.command(handle.at(ms).J.T @ F)  # from the model's last state
        Jfd = np.column_stack([(handle_position(qa + h * e) - handle_position(qa - h * e))
                               / (2 * h) for e in np.eye(2)])
        assert_allclose(tau_a, Jfd.T @ F, rtol=FD_RTOL, atol=FD_RTOL * np.abs(Jfd.T @ F).max())
        assert_allclose(act.torques_for_force(handle.at(ms).J, F, ms), tau_a, rtol=1e-12)


def test_actuation_bound_and_bad_actuator_sets():
    plant = FiveBarPlant()
    model = plant.nominal_model()
    assert isinstance(model, ConstrainedRigidBodyModel)
    act = ConstrainedActuation(model, ACTUATED, symmetric_clip([2.0, 2.0]), q_ref=plant.q0)
    tau = np.array([30.0, 1.0, -4.0, 0.5])
    u, tau_applied, sat = act.apply(tau)  # before any evaluation: the q_ref state
    assert sat
    assert np.all(np.abs(u) <= 2.0)
    assert_allclose(tau_applied[[1, 3]], 0.0, atol=0)
    with pytest.raises(ParameterError, match="actuated"):
        ConstrainedActuation(model, (0,))
    with pytest.raises(ParameterError, match="actuated"):
        ConstrainedActuation(model, (0, 0))
    with pytest.raises(ParameterError, match="q_ref"):
        ConstrainedActuation(plant.nominal_model(), ACTUATED).command(tau)


# ---- the constrained world -------------------------------------------------------------------
def _run(world, u, h, n):
    y0 = world.initial_state()
    Y = np.empty((n, world.n_state))
    world.integrate(y0, 0.0, np.asarray(u, float), h, n, Y)
    t = h * np.arange(1, n + 1)
    return t, np.vstack([y0, Y]), np.concatenate([[0.0], t])


def test_free_motion_conserves_energy_and_keeps_the_loop_closed():
    """No friction, no torque: constraint forces do no work, so kinetic + potential energy
    (Pinocchio's potential energy, gravity along -y) is conserved up to the RK4 error, which
    falls as h^4 (halving h divides it by about 16)."""
    plant = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0,
                         v_a0=(1.5, -1.0))
    model, data = plant.pin_model, plant.pin_model.createData()
    err = {}
    for h in (5e-4, 2.5e-4):
        world = ConstrainedWorld(plant, baumgarte=50.0)
        n = round(0.25 / h)
        _, Y, T = _run(world, np.zeros(2), h, n)
        k = n // 25
        sig = world.signals(T[::k], Y[::k])
        V = np.array([pin.computePotentialEnergy(model, data, y[:4]) for y in Y[::k]])
        err[h] = np.ptp(sig["kinetic_energy"] + V) / np.max(sig["kinetic_energy"])
        assert np.max(np.abs(sig["phi"])) < 1e-8
        assert np.max(np.abs(sig["lambda"])) > 0.1  # the loop does carry forces
    assert err[2.5e-4] < 1e-7
    assert err[5e-4] / err[2.5e-4] > 10.0


def test_drift_methods_baumgarte_and_projection():
    """Without stabilization the loop drifts; Baumgarte keeps it much smaller; the projection
    holds it at its tolerance (vertical plane, 1 s, coarse 1 ms steps to provoke drift)."""
    plant = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0,
                         v_a0=(1.0, -0.5))
    drift = {}
    for name, kw in (("none", {"baumgarte": 0.0}), ("baumgarte", {"baumgarte": 50.0}),
                     ("projection", {"baumgarte": 0.0, "projection": True,
                                     "projection_tol": 1e-12})):
        world = ConstrainedWorld(plant, **kw)
        _, Y, T = _run(world, np.zeros(2), 1e-3, 1000)
        drift[name] = float(np.max(np.abs(world.signals(T[::10], Y[::10])["phi"])))
        if name == "projection":
            assert world.projections > 0
    assert drift["none"] > 1e-6
    assert drift["baumgarte"] < 0.1 * drift["none"]
    assert drift["projection"] < 1e-12


def test_handle_force_balanced_by_jr_transpose_f_is_static(rng):
    """Virtual work: at rest (no gravity, no friction) the motor torques tau_a = -J_r^T F hold a
    constant operator force F at the handle: q'' = 0."""
    for qa in random_actuated(rng, 5):
        F = rng.normal(0.0, 3.0, 2)
        plant = FiveBarPlant(viscous_friction=0.0, coulomb_friction=0.0, q_a0=qa)
        world = ConstrainedWorld(plant, baumgarte=0.0, handle_force=lambda t, p, pd, F=F: F)
        q = plant.q0
        u = -plant.handle_jacobian(q).T @ F
        y = np.concatenate([q, np.zeros(4)])
        a_free = world.derivative(0.0, y, np.zeros(2))[4:]  # the force alone accelerates
        dy = world.derivative(0.0, y, u)
        assert_allclose(dy[4:], 0.0, rtol=0, atol=1e-10 * np.linalg.norm(a_free))
        s = world.signals(np.array([0.0]), np.concatenate([q, np.zeros(4)])[None, :])
        assert_allclose(s["F_h"][0], F, rtol=0, atol=0)


def test_multiplier_signal_uses_the_held_command():
    """lambda recorded after a ZOH run equals eq. (15) at each state with the command held
    over that interval, two different commands in a row."""
    plant = FiveBarPlant(gravity=(0.0, -9.81, 0.0), viscous_friction=0.0, coulomb_friction=0.0)
    world = ConstrainedWorld(plant, baumgarte=0.0)
    y = world.initial_state()
    u1, u2 = np.array([0.05, -0.02]), np.array([-0.03, 0.04])
    y1 = world.integrate(y, 0.0, u1, 1e-3, 10)
    world.integrate(y1, 0.01, u2, 1e-3, 10)
    sig = world.signals(np.array([0.0, 0.01]), np.vstack([y, y1]))
    ref = ConstrainedRigidBodyModel(plant.pin_model)
    for row, (yy, uu) in enumerate(((y, u1), (y1, u2))):
        ms: ModelState = ref.evaluate(yy[:4], yy[4:])
        ct = constraint_terms(ms)
        tau = np.zeros(4)
        tau[list(ACTUATED)] = uu
        Minv = np.linalg.inv(ms.M)
        lam = -ct.L @ (ct.J @ Minv @ (tau - ms.n) + ct.Jdot_v)
        assert_allclose(sig["lambda"][row], lam, rtol=1e-10, atol=1e-14)


def test_world_refuses_bad_settings():
    plant = FiveBarPlant()
    with pytest.raises(ParameterError, match="baumgarte"):
        ConstrainedWorld(plant, baumgarte=-1.0)
    with pytest.raises(ParameterError, match="handle_force"):
        ConstrainedWorld(plant, handle_force=3.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="plant"):
        ConstrainedWorld(object())  # type: ignore[arg-type]


def test_loop_closure_singularity_is_a_defined_fault():
    """Both chains folded onto the x axis (tips at the origin): J_phi loses rank. The model's
    P is NaN, so the discrete controller holds its command (fault = 2, FaultWarning); the
    world refuses to integrate with a ModelError naming the state."""
    from slidingmodes.control.controller import Level, SlidingModeController
    from slidingmodes.control.estimators import EquivalentControlEstimate
    from slidingmodes.control.reaching import Linear
    from slidingmodes.core.types import Measurement
    from slidingmodes.errors import FaultWarning
    from slidingmodes.manifolds.tracking import TrackingManifold
    from slidingmodes.references import Constant

    q_sing = np.array([np.pi, np.pi, 0.0, np.pi])
    plant = FiveBarPlant()
    t1, t2 = tips(plant.pin_model, q_sing)
    assert_allclose(t1, t2, atol=1e-15)  # a closed (singular) configuration
    model = plant.nominal_model()
    assert isinstance(model, ConstrainedRigidBodyModel)
    assert np.isnan(model.evaluate(q_sing, np.zeros(4)).P).all()
    task = TrackingManifold(PlanarFramePosition(model, "handle"), Constant([0.0, 0.3]), 20.0)
    ctrl = SlidingModeController(model, [Level("h", [task], Linear(50.0))],
                                 estimator=EquivalentControlEstimate(),
                                 actuation=ConstrainedActuation(model, ACTUATED), period=1e-3,
                                 velocity_signal="v")
    good = Measurement(0.0, {"q": plant.q0, "v": np.zeros(4)})
    ctrl.reset(good)
    u0 = ctrl.step(good).u
    with pytest.warns(FaultWarning, match="non-finite command"):
        out = ctrl.step(Measurement(1e-3, {"q": q_sing, "v": np.zeros(4)}))
    assert out.channels["fault"] == 2.0
    assert_allclose(out.u, u0, atol=0)
    world = ConstrainedWorld(plant)
    with pytest.raises(ModelError, match="singular"):
        world.derivative(0.0, np.concatenate([q_sing, np.zeros(4)]), np.zeros(2))
