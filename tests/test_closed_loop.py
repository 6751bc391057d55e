"""Closed loops against their analytic solutions (physics notes A.3, A.4, A.7).

The continuous-time controller is evaluated inside the integrator (simulate_continuous), so the
designed dynamics hold exactly up to the RK4 error.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import DisturbanceObserver, ExactModel, TaskDisturbanceObserver
from slidingmodes.control.reaching import FiniteTime, Linear
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.axis import Axis1D
from slidingmodes.plants.models import ConstantInertiaModel
from slidingmodes.references import Sinusoid
from slidingmodes.sim.simulate import simulate_continuous
from slidingmodes.sim.world import OneDofWorld

M = 0.7
G, D = 20.0, 50.0
REF = Sinusoid(0.2, 0.3, 3.0, 0.4)


def axis(x0: float, v0: float, disturbance: float = 0.0) -> Axis1D:
    dist = [(disturbance, 0.0, math.pi / 2)] if disturbance else []
    return Axis1D(M, damping=2.0, stiffness=3.0, sin_gain=10.0, disturbances=dist, x0=x0, v0=v0)


def known(ax: Axis1D):
    """The state-dependent part of n (no disturbance): what the model knows."""
    clean = Axis1D(M, damping=ax.damping, stiffness=ax.stiffness, sin_gain=ax.sin_gain)
    return lambda q, v: np.array([clean.nonlinearity(float(q[0]), float(v[0]), 0.0)])


def run(ax: Axis1D, law, estimator, duration: float, h: float = 1e-4, tau_init=None):
    model = ConstantInertiaModel(M, known_force=known(ax))
    man = TrackingManifold(JointTask([0], 1), REF, G, name="x")
    ctrl = SlidingModeController(model, [Level("x", [man], law)], estimator=estimator,
                                 period=None, position_signal="x", velocity_signal="v")
    traj = simulate_continuous(OneDofWorld(ax), ctrl, duration=duration, integration_step=h,
                               tau_init=tau_init)
    r = REF.sample(traj["t"])[:, 0]
    rd = -REF.amplitude[0] * REF.omega[0] * np.sin(REF.omega[0] * traj["t"] + REF.phase[0])
    e = traj["x"] - r
    ed = traj["v"] - rd
    return traj, e, ed


def test_exact_model_error_dynamics_match_analytic():
    """e'' + (G + D) e' + G D e = 0: e(t) = A exp(-G t) + B exp(-D t)."""
    x0, v0 = 0.9, -1.0
    traj, e, _ = run(axis(x0, v0), Linear(D), ExactModel(), 0.6)
    r0, rd0, _ = REF.evaluate(0.0)
    e0, ed0 = x0 - r0[0], v0 - rd0[0]
    A = (ed0 + D * e0) / (D - G)
    B = e0 - A
    t = traj["t"]
    e_exact = A * np.exp(-G * t) + B * np.exp(-D * t)
    assert_allclose(e, e_exact, rtol=1e-6, atol=1e-9 * abs(e0))
    # sigma follows exp(-D t) (channel recorded by the controller)
    s0 = G * e0 + ed0
    assert_allclose(traj["sigma_x"], s0 * np.exp(-D * t), rtol=1e-6, atol=1e-9 * abs(s0))


def test_finite_time_law_reaches_manifold_at_analytic_time():
    x0, v0 = 0.4, 0.0
    law = FiniteTime(rho=30.0, delta=0.75)
    r0, rd0, _ = REF.evaluate(0.0)
    s0 = G * (x0 - r0[0]) + (v0 - rd0[0])
    t_reach = law.reaching_time([s0])
    traj, _, _ = run(axis(x0, v0), law, ExactModel(), 1.2 * t_reach, h=2e-5)
    t = traj["t"]
    sigma = traj["sigma_x"]
    v0l = 0.5 * s0 * s0
    before = t < 0.9 * t_reach
    v_exact = (v0l ** 0.25 - 30.0 * 0.25 * t[before]) ** 4
    assert_allclose(0.5 * sigma[before] ** 2, v_exact, rtol=1e-5)
    # reached: sigma stays at zero (to integration accuracy) after t_reach
    after = t > 1.02 * t_reach
    assert np.max(np.abs(sigma[after])) < 1e-6 * abs(s0)
    # the first time |sigma| falls below 1e-4 |sigma_0| matches the formula within 2 %
    hit = t[np.argmax(np.abs(sigma) < 1e-4 * abs(s0))]
    assert abs(hit - t_reach) < 0.02 * t_reach


def test_joint_disturbance_observer_closed_loop_analytic():
    """A constant unknown force A: the observer's error is -A exp(-g t), so
    sigma' + D sigma = -(A/m) exp(-g t) (physics notes A.7)."""
    A, g = 1.5, 120.0
    x0, v0 = 0.5, 0.2
    ax = axis(x0, v0, disturbance=A)
    n0 = known(ax)(np.array([x0]), np.array([v0]))
    traj, _, _ = run(ax, Linear(D), DisturbanceObserver(g), 0.3, tau_init=n0)
    t = traj["t"]
    r0, rd0, _ = REF.evaluate(0.0)
    s0 = G * (x0 - r0[0]) + (v0 - rd0[0])
    s_exact = s0 * np.exp(-D * t) - (A / M) * (np.exp(-g * t) - np.exp(-D * t)) / (D - g)
    assert_allclose(traj["sigma_x"], s_exact, rtol=1e-6, atol=1e-8)


def test_task_observer_rejects_constant_disturbance():
    """With the task-level observer, a constant unknown force leaves no steady-state error."""
    ax = axis(0.3, 0.0, disturbance=-2.0)
    traj, e, _ = run(ax, Linear(D), TaskDisturbanceObserver(200.0), 1.0)
    late = traj["t"] > 0.7
    assert np.max(np.abs(e[late])) < 1e-6
    early = traj["t"] < 0.05
    assert np.max(np.abs(e[early])) > 1e-3  # it did have to converge
