"""MuJoCo backend: the Panda model against Pinocchio, the contact mapping against statics and
the table's stiffness, and the unchanged controller closing the loop on MuJoCo."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import DisturbanceObserver, NoEstimate
from slidingmodes.control.reaching import Linear
from slidingmodes.environment.frame_contact import Table
from slidingmodes.errors import ModelError, ParameterError
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.references import Sinusoid
from slidingmodes.sim.integrators import rk4_reference
from slidingmodes.sim.mujoco_backend import MujocoPandaWorld
from slidingmodes.sim.sampling import Timing
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.simulate import simulate

FRAME = "panda_hand_tcp"


@pytest.fixture(scope="module")
def plant() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240605)


def _frame(plant: RigidBodyPlant, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and linear Jacobian (3, 7) of the contact frame, from Pinocchio."""
    m = plant.pin_model
    d = m.createData()
    fid = m.getFrameId(FRAME)
    pin.computeJointJacobians(m, d, q)
    pin.framesForwardKinematics(m, d, q)
    J = pin.getFrameJacobian(m, d, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    return d.oMf[fid].translation.copy(), J


def _home_tcp(plant: RigidBodyPlant) -> np.ndarray:
    return _frame(plant, plant.q0)[0]


def test_mass_matrix_and_gravity_match_pinocchio(plant, rng):
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=1e-3)
    m = plant.pin_model
    d = m.createData()
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 7)
        v = rng.normal(size=7)
        assert_allclose(world.mass_matrix(q), plant.mass_matrix(q), rtol=0, atol=1e-12)
        g = pin.computeGeneralizedGravity(m, d, q)
        assert_allclose(world.bias_force(q, np.zeros(7)), g, rtol=0, atol=1e-11)
        nle = pin.nonLinearEffects(m, d, q, v)
        assert_allclose(world.bias_force(q, v), nle, rtol=0, atol=1e-11)


def test_contact_frame_position_matches_pinocchio(plant, rng):
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=1e-3)
    for _ in range(3):
        q = rng.uniform(-2.5, 2.5, 7)
        sig = world.signals(np.zeros(1), np.concatenate([q, np.zeros(7)])[None, :])
        assert_allclose(sig["p_ee"][0], _frame(plant, q)[0], rtol=0, atol=1e-12)


def test_free_motion_matches_pinocchio_aba(plant):
    """Zero torque from a tilted pose for 0.3 s: MuJoCo's RK4 vs RK4 on Pinocchio's ABA."""
    q0 = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.2, 0.5])
    p = RigidBodyPlant(plant.pin_model, q0=q0, v0=np.full(7, 0.2), name="panda")
    h, n = 1e-3, 300
    world = MujocoPandaWorld(p, None, contact_frame=FRAME, timestep=h, integrator="RK4")
    y = world.initial_state()
    rec = np.empty((n, 14))
    world.integrate(y, 0.0, np.zeros(7), h, n, rec)

    def f(t, yy, u):
        a = p.acceleration(yy[:7], yy[7:], np.zeros(0), u, t)
        return np.concatenate([yy[7:], a])

    ref = np.empty((n, 14))
    rk4_reference(f, y, 0.0, np.zeros(7), h, n, ref)
    assert np.max(np.abs(ref[-1, :7] - q0)) > 0.05  # it really moved
    assert_allclose(rec, ref, rtol=0, atol=1e-10)  # measured 7e-14


def _press(world, plant, table, push, *, steps, h, tangential=None, kv=3.0):
    """Hold the hand on the table: gravity compensation, a known force along -n plus an
    optional tangential force, joint damping kv; returns the final state and signals."""
    ft = np.zeros(3) if tangential is None else tangential
    y = world.initial_state()
    m = plant.pin_model
    d = m.createData()
    t = 0.0
    for _ in range(steps):
        q, v = y[:7], y[7:]
        _, J = _frame(plant, q)
        g = pin.computeGeneralizedGravity(m, d, q)
        tau = g + J.T @ (-push * table.normal + ft) - kv * v
        y = world.integrate(y, t, tau, h, 1)
        t += h
    return y, world.sample(t, y)


def test_static_contact_force_equals_push(plant):
    """Gravity compensation plus a 15 N downward push on the hand: at rest MuJoCo's contact force
    equals the push and the penetration is push / stiffness (the solref mapping)."""
    p0 = _home_tcp(plant)
    table = Table(point=p0, stiffness=2e4, damping=300.0)
    h = 1e-3
    world = MujocoPandaWorld(plant, table, contact_frame=FRAME, timestep=h)
    y, s = _press(world, plant, table, 15.0, steps=2500, h=h)
    assert np.max(np.abs(y[7:])) < 1e-3  # at rest
    assert_allclose(s["F_e"], -15.0 * table.normal, rtol=0, atol=0.02)
    assert_allclose(s["F_n"], [15.0], rtol=0, atol=0.02)
    pen = -table.normal @ (s["p_ee"] - table.point)
    assert_allclose(pen, 15.0 / 2e4, rtol=0.01, atol=0)


