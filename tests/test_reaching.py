"""Reaching laws: the Lyapunov condition and the finite-time law's reaching time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from slidingmodes.control.reaching import (
    BoundaryLayerRelay,
    FiniteTime,
    Linear,
    Relay,
    SampledLinear,
    make_law,
)
from slidingmodes.errors import ParameterError


def all_laws(k: int):
    return [
        Linear(np.linspace(1.0, 50.0, k)),
        SampledLinear(1.0).bind(1e-3),
        SampledLinear(0.5).bind(2e-4),
        FiniteTime(rho=3.0, delta=0.5),
        FiniteTime(rho=0.7, delta=0.8),
        Relay(np.full(k, 2.0)),
        BoundaryLayerRelay(np.full(k, 2.0), np.full(k, 0.1)),
    ]


@pytest.mark.parametrize("k", [1, 2, 5])
def test_lyapunov_condition_every_law(rng, k):
    """sigma^T Psi(sigma) > 0 for sigma != 0, over many random sigma of all scales."""
    for law in all_laws(k):
        for scale in (1e-9, 1e-3, 1.0, 1e3):
            for _ in range(200):
                s = scale * rng.standard_normal(k)
                assert float(s @ law(s)) > 0.0, type(law).__name__
        assert np.all(law(np.zeros(k)) == 0.0)


@pytest.mark.parametrize("delta", [0.5, 0.6, 0.75, 0.9])
def test_finite_time_reaching_time_vector(delta):
    """sigma' = -Psi(sigma) with the vector law: v(t) = (v0^(1-d) - rho (1-d) t)^(1/(1-d)),
    zero at t_reach = v0^(1-d) / (rho (1-d))."""
    rho = 2.0
    law = FiniteTime(rho=rho, delta=delta)
    s0 = np.array([0.8, -0.5, 0.3])
    v0 = 0.5 * s0 @ s0
    t_reach = law.reaching_time(s0)
    assert_allclose(t_reach, v0 ** (1 - delta) / (rho * (1 - delta)), rtol=1e-15)
    ts = np.linspace(0, 0.95 * t_reach, 50)
    sol = solve_ivp(lambda t, s: -law(s), (0, ts[-1]), s0, t_eval=ts, rtol=1e-11, atol=1e-14,
                    method="DOP853")
    v = 0.5 * np.sum(sol.y**2, axis=0)
    v_exact = (v0 ** (1 - delta) - rho * (1 - delta) * ts) ** (1 / (1 - delta))
    assert_allclose(v, v_exact, rtol=1e-6, atol=1e-12)
    # the direction of sigma is preserved (vector form)
    dirs = sol.y / np.linalg.norm(sol.y, axis=0)
    assert_allclose(dirs, np.repeat((s0 / np.linalg.norm(s0))[:, None], ts.size, 1), atol=1e-8)


def test_relay_reaching_time_per_component():
    K = np.array([2.0, 5.0])
    law = Relay(K)
    s0 = np.array([1.0, -1.5])
    # exact: each component reaches zero at |s0_i| / K_i; integrate until just before
    t1 = 0.29  # before the first component (1.5 / 5 = 0.3 s) reaches zero
    sol = solve_ivp(lambda t, s: -law(s), (0, t1), s0, rtol=1e-12, atol=1e-14, max_step=1e-3)
    assert_allclose(sol.y[:, -1], s0 - np.sign(s0) * K * t1, atol=1e-9)


def test_sampled_gain_bounds_and_bind():
    law = SampledLinear(0.5).bind(1e-3)
    assert_allclose(law.linear_gain(), [500.0])
    with pytest.raises(ParameterError, match="c"):
        SampledLinear(2.0)
    with pytest.raises(ParameterError, match="c"):
        SampledLinear(0.0)
    with pytest.raises(ParameterError, match="period"):
        SampledLinear(1.0).bind(None)
    with pytest.raises(ParameterError, match=r"D\*T < 2"):
        Linear(2500.0).bind(1e-3)  # D T = 2.5


def test_invalid_law_parameters():
    with pytest.raises(ParameterError, match="delta"):
        FiniteTime(rho=1.0, delta=1.0)
    with pytest.raises(ParameterError, match="delta"):
        FiniteTime(rho=1.0, delta=0.4)
    with pytest.raises(ParameterError, match="rho"):
        FiniteTime(rho=-1.0)
    with pytest.raises(ParameterError, match="D"):
        Linear([1.0, -2.0])
    with pytest.raises(ParameterError, match="K"):
        Relay(0.0)
    assert isinstance(make_law("finite_time", rho=1.0, delta=0.7), FiniteTime)
    with pytest.raises(KeyError, match="linear"):
        make_law("lineer")


def test_delta_one_is_linear_limit():
    """delta -> 1: Psi -> (rho/2) sigma, the linear law with D = rho/2 (physics notes A.3)."""
    s = np.array([0.3, -0.2])
    near = FiniteTime(rho=4.0, delta=1 - 1e-9)(s)
    assert_allclose(near, Linear(2.0)(s), rtol=1e-7)
    assert math.isfinite(float(np.sum(near)))
