"""Observer and equivalent-control estimate: step responses against 1 - exp(-g t)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from slidingmodes.control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    LevelTerms,
)
from slidingmodes.errors import ParameterError
from slidingmodes.plants.models import ConstantInertiaModel

m, d, g = 2.0, 3.0, 80.0


def motion(t: float) -> np.ndarray:
    """Zero torque against a step force d from t = 0: m v' = -d, v(0) = 0."""
    return np.array([-d * t / m])


def test_discrete_dob_step_response_is_one_minus_exp():
    T = 1e-3
    obs = DisturbanceObserver(g, feedforward=False)
    model = ConstantInertiaModel(m)
    state = obs.new_state()
    est = []
    for k in range(200):
        ms = model.evaluate(np.zeros(1), motion(k * T))
        upd = obs.joint_update(state, ms, np.zeros(1), T, k == 0)
        state.update(upd)
        est.append(float(upd["tau_dis"][0]))
    k = np.arange(200)
    assert_allclose(est, d * (1 - np.exp(-g * k * T)), rtol=1e-12, atol=1e-12)


def test_continuous_dob_step_response_is_one_minus_exp():
    obs = DisturbanceObserver(g, feedforward=False)
    model = ConstantInertiaModel(m)
    ms0 = model.evaluate(np.zeros(1), motion(0.0))
    z0 = obs.continuous_init([], ms0, np.zeros(1), [])

    def f(t, z):
        ms = model.evaluate(np.zeros(1), motion(t))
        return obs.continuous_derivative([], ms, z, np.zeros(1), [])

    ts = np.linspace(0, 0.1, 101)
    sol = solve_ivp(f, (0, ts[-1]), z0, t_eval=ts, rtol=1e-11, atol=1e-12, method="DOP853")
    est = [obs.estimate(model.evaluate(np.zeros(1), motion(t)), sol.y[:, i])[0]
           for i, t in enumerate(ts)]
    assert_allclose(est, d * (1 - np.exp(-g * ts)), rtol=1e-8, atol=1e-9)


def test_continuous_equivalent_control_estimate_step_response():
    """sigma' = c (a ramp in sigma), no torque: the estimate of d follows c (1 - exp(-g t))
    without differentiating sigma (physics notes A.6)."""
    c = 0.7
    est = EquivalentControlEstimate(g=g, feedforward=False)

    def terms(t):
        return [LevelTerms(np.array([c * t]), None, np.zeros((1, 1)), np.zeros(1), np.zeros(1),
                           np.zeros(1))]

    z0 = est.continuous_init(terms(0.0), None, np.zeros(1), [1])

    def f(t, z):
        return est.continuous_derivative(terms(t), None, z, np.zeros(1), [1])

    ts = np.linspace(0, 0.1, 101)
    sol = solve_ivp(f, (0, ts[-1]), z0, t_eval=ts, rtol=1e-11, atol=1e-13, method="DOP853")
    dh = [est.continuous_disturbances(terms(t), None, sol.y[:, i], [1])[0][0]
          for i, t in enumerate(ts)]
    assert_allclose(dh, c * (1 - np.exp(-g * ts)), rtol=1e-8, atol=1e-10)


def test_discrete_equivalent_control_is_previous_sample_mean():
    """g = inf: d_hat(k) = (sigma_k - sigma_{k-1})/T - J P tau_{k-1} (eq. (8))."""
    est = EquivalentControlEstimate(feedforward=False)
    st = est.new_state()
    lt = LevelTerms(np.array([0.3]), np.array([0.1]), np.array([[0.5]]), np.zeros(1),
                    np.zeros(1), np.zeros(1))
    dh, _ = est.level_disturbance(0, lt, st, {}, np.array([2.0]), 1e-3)
    assert_allclose(dh, [(0.3 - 0.1) / 1e-3 - 0.5 * 2.0])


def test_estimator_gains_validated():
    with pytest.raises(ParameterError, match="g"):
        DisturbanceObserver(-1.0).check(1e-3)
    with pytest.raises(ParameterError, match="continuous"):
        EquivalentControlEstimate(g=math.inf).check(None)