def test_tilted_table_force_and_tangential_damping(plant):
    """A tilted, frictional table: pressing along its normal, the force is along its normal;
    under a tangential push the hand slides with v_t = F_t / c_t (viscous tangential damping)."""
    p0 = _home_tcp(plant)
    nrm = np.array([0.2, 0.0, 1.0])
    table = Table(point=p0, normal=nrm, stiffness=3e4, damping=300.0, tangential_damping=200.0)
    h = 1e-3
    world = MujocoPandaWorld(plant, table, contact_frame=FRAME, timestep=h)
    n = table.normal
    e_t = np.array([0.0, 1.0, 0.0])
    _, s = _press(world, plant, table, 12.0, steps=1500, h=h)
    assert_allclose(s["F_e"], -12.0 * n, rtol=0, atol=0.05)
    # now push 4 N along the surface: steady sliding at 4 / 200 = 0.02 m/s (kv = 0 so the joint
    # damping does not take part); the normal force stays 12 N
    y2, s2 = _press(world, plant, table, 12.0, steps=400, h=h, tangential=4.0 * e_t, kv=0.0)
    _, J = _frame(plant, y2[:7])
    v_t = e_t @ (J @ y2[7:])
    assert_allclose(v_t, 4.0 / 200.0, rtol=0.05, atol=0)
    assert_allclose(s2["F_e"] @ e_t, 4.0, rtol=0.02, atol=0)
    assert_allclose(s2["F_n"], [12.0], rtol=0.01, atol=0)


def test_recorded_signals_use_cached_contact_forces(plant):
    """Every recorded state gets its own contact force; F_n is continuous along the record and
    equals the force at the final state returned by integrate."""
    p0 = _home_tcp(plant)
    table = Table(point=p0 + np.array([0.0, 0.0, 0.002]), stiffness=1e4, damping=100.0)
    h = 1e-3
    world = MujocoPandaWorld(plant, table, contact_frame=FRAME, timestep=h)
    y = world.initial_state()
    rec = np.empty((50, 14))
    q = plant.q0
    tau = world.bias_force(q, np.zeros(7))
    y = world.integrate(y, 0.0, tau, h, 50, rec)
    sig = world.signals(h * np.arange(1, 51), rec)
    assert sig["F_e"].shape == (50, 3) and sig["p_ee"].shape == (50, 3)
    pen = -(sig["p_ee"] - table.point) @ table.normal
    # the hand starts 2 mm inside the table: the spring pushes it out, F_n = K pen + D pen'
    assert sig["F_n"][0] > 10.0
    dpen = np.gradient(pen, h)
    expected = np.maximum(1e4 * pen + 100.0 * dpen, 0.0)
    assert_allclose(sig["F_n"][2:-2], expected[2:-2], rtol=0.05, atol=0.3)
    assert_allclose(world.sample(50 * h, y)["F_n"], sig["F_n"][-1:], rtol=0, atol=1e-12)


def _joint_tracking(plant, estimator):
    T = 1e-3
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=T / 2)
    ref = Sinusoid(plant.q0, 0.1, 2.0, np.pi / 2)  # starts at q0 with zero error, moves 0.1 rad
    model = plant.nominal_model(mass_scale=0.9, feedforward="gravity")  # 10 % wrong inertia and g
    man = TrackingManifold(JointTask(range(7), 7, unit="rad"), ref, 20.0, name="q")
    ctrl = SlidingModeController(model, [Level("joints", [man], Linear(200.0))],
                                 estimator=estimator, period=T, velocity_signal="v")
    traj = simulate(world, ctrl, [Sensor("q"), Sensor("v")], Timing(T, T / 2, 1.0))
    return traj, ref


def test_closed_loop_joint_tracking_on_mujoco(plant):
    """Joint tracking with the disturbance observer, the controller unchanged on MuJoCo: the
    error stays bounded and the observer removes the model error (eq. (7)): after 0.5 s it is
    more than 100 times smaller than without any estimate."""
    traj, ref = _joint_tracking(plant, DisturbanceObserver(300.0))
    e = traj.stack("e_q")
    assert np.all(np.isfinite(e)) and np.all(np.isfinite(traj.stack("tau")))
    assert np.max(np.abs(e)) < 3e-3
    late = traj.t > 0.5
    assert np.max(np.abs(e[late])) < 5e-5
    assert_allclose(traj.stack("q")[-1], ref(traj.t[-1]), rtol=0, atol=5e-5)
    traj0, _ = _joint_tracking(plant, NoEstimate())
    e0 = traj0.stack("e_q")
    assert np.max(np.abs(e0[late])) > 100 * np.max(np.abs(e[late]))


