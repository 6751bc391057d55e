"""The compiled step of a LimitedController (engine/limited.py) against the reference step
(LimitedController.step, the definition): limits as unilateral manifolds on top of the hierarchy,
the shared hysteretic mode rule, and the torque box (effort and rate limits) inside the hierarchy.

The two controllers share every part and see the same measurements: a Panda state swept back and
forth across its joint bounds, velocity bounds, an elbow plane and a hand-base distance, so that
limits activate and release and the torque box fixes joints. Every channel (gaps, active flags,
n_limits_active, n_torque_bound, limit_loss_*, rank losses, commands) is compared sample by sample
(tests/test_engine_step.assert_same), the switching instants included; and at every switching
instant the compiled command's rate is checked against the rate limit itself (independent of
the reference). A closed-loop panda-limits run through the limits is compared as well.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level
from slidingmodes.control.estimators import DisturbanceObserver, ExactModel, NoEstimate
from slidingmodes.control.limited import LimitedController
from slidingmodes.control.reaching import Linear
from slidingmodes.core.types import Measurement
from slidingmodes.engine import CompiledController, compile_step
from slidingmodes.errors import RankLossWarning
from slidingmodes.manifolds.frame import FramePosition
from slidingmodes.manifolds.limits import (
    DistanceLimit,
    PlaneLimit,
    joint_position_limits,
    joint_velocity_limits,
    urdf_limits,
)
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.references import Constant
from test_engine_step import assert_same

pytest.importorskip("pinocchio")

T = 1e-3
RATE = 1000.0


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def limited_pair(panda: RigidBodyPlant, estimator: Any, **kw: Any) -> tuple[Any, Any]:
    """Reference and compiled LimitedController (hand above posture, every kind of limit)."""
    mdl = panda.nominal_model()
    u = urdf_limits(mdl)
    p0 = panda.frame_position(panda.q0, panda.frame_id("panda_hand_tcp"))
    elbow = panda.frame_position(panda.q0, panda.frame_id("panda_link4"))
    lims = [*joint_position_limits(7, range(7), u["lower"], u["upper"], margin=0.05,
                                   activation=0.3),
            *joint_velocity_limits(7, range(7), u["velocity"], scale=0.3),
            PlaneLimit(mdl, "panda_link4", point=elbow - [0.0, 0.0, 0.05], normal=[0, 0, 1],
                       name="elbow_floor"),
            DistanceLimit(mdl, "panda_hand_tcp", "panda_link0", distance=0.45, name="hand_base")]
    levels = [Level("hand", [TrackingManifold(FramePosition(mdl, "panda_hand_tcp"),
                                              Constant(p0 + np.array([0.05, 0.0, 0.0])), G=10.0,
                                              name="hand")], Linear(50.0)),
              Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"),
                                                 Constant(panda.q0), G=5.0, name="posture")],
                    Linear(20.0))]
    args: dict[str, Any] = dict(limits=lims, torque_limit=u["effort"], estimator=estimator,
                                period=T, velocity_signal="v")
    args.update(kw)
    ref = LimitedController(mdl, levels, engine="reference", **args)
    fast = CompiledController(LimitedController(mdl, levels, engine="compiled", **args))
    return ref, fast


def sweep(panda: RigidBodyPlant, n: int, rng: np.random.Generator) -> list[Measurement]:
    """States swept across the joint bounds (joint 3 and 5 past theirs) with velocities up to
    about twice the scaled velocity bounds, plus small noise: limits enter and leave."""
    t = np.arange(n) * T
    w = 2 * math.pi * 4.0
    amp = np.array([0.4, 0.6, 0.4, 1.6, 0.4, 1.4, 0.5])
    ph = rng.uniform(0, 2 * math.pi, 7)
    q = panda.q0 + amp * np.sin(w * t[:, None] + ph)
    v = amp * w * np.cos(w * t[:, None] + ph) * 0.1
    q = q + 1e-3 * rng.standard_normal(q.shape)
    return [Measurement(float(tk), {"q": qk, "v": vk}) for tk, qk, vk in zip(t, q, v)]


def run(ref: Any, fast: Any, meas: list[Measurement], tau0: Any) -> list[tuple[Any, Any]]:
    ref.reset(meas[0], tau0)
    fast.reset(meas[0], tau0)
    assert fast.fast is not None  # the compiled step runs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        return [(ref.step(m), fast.step(m)) for m in meas]


def switches(outs: list[tuple[Any, Any]]) -> np.ndarray:
    keys = [k for k in outs[0][1].channels if k.startswith("active_")]
    flags = np.array([[b.channels[k] for k in keys] for _, b in outs])
    return np.flatnonzero(np.any(np.diff(flags, axis=0) != 0, axis=1)) + 1


@pytest.mark.parametrize("estimator", [DisturbanceObserver(math.inf), ExactModel(),
                                       NoEstimate()], ids=["dob", "exact", "none"])
def test_limited_step_matches_the_reference(panda: RigidBodyPlant, estimator: Any,
                                            rng: np.random.Generator,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    from slidingmodes.control import limited as lim_mod

    scaled = []  # the reference's calls of the scaled path (a level kept out of the box)
    orig = lim_mod._scaled
    monkeypatch.setattr(lim_mod, "_scaled", lambda *a: scaled.append(1) or orig(*a))
    ref, fast = limited_pair(panda, estimator, rate_limit=RATE)
    meas = sweep(panda, 240, rng)
    tau0 = panda.nominal_model().evaluate(panda.q0, np.zeros(7)).n
    outs = run(ref, fast, meas, tau0)
    assert_same(outs)
    if not isinstance(estimator, DisturbanceObserver):  # (this sweep's dob run: no such step)
        assert scaled  # the compiled step took the scaled path where the reference did
    ks = switches(outs)
    ch = [b.channels for _, b in outs]
    ups = sum(1 for k in ks for key in ch[k] if key.startswith("active_")
              and ch[k][key] > ch[k - 1][key])
    downs = sum(1 for k in ks for key in ch[k] if key.startswith("active_")
                and ch[k][key] < ch[k - 1][key])
    assert ups >= 5 and downs >= 5  # limits entered and left during the sweep
    assert max(c["n_limits_active"] for c in ch) >= 2
    assert any(c["n_torque_bound"] > 0 for c in ch)  # the box fixed joints
    # the switching instants: the compiled command moves by at most rho T (the rate limit)
    tau = np.array([[c[f"tau_{j}"] for j in range(7)] for c in ch])
    rate = np.abs(np.diff(np.vstack([tau0, tau]), axis=0)) / T
    assert np.max(rate[ks]) <= RATE * (1 + 1e-9)
    assert np.max(rate) <= RATE * (1 + 1e-9)


def test_limited_step_without_rate_or_torque_limit(panda: RigidBodyPlant,
                                                   rng: np.random.Generator) -> None:
    """No box at all: the limits alone (the fast path and the limit level on top)."""
    mdl = panda.nominal_model()
    ref, fast = limited_pair(panda, ExactModel(), torque_limit=None)
    outs = run(ref, fast, sweep(panda, 120, rng), mdl.evaluate(panda.q0, np.zeros(7)).n)
    assert_same(outs)
    assert all(b.channels["n_torque_bound"] == 0 for _, b in outs)
    assert max(b.channels["n_limits_active"] for _, b in outs) >= 1


@pytest.mark.slow
def test_panda_limits_closed_loop_same_trajectory() -> None:
    """panda-limits through its first activation (path_scale 2: the elbow plane at t = 2.144 s),
    reference step and compiled step, in closed loop (about 20 s: the reference step)."""
    from slidingmodes.engine.simulate import simulate
    from slidingmodes.experiment.files import load_builtin

    sc = load_builtin("panda-limits")
    trajs = []
    for engine in ("reference", "auto"):
        parts = sc.build({"duration": DURATION, "path_scale": 2.0})
        parts.controller.engine = engine
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RankLossWarning)
            trajs.append(simulate(parts.world, parts.controller, parts.sensors, parts.timing,
                                  tau_init=parts.tau_init))
        assert compile_step(parts.controller) is not None
    a, b = trajs
    assert list(a) == list(b)
    for key in a:
        x, y = a[key], b[key]
        assert_allclose(y, x, rtol=1e-9, atol=1e-9 * float(np.max(np.abs(x))) + 1e-12,
                        err_msg=key)
    assert max(np.max(a[k]) for k in a if k.startswith("active_")) == 1.0


DURATION = 2.3


def test_panda_limits_path_scale_1_5_holds_the_velocity_limit() -> None:
    """panda-limits at path_scale 1.5, compiled, through joint 0's velocity limit (t = 3.47 s)
    and the instants after it where the run used to diverge (to t = 4.1 s): the velocity limits
    enter within the margin the effort and rate limits need (``velocity_activation``), so every
    joint stays within its URDF velocity and position limits (true state). Before that margin:
    |v|/v_max reached 4.32 and joint positions passed their limits by 0.037 rad."""
    from slidingmodes.engine.simulate import simulate
    from slidingmodes.experiment.files import load_builtin

    parts = load_builtin("panda-limits").build({"duration": 4.1, "path_scale": 1.5,
                                                "compare_limits_off": False})
    assert compile_step(parts.controller) is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        tr = simulate(parts.world, parts.controller, parts.sensors, parts.timing,
                      tau_init=parts.tau_init)
    pm: Any = parts.controller.model.pin_model
    q = np.stack([tr[f"q_{j}"] for j in range(7)], 1)
    v = np.stack([tr[f"v_{j}"] for j in range(7)], 1)
    tau = np.stack([tr[f"tau_{j}"] for j in range(7)], 1)
    margin = 0.05
    lo, hi = np.asarray(pm.lowerPositionLimit) + margin, np.asarray(pm.upperPositionLimit) - margin
    assert np.max(np.abs(v) / np.asarray(pm.velocityLimit)) <= 1.0
    assert np.max(np.maximum(q - hi, lo - q)) <= 0.0
    assert np.max(np.abs(tau) / np.asarray(pm.effortLimit)) <= 1.0
    assert np.max(np.abs(np.diff(tau, axis=0))) / 1e-3 <= 1000.0 + 1e-6
    assert np.max(tr["active_v0_upper"]) == 1.0


def test_panda_limits_path_scale_1_5_holds_the_position_limits() -> None:
    """panda-limits at path_scale 1.5, compiled, the whole 8.5 s: past t = 3.742 s (where the
    elbow floor was passed by 7.3 mm when joint 0 reached its upper limit at its velocity
    limit) and t = 7.745 s (joint 3 passed its lower limit by 3.1e-4 rad). The position limits
    brake along the curve the effort, rate and velocity limits allow (``braking_gains``) and
    the planes and distances are held above the joint limits (priority groups): every joint
    limit, the elbow floor and the hand-base distance hold on the true state, with the
    velocity, torque and rate bounds (the preset's metrics)."""
    from slidingmodes.experiment.files import load_builtin

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        res = load_builtin("panda-limits").run({"path_scale": 1.5, "compare_limits_off": False})
    m = res.metrics
    assert m["max_joint_violation"] <= 0.0
    assert m["min_distance_margin"] >= 0.0
    assert m["max_velocity_ratio"] <= 1.0 and m["max_torque_ratio"] <= 1.0
    assert m["max_torque_rate"] <= RATE + 1e-6
    tr = res.trajectory
    assert float(tr.t[-1]) >= 8.4
    assert np.max(tr["active_elbow_floor"]) == 1.0 and np.max(tr["active_q0_upper"]) == 1.0
