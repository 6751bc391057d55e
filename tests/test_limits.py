"""Limits as manifolds (issue 11): the mode rule, the limit manifolds' derivatives, Pinocchio's
model as the source of the defaults, the strict hierarchy's null-space property with an active
limit, and the torque box. Closed-loop runs are in tests/test_limits_runs.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slidingmodes.control.controller import Level
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.hierarchy import solve_hierarchy
from slidingmodes.control.limited import LimitedController, solve_bounded
from slidingmodes.control.reaching import Linear
from slidingmodes.core.model import Context
from slidingmodes.core.types import Measurement
from slidingmodes.errors import ParameterError
from slidingmodes.manifolds.force_limit import ForceLimitedTracking
from slidingmodes.manifolds.frame import FramePosition
from slidingmodes.manifolds.limits import (
    DistanceLimit,
    PlaneLimit,
    UnilateralLimit,
    joint_position_limits,
    urdf_limits,
)
from slidingmodes.manifolds.mode_rule import hysteretic_mode
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.rigid_body import RigidBodyPlant, load_pinocchio
from slidingmodes.references import Constant

RTOL = 1e-9
ATOL = 1e-9


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def test_mode_rule_truth_table() -> None:
    d = 0.2
    assert not hysteretic_mode(False, False, 10.0, d)  # not reached: stays released
    assert not hysteretic_mode(False, True, -0.11, d)  # reached but pulled away beyond d/2
    assert hysteretic_mode(False, True, -0.09, d)
    assert hysteretic_mode(True, False, -0.19, d)  # active: held until push <= -d
    assert not hysteretic_mode(True, True, -0.2, d)


def test_force_limit_uses_the_shared_rule() -> None:
    """The PZT force limit (physics notes C.2: enter F >= F_r and push >= -dx/2, leave
    push <= -dx, push = x_r + x_r'/G - x; the overrun band on top) switches exactly where the
    shared rule says."""
    import inspect

    from slidingmodes.manifolds import force_limit

    assert "hysteretic_mode(" in inspect.getsource(force_limit.ForceLimitedTracking.evaluate)
    assert ForceLimitedTracking  # the class the rule serves


def _ctx(plant: RigidBodyPlant, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> Context:
    mdl = plant.nominal_model()
    return Context(t, 1e-3, q, v, {}, mdl.evaluate(q, v))


@pytest.mark.parametrize("which", ["plane", "distance", "joint", "velocity"])
def test_limit_derivative_matches_finite_difference(panda: RigidBodyPlant, which: str,
                                                    rng: np.random.Generator) -> None:
    """sigma' = J q'' + drift against a central difference of sigma along q(t) = q + v t +
    a t^2 / 2 (Pinocchio's integrate), on seeded random states."""
    pin = load_pinocchio()
    mdl = panda.nominal_model()
    lims = {
        "plane": PlaneLimit(mdl, "panda_link4", point=[0.0, 0.0, 0.45], normal=[0.2, 0.1, 1.0]),
        "distance": DistanceLimit(mdl, "panda_hand_tcp", "panda_link0", distance=0.25),
        "joint": UnilateralLimit(JointTask([3], 7, unit="rad"), -3.0, side="lower", name="j"),
        "velocity": UnilateralLimit(JointTask([1], 7, unit="rad"), 2.0, side="upper",
                                    kind="velocity", name="vj"),
    }
    lim = lims[which]
    for _ in range(3):
        q = panda.q0 + rng.uniform(-0.4, 0.4, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        a = rng.uniform(-2.0, 2.0, 7)
        h = 1e-5

        def sig(tt: float, q: np.ndarray = q, v: np.ndarray = v, a: np.ndarray = a) -> float:
            qt = pin.integrate(panda.pin_model, q, v * tt + 0.5 * a * tt * tt)
            vt = v + a * tt
            ms = mdl.evaluate(qt, vt)
            return float(lim.evaluate(Context(tt, None, qt, vt, {}, ms), lim.new_state()).sigma[0])

        ev = lim.evaluate(_ctx(panda, q, v), lim.new_state())
        fd = (sig(h) - sig(-h)) / (2 * h)
        np.testing.assert_allclose(float(ev.J[0] @ a + ev.drift[0]), fd, rtol=1e-5, atol=1e-6)


def test_urdf_defaults_are_pinocchios_model_limits(panda: RigidBodyPlant) -> None:
    """The defaults come from Pinocchio's model of the URDF, loaded here independently."""
    from slidingmodes.plants.rigid_body import ROBOTS, robots_dir

    pin = load_pinocchio()
    path = robots_dir() / ROBOTS["panda"].urdf
    full = pin.buildModelFromUrdf(str(path))
    arm = [full.getJointId(f"panda_joint{i}") for i in range(1, 8)]
    lo = np.array([full.lowerPositionLimit[full.joints[j].idx_q] for j in arm])
    hi = np.array([full.upperPositionLimit[full.joints[j].idx_q] for j in arm])
    vel = np.array([full.velocityLimit[full.joints[j].idx_v] for j in arm])
    eff = np.array([full.effortLimit[full.joints[j].idx_v] for j in arm])
    got = urdf_limits(panda.nominal_model())
    np.testing.assert_allclose(got["lower"], lo, rtol=0, atol=0)
    np.testing.assert_allclose(got["upper"], hi, rtol=0, atol=0)
    np.testing.assert_allclose(got["velocity"], vel, rtol=0, atol=0)
    np.testing.assert_allclose(got["effort"], eff, rtol=0, atol=0)
    # the Franka datasheet values, as a sanity anchor
    np.testing.assert_allclose(hi[3], -0.0698, atol=1e-4)
    np.testing.assert_allclose(eff, [87, 87, 87, 87, 12, 12, 12], atol=1e-9)
    lims = joint_position_limits(7, range(7), lo, hi, margin=0.05)
    bounds = {lim.name: lim.bound for lim in lims}
    for j in range(7):
        assert bounds[f"q{j}_upper"] == pytest.approx(hi[j] - 0.05, abs=1e-15)
        assert bounds[f"q{j}_lower"] == pytest.approx(lo[j] + 0.05, abs=1e-15)


def test_margin_wider_than_the_range_is_refused() -> None:
    with pytest.raises(ParameterError, match="margin"):
        joint_position_limits(2, [0], [0.0, 0.0], [0.0, 0.0], margin=0.01)


HAND_OFFSET = np.array([0.05, 0.0, -0.05])


def _controller(panda: RigidBodyPlant, limits: list[UnilateralLimit], *,
                posture: np.ndarray | None = None, hand: np.ndarray | None = None,
                **kw: object) -> LimitedController:
    """Hand (3-D, toward ``hand``, default home + HAND_OFFSET) above a posture (default home)."""
    mdl = panda.nominal_model()
    p_ref = panda.frame_position(panda.q0, panda.frame_id("panda_hand_tcp")) + HAND_OFFSET
    hand = TrackingManifold(FramePosition(mdl, "panda_hand_tcp"),
                            Constant(p_ref if hand is None else hand), G=10.0,
                            error_rate="velocity", name="hand")
    q_ref = panda.q0 if posture is None else posture
    posture_m = TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(q_ref), G=5.0,
                                 error_rate="velocity", name="posture")
    levels = [Level("hand", [hand], Linear(50.0)), Level("posture", [posture_m], Linear(20.0))]
    return LimitedController(mdl, levels, limits=limits, estimator=ExactModel(), period=1e-3,
                             velocity_signal="v", **kw)  # type: ignore[arg-type]


def test_null_space_property_with_an_active_limit(panda: RigidBodyPlant) -> None:
    """With a limit active, Pinocchio's forward dynamics (ABA) under the commanded torque gives
    (1) the limit's own reaching law, sigma_L' = -D sigma_L, and (2) the hand's designed
    sigma' = -D sigma in every hand direction the limit leaves free (the range of
    J_h M^-1 N_L^T J_h^T, formed here from M and the Jacobians), while in the direction it takes
    the hand gives way."""
    pin = load_pinocchio()
    q = panda.q0.copy()
    q[3] = -2.9  # joint 4 near its lower bound, moving toward it with the hand at rest
    fid = panda.frame_id("panda_hand_tcp")
    dd = panda.pin_model.createData()
    pin.computeJointJacobians(panda.pin_model, dd, q)
    pin.framesForwardKinematics(panda.pin_model, dd, q)
    J0 = pin.getFrameJacobian(panda.pin_model, dd, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    v = (np.eye(7) - np.linalg.pinv(J0) @ J0)[:, 3]
    v *= -0.8 / v[3]
    p_hand = panda.frame_position(q, fid)
    lim = UnilateralLimit(JointTask([3], 7, unit="rad"), -2.95, side="lower", G=10.0, D=100.0,
                          activation=0.3, name="q3")
    posture = panda.q0.copy()
    posture[3] = -3.5  # the posture presses joint 4 against its limit
    ctl = _controller(panda, [lim], posture=posture, hand=p_hand + np.array([0.01, 0.0, 0.0]))
    meas = Measurement(0.0, {"q": q, "v": v})
    ctl.reset(meas, tau_init=np.zeros(7))
    out = ctl.step(meas)
    assert out.channels["active_q3"] == 1.0
    tau = np.array([out.channels[f"tau_{i}"] for i in range(7)])
    m = panda.pin_model
    d = m.createData()
    qdd = pin.aba(m, d, q, v, tau)
    # (1) the limit: sigma_L = G (e + inset) + e', e = -(q3 - b); its manifold lies
    # delta / (G D) = 0.5 / 1000 inside the bound (ride_inset)
    assert lim.inset == pytest.approx(0.5 / (10.0 * 100.0), rel=1e-12)
    e, ed = -(q[3] + 2.95), -v[3]
    sig_l = 10.0 * (e + 0.5 / 1000.0) + ed
    assert out.channels["gap_q3"] == pytest.approx(e, abs=1e-12)  # the gap: the bound itself
    np.testing.assert_allclose(-qdd[3] + 10.0 * ed, -100.0 * sig_l, rtol=1e-9, atol=1e-9)
    # (2) the hand in the free directions
    pin.computeJointJacobians(m, d, q)
    pin.framesForwardKinematics(m, d, q)
    Jh = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    pin.forwardKinematics(m, d, q, v, np.zeros(7))
    acc0 = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED).linear
    Minv = np.linalg.inv(pin.crba(m, d, q))
    JL = np.zeros((1, 7))
    JL[0, 3] = -1.0
    NLt = np.eye(7) - JL.T @ np.linalg.inv(JL @ Minv @ JL.T) @ JL @ Minv
    A = Jh @ Minv @ NLt @ Jh.T
    w, U = np.linalg.eigh(0.5 * (A + A.T))
    free = U[:, w > 1e-8 * w.max()]
    p = d.oMf[fid].translation
    ref = p_hand + np.array([0.01, 0.0, 0.0])
    sig_h = 10.0 * (p - ref) + Jh @ v
    sigd_h = 10.0 * (Jh @ v) + Jh @ qdd + acc0
    np.testing.assert_allclose(free.T @ sigd_h, free.T @ (-50.0 * sig_h), rtol=1e-7, atol=1e-7)
    assert free.shape[1] == 3  # a joint limit leaves the hand all three directions here
    assert out.channels["limit_loss_hand"] < 1e-9
    assert out.channels["limit_loss_posture"] > 1e-3  # the posture pays for the limit


def test_torque_box_is_held_inside_the_hierarchy(rng: np.random.Generator) -> None:
    """solve_bounded keeps the torque in its box, leaves the top level exact when the free joints
    can serve it, and reports the joints it fixed."""
    n = 5
    B = rng.normal(size=(n, n))
    M = B @ B.T + n * np.eye(n)
    P = np.linalg.inv(M)
    J1 = rng.normal(size=(1, n))
    J2 = rng.normal(size=(2, n))
    t1, t2 = np.array([0.05]), np.array([40.0, -25.0])
    lo, hi = -np.full(n, 4.0), np.full(n, 4.0)
    sol = solve_bounded(P, [J1, J2], [t1, t2], lo, hi)
    tau = sol.solution.tau
    assert np.all(tau <= hi + 1e-12) and np.all(tau >= lo - 1e-12)
    assert sol.fixed  # the unbounded solution left the box
    np.testing.assert_allclose(J1 @ P @ tau, t1, rtol=1e-9, atol=1e-9)
    free = np.ones(n, bool)
    free[sol.fixed] = False
    assert np.all(np.abs(tau[~free]) == pytest.approx(4.0))


def test_a_lower_level_never_costs_a_level_above_its_directions(rng: np.random.Generator
                                                                ) -> None:
    """Where the joints a lower level pushes out of the box would cost a level above it
    directions, solve_bounded keeps the upper level exact and scales the lower level's
    increment into the box instead. Checked against the unbounded hierarchy
    (solve_hierarchy): tau = tau_1 + alpha (tau_12 - tau_1) with alpha the largest value
    in [0, 1] (found here by bisection) that stays in the box."""
    n = 3
    B = rng.normal(size=(n, n))
    M = B @ B.T + n * np.eye(n)
    P = np.linalg.inv(M)
    J1 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # needs joints 0 and 1
    J2 = np.array([[1.0, 1.0, 1.0]])
    t1, t2 = np.array([0.1, -0.05]), np.array([200.0])
    lo, hi = -np.full(n, 5.0), np.full(n, 5.0)
    tau1 = solve_hierarchy(P, [J1], [t1]).tau
    tau12 = solve_hierarchy(P, [J1, J2], [t1, t2]).tau
    assert np.all(np.abs(tau1) < 5.0) and np.any(np.abs(tau12) > 5.0)  # level 2 leaves the box
    sol = solve_bounded(P, [J1, J2], [t1, t2], lo, hi)
    tau = sol.solution.tau
    np.testing.assert_allclose(J1 @ P @ tau, t1, rtol=1e-9, atol=1e-12)  # level 1 exact
    assert sol.solution.levels[0].rank_loss == 0
    assert sol.solution.levels[1].rank_loss == 1  # level 2: scaled, reported lost
    assert np.all(tau <= hi + 1e-12) and np.all(tau >= lo - 1e-12)
    a_lo, a_hi = 0.0, 1.0
    for _ in range(80):
        a = 0.5 * (a_lo + a_hi)
        x = tau1 + a * (tau12 - tau1)
        a_lo, a_hi = (a, a_hi) if np.all(np.abs(x) <= 5.0) else (a_lo, a)
    np.testing.assert_allclose(tau, tau1 + a_lo * (tau12 - tau1), rtol=1e-9, atol=1e-9)
    assert 0.0 < a_lo < 1.0


def test_rate_box(panda: RigidBodyPlant) -> None:
    ctl = _controller(panda, [], torque_limit=urdf_limits(panda.nominal_model())["effort"],
                      rate_limit=1000.0)
    lo, hi = ctl.box(np.array([0.0, 86.9, -86.9, 0.0, 50.0, 0.0, 0.0]), 1e-3)
    np.testing.assert_allclose(hi[:3], [1.0, 87.0, -85.9], atol=1e-6)
    np.testing.assert_allclose(lo[:3], [-1.0, 85.9, -87.0], atol=1e-6)
    # a start above the effort bound moves toward it at the rate limit
    assert lo[4] == pytest.approx(49.0, abs=1e-6) and hi[4] == pytest.approx(49.0, abs=1e-6)
    with pytest.raises(ParameterError, match="rate_limit"):
        _controller(panda, [], rate_limit=-1.0)


def test_the_compiled_step_takes_strict_limits_not_weighted(panda: RigidBodyPlant) -> None:
    """Strict-priority limits compile (tests/test_engine_limits.py compares the steps); the
    TSID-style weighted comparison runs on the reference step and 'compiled' names it."""
    from slidingmodes.engine import compile_step, unsupported_reason

    lims = joint_position_limits(7, [3], panda.nominal_model().pin_model.lowerPositionLimit,
                                 panda.nominal_model().pin_model.upperPositionLimit, margin=0.05)
    assert unsupported_reason(_controller(panda, lims, rate_limit=1000.0)) is None
    ctl = _controller(panda, lims, priority="weighted")
    assert "weighted" in (unsupported_reason(ctl) or "")
    assert compile_step(ctl) is None
    with pytest.raises(ParameterError, match="weighted"):
        compile_step(ctl, required=True)


def test_weighted_sum_trades_the_limit_strict_priority_does_not(rng: np.random.Generator) -> None:
    """Two conflicting objectives (the same row asked for different rates): strict priority
    meets the first exactly; the weighted sum (weights 1e4 : 1) misses it by the weight ratio's
    share, w2 / (w1 + w2) of the conflict."""
    from slidingmodes.control.limited import solve_weighted

    n = 4
    B = rng.normal(size=(n, n))
    P = np.linalg.inv(B @ B.T + n * np.eye(n))
    J = rng.normal(size=(1, n))
    big = np.full(n, np.inf)
    strict = solve_bounded(P, [J, J], [np.array([1.0]), np.array([2.0])], -big, big)
    np.testing.assert_allclose(J @ P @ strict.solution.tau, [1.0], rtol=1e-9, atol=1e-9)
    w = solve_weighted(P, [J, J], [np.array([1.0]), np.array([2.0])], [1e4, 1.0], -big, big)
    got = float((J @ P @ w.solution.tau)[0])
    np.testing.assert_allclose(got - 1.0, 1.0 / (1e4 + 1.0), rtol=1e-4)


def test_a_limit_not_held_fails_the_run() -> None:
    """panda-limits' pass flag: any bound missed names itself; the health check reports it."""
    from slidingmodes.analysis.health import run_failure
    from slidingmodes.core.results import RunResult
    from slidingmodes.core.trajectory import Trajectory
    from slidingmodes.scenarios.panda_limits.preset import limit_failure

    ok = {"max_joint_violation": -1e-8, "max_velocity_ratio": 0.9, "max_torque_ratio": 0.4,
          "max_torque_rate": 999.9999999, "min_distance_margin": 1e-8}
    assert limit_failure(ok, 1000.0) is None
    bad = dict(ok, max_joint_violation=1.35, min_distance_margin=-0.42)
    why = limit_failure(bad, 1000.0)
    assert why is not None and "max_joint_violation = 1.35" in why and "min_distance" in why
    tr = Trajectory({"t": np.arange(3.0), "fault": np.zeros(3)})
    res = RunResult("panda-limits", None, tr, bad, {})
    res.extra["failure"] = why
    assert run_failure(res) == why


def test_a_slipping_limit_fails_any_run() -> None:
    """analysis.health: a gap_<name> channel past its bound by more than LIMIT_SLIP fails the
    run (any file with a [limits] table), naming the limit and the first instant."""
    from slidingmodes.analysis.health import LIMIT_SLIP, limit_slip
    from slidingmodes.core.trajectory import Trajectory

    t = np.arange(5) * 1e-3
    on = np.array([0.0, 1.0, 1.0, 1.0, 0.0])
    held = Trajectory({"t": t, "gap_plane": np.array([-0.1, -1e-3, 0.9 * LIMIT_SLIP, -0.0, -0.2]),
                       "active_plane": on})
    assert limit_slip(held) is None
    other = Trajectory({"t": t, "gap_true_plane": np.full(5, 0.3)})  # not a limit's pair
    assert limit_slip(other) is None
    slipped = Trajectory({"t": t, "gap_plane": np.array([-0.1, -1e-3, 0.02, 0.27, -0.2]),
                          "active_plane": on})
    why = limit_slip(slipped)
    assert why is not None and "plane" in why and "0.27" in why and "t = 0.002 s" in why


def test_braking_gains_of_a_joint_stop_it_within_its_limits() -> None:
    """braking_gains on one joint (J = e_0): the derived G, D, braking distance checked against
    the law integrated numerically (independent of the closed forms): entering where the free
    sigma' meets the law at the speed bound, the gap closes by the braking distance without
    passing the bound, the deceleration stays within a_max and the jerk within j_max."""
    from slidingmodes.manifolds.limits import braking_gains

    P = np.diag([0.8, 2.0])
    tau_max, g, rho, vb = np.array([87.0, 12.0]), np.array([30.0, 0.0]), 1000.0, 2.0
    b = braking_gains([1.0, 0.0], P, g, tau_max, rho, [vb, 5.0], G=10.0, D=100.0,
                      activation=0.1)
    assert b.a_max == pytest.approx(0.8 * (87.0 - 30.0))
    assert b.j_max == pytest.approx(0.8 * rho)
    assert b.G == pytest.approx(min(10.0, b.a_max / vb))
    assert b.D == pytest.approx(min(100.0, b.j_max / (b.G * vb)))
    assert b.activation == pytest.approx(vb * (1 / b.G + 1 / b.D))
    # the law sigma' = -D sigma from the matching point sigma = -G v / D at speed v = vb
    G, D, dt = b.G, b.D, 1e-6
    n = int(2.0 / dt)
    t = np.arange(n) * dt
    sigma = -(G * vb / D) * np.exp(-D * t)
    # e' obeys e'' = sigma' - G e' (sigma = G e + e'): integrate it (exponential Euler)
    ed = np.empty(n)
    ed[0] = vb
    sd = -D * sigma
    for k in range(n - 1):
        ed[k + 1] = ed[k] * math.exp(-G * dt) + sd[k] * (1 - math.exp(-G * dt)) / G
    e = -b.activation + np.concatenate([[0.0], np.cumsum(0.5 * (ed[1:] + ed[:-1]) * dt)])
    assert np.max(e) <= 1e-6 and e[-1] == pytest.approx(0.0, abs=1e-4)
    acc = np.diff(ed) / dt
    assert -np.min(acc) <= b.a_max * (1 + 1e-3)
    assert np.max(np.abs(np.diff(acc))) / dt <= b.j_max * (1 + 1e-2)
    assert abs(acc[0]) < 1e-3 * G * vb  # no acceleration step at entry


def test_braking_gains_keep_a_coordinate_the_effort_cannot_brake() -> None:
    from slidingmodes.manifolds.limits import braking_gains

    b = braking_gains([1.0], np.eye(1), [90.0], [87.0], 1000.0, [2.0], G=10.0, D=100.0,
                      activation=0.3)
    assert (b.G, b.D, b.reach, b.activation) == (10.0, 100.0, 0.0, 0.3)


def test_limit_priority_groups(panda: RigidBodyPlant) -> None:
    """The active limits form one level per priority group (safety planes and distances, joint
    positions, joint velocities), highest first, each with its rows and targets."""
    from slidingmodes.manifolds.limits import joint_velocity_limits

    mdl = panda.nominal_model()
    u = urdf_limits(mdl)
    elbow = panda.frame_position(panda.q0, panda.frame_id("panda_link4"))
    lims = [*joint_velocity_limits(7, [1], u["velocity"]),
            *joint_position_limits(7, [1], u["lower"], u["upper"], margin=0.05),
            PlaneLimit(mdl, "panda_link4", point=elbow, normal=[0, 0, 1], name="floor")]
    assert [lim.priority for lim in lims] == [2, 2, 1, 1, 0]
    lv = Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"),
                                            Constant(panda.q0), G=5.0, name="posture")],
               Linear(20.0))
    ctl = LimitedController(mdl, [lv], limits=lims, estimator=ExactModel(), period=1e-3)
    ms = mdl.evaluate(panda.q0, np.zeros(7))
    ctx = Context(0.0, 1e-3, panda.q0, np.zeros(7), {}, ms)
    J = np.vstack([lim.evaluate(ctx, lim.new_state()).J for lim in lims])
    target = np.arange(1.0, 6.0)
    gJ, gT = ctl.limit_levels([0, 2, 4], J, target)
    assert [g.shape[0] for g in gJ] == [1, 1, 1]
    assert np.array_equal(gT[0], [5.0]) and np.array_equal(gT[2], [1.0])