def test_bad_input_is_refused(plant):
    with pytest.raises(ParameterError, match="timestep"):
        MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=0.0)
    with pytest.raises(ParameterError, match="integrator"):
        MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=1e-3, integrator="leapfrog")
    with pytest.raises(KeyError, match="panda_hand"):
        MujocoPandaWorld(plant, None, contact_frame="hand", timestep=1e-3)
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=1e-3)
    y = world.initial_state()
    with pytest.raises(ParameterError, match="integration_step"):
        world.integrate(y, 0.0, np.zeros(7), 2e-3, 1)
    with pytest.raises(ModelError, match="no state derivative"):
        world.derivative(0.0, y, np.zeros(7))


def test_instability_is_reported_not_reset(plant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working folder
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=1e-3)
    y = world.initial_state()
    with pytest.raises(ModelError, match="unstable"):
        world.integrate(y, 0.0, np.full(7, 1e12), 1e-3, 20)


class _HalfSinePush:
    """A half-sine force on a frame (the same shape as the analytic world's Push)."""

    def __init__(self, frame, force, start, duration):
        self.frame = frame
        self.force = np.asarray(force, dtype=float)
        self.start = start
        self.duration = duration

    def value(self, t):
        s = (t - self.start) / self.duration
        return self.force * np.sin(np.pi * s) if 0.0 <= s < 1.0 else np.zeros(3)


def test_push_matches_pinocchio_with_external_force(plant):
    """A 20 N half-sine push on the hand link (another frame than the contact frame) under a
    hold-still torque: MuJoCo vs RK4 on Pinocchio's ABA with J^T F added."""
    push = _HalfSinePush("panda_link7", [0.0, 20.0, -10.0], 0.02, 0.1)
    h, n = 2e-4, 750
    world = MujocoPandaWorld(plant, None, contact_frame=FRAME, timestep=h, push=push)
    y = world.initial_state()
    u = world.bias_force(plant.q0, np.zeros(7))  # holds the arm still until the push
    rec = np.empty((n, 14))
    world.integrate(y, 0.0, u, h, n, rec)
    fid = plant.frame_id("panda_link7")

    def f(t, yy, uu):
        _, _, Jp = plant.frame_state(yy[:7], yy[7:], fid)
        tau = uu + Jp.T @ push.value(t)
        return np.concatenate([yy[7:], plant.acceleration(yy[:7], yy[7:], np.zeros(0), tau, t)])

    ref = np.empty((n, 14))
    rk4_reference(f, y, 0.0, u, h, n, ref)
    moved = np.max(np.abs(ref[-1, :7] - plant.q0))
    assert moved > 0.02
    # semi-implicit Euler vs RK4, the force held per step: O(h) apart (measured 1e-4 of the
    # motion at h = 2e-4 s, half that at h = 1e-4 s)
    assert_allclose(rec[:, :7], ref[:, :7], rtol=0, atol=3e-4 * moved)
    sig = world.signals(h * np.arange(1, n + 1), rec)
    assert_allclose(sig["F_push"][250], push.value(251 * h), rtol=1e-12, atol=0)


def test_panda_contact_same_controller_on_both_backends():
    """The panda-contact scenario (shortened) on the analytic spring-damper table and on MuJoCo's
    contact: the normal force tracks its reference on both, and the two runs agree closely (the
    solref mapping realizes the same stiffness and damping)."""
    import warnings

    from slidingmodes.errors import RankLossWarning
    from slidingmodes.experiment.files import load_builtin as get

    sc = get("panda-contact")
    short = {"duration": 2.4, "slide_start": 1.7, "slide_duration": 0.6, "slide_length": 0.03}
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)  # the structural posture rank loss
        for backend in ("analytic", "mujoco"):
            runs[backend] = sc.run({**short, "backend": backend})
    for res in runs.values():
        m = res.metrics
        assert m["fault_samples"] == 0 and m["saturated_samples"] == 0
        assert m["force_error_rms_relative"] < 0.02
        assert m["tangential_error_max"] < 1e-3
    a, b = runs["analytic"].trajectory, runs["mujoco"].trajectory
    inc = a["contact_contact"] > 0.5
    assert inc.any() and np.array_equal(inc, b["contact_contact"] > 0.5)
    assert_allclose(b["F_n"][inc], a["F_n"][inc], rtol=0, atol=0.1)
    assert_allclose(b.stack("p_ee"), a.stack("p_ee"), rtol=0, atol=1e-5)
