"""The super-twisting reaching law (control.reaching.SuperTwisting) against independent figures.

* the law itself: Psi = k1 |sigma|^(1/2) sign(sigma) + w and w_{k+1} = w_k + T k2 sign(sigma_k)
  written out by hand; sigma^T Psi(sigma) > 0 at w = 0; continuous time refused;
* closed loop, nominal (a 1-DOF double integrator with the exact model, so sigma' = -Psi up to
  the sampling): sigma and sigma' reach (the sampled O(T^2), O(T) neighbourhood of) zero before
  the Lyapunov bound of Moreno & Osorio (2012), T_r <= 2 V(zeta_0)^(1/2) / gamma with
  V = zeta^T P zeta, zeta = (|sigma|^(1/2) sign(sigma), -w), A^T P + P A = -Q,
  gamma = lambda_min(Q) lambda_min(P)^(1/2) / lambda_max(P) (derived in the test), and the first
  zero crossing before the comparison bound 2 |sigma_0|^(1/2) / k1;
* closed loop with an unknown force with a bounded derivative (|delta'| <= L < k2): after the
  reaching phase sup|sigma| scales as T^2 and sup|sigma'| as T (second-order sliding), where a
  relay's sup|sigma| scales as T;
* the compiled engine against the reference on the same loop (bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import ExactModel
from slidingmodes.control.reaching import Relay, SuperTwisting, make_law
from slidingmodes.engine import compile_loop, simulate
from slidingmodes.errors import ParameterError
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.axis import Axis1D
from slidingmodes.plants.models import ConstantInertiaModel
from slidingmodes.references import Constant
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.simulate import Timing
from slidingmodes.sim.world import OneDofWorld

G = 5.0  # manifold slope [1/s]
X0 = 0.1  # initial position [m]: sigma_0 = G x0 = 0.5 m/s


def test_law_formula_and_state() -> None:
    law = SuperTwisting([1.5, 2.0], [1.1, 3.0])
    s = np.array([0.25, -0.04])
    w = np.array([0.1, -0.2])
    expect = np.array([1.5 * 0.5 + 0.1, -2.0 * 0.2 - 0.2])
    np.testing.assert_allclose(law.psi(s, w), expect, rtol=1e-15)
    np.testing.assert_allclose(law.advance(s, w, 1e-3), w + 1e-3 * np.array([1.1, -3.0]),
                               rtol=1e-15)
    assert law.new_state() is None  # w_0 = 0
    np.testing.assert_allclose(law.psi(s, law.new_state()), law(s), rtol=0)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.standard_normal(2)
        assert float(x @ law(x)) > 0
    assert law.bind(1e-3) is law
    with pytest.raises(ParameterError, match="period"):
        law.bind(None)
    with pytest.raises(ParameterError, match="k2"):
        SuperTwisting(1.0, -1.0)
    assert isinstance(make_law("super_twisting", k1=1.0, k2=2.0), SuperTwisting)


def _run(T: float, law: object, disturbances: list[tuple[float, float, float]], duration: float,
         engine: str = "compiled"):
    ax = Axis1D(1.0, disturbances=disturbances, x0=X0, v0=0.0)
    man = TrackingManifold(JointTask([0], 1), Constant([0.0]), G, name="x")
    c = SlidingModeController(ConstantInertiaModel(1.0), [Level("s", [man], law)],
                              estimator=ExactModel(), period=T, position_signal="x",
                              velocity_signal="v")
    world = OneDofWorld(ax)
    sensors = [Sensor("x"), Sensor("v")]
    timing = Timing(T, T / 4, duration)
    assert compile_loop(world, c, sensors, timing) is not None
    return simulate(world, c, sensors, timing, engine=engine)


def _moreno_osorio_bound(k1: float, k2: float, sigma0: float) -> float:
    """2 V(zeta_0)^(1/2) / gamma for x1' = -k1 |x1|^(1/2) sign x1 + x2, x2' = -k2 sign x1.

    With zeta = (|x1|^(1/2) sign x1, x2): zeta' = A zeta / |zeta_1|, A = [[-k1/2, 1/2], [-k2, 0]]
    (Hurwitz), so V' = -zeta^T Q zeta / |zeta_1| <= -gamma V^(1/2) since |zeta_1| <= |zeta|
    <= (V / lambda_min P)^(1/2) and zeta^T Q zeta >= lambda_min(Q) V / lambda_max(P).
    """
    A = np.array([[-0.5 * k1, 0.5], [-k2, 0.0]])
    Q = np.eye(2)
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    ev = np.linalg.eigvalsh(P)
    gamma = 1.0 * math.sqrt(ev[0]) / ev[-1]
    z0 = np.array([math.sqrt(abs(sigma0)) * np.sign(sigma0), 0.0])
    return 2.0 * math.sqrt(float(z0 @ P @ z0)) / gamma


def test_nominal_loop_reaches_zero_before_the_lyapunov_bound() -> None:
    k1, k2, T = 1.5, 1.1, 1e-3
    tr = _run(T, SuperTwisting(k1, k2), [], 8.0, engine="reference")
    t, s = tr["t"], tr["sigma_s"]
    sigma0 = G * X0
    assert s[0] == pytest.approx(sigma0, rel=1e-12)
    bound = _moreno_osorio_bound(k1, k2, sigma0)
    # the sampled loop settles in |sigma| <= k2 T^2 (w moves by k2 T per sample)
    outside = np.nonzero(np.abs(s) > k2 * T**2)[0]
    t_reach = float(t[outside[-1] + 1])
    assert 0.5 < t_reach <= bound  # measured 1.23 s, bound 6.49 s
    first_crossing = float(t[np.argmax(s <= 0.0)])
    assert first_crossing <= 2.0 * math.sqrt(sigma0) / k1 + T
    tail = t > t_reach
    assert np.max(np.abs(np.diff(s)[tail[1:]] / T)) <= 2.0 * k2 * T  # sigma' = O(T) too
    # and the compiled engine gives this same trajectory
    fast = _run(T, SuperTwisting(k1, k2), [], 8.0, engine="compiled")
    for name in tr:
        np.testing.assert_array_equal(fast[name], tr[name], err_msg=name)


def test_second_order_accuracy_under_a_lipschitz_disturbance() -> None:
    """delta(t) = sin 3t [N] (L = 3 N/s) unknown to the exact model: k2 = 5 > L."""
    sup_st, sup_rate, sup_relay = [], [], []
    periods = (1e-3, 5e-4, 2.5e-4)
    for T in periods:
        tr = _run(T, SuperTwisting(3.0, 5.0), [(1.0, 3.0, 0.0)], 3.0)
        t, s = tr["t"], tr["sigma_s"]
        after = t > 2.0
        sup_st.append(float(np.max(np.abs(s[after]))))
        sup_rate.append(float(np.max(np.abs(np.diff(s)[after[1:]] / T))))
        rl = _run(T, Relay(2.0), [(1.0, 3.0, 0.0)], 3.0)
        sup_relay.append(float(np.max(np.abs(rl["sigma_s"][rl["t"] > 2.0]))))
    for i in range(2):  # halving T: / 4 for sigma (O(T^2)), / 2 for sigma' and the relay (O(T))
        assert 3.2 < sup_st[i] / sup_st[i + 1] < 4.8
        assert 1.6 < sup_rate[i] / sup_rate[i + 1] < 2.4
        assert 1.6 < sup_relay[i] / sup_relay[i + 1] < 2.4
    assert sup_st[-1] < 1e-2 * sup_relay[-1]
