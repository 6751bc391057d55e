"""The integrator cannot silently go unstable (issue 13.4): the RK4 step is checked against the
world's fastest modes before a run, against RK4's known stability limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from slidingmodes.environment.contact import UnilateralSpring
from slidingmodes.errors import ParameterError
from slidingmodes.plants.axis import Axis1D
from slidingmodes.sim import stability as st
from slidingmodes.sim.world import OneDofWorld


def test_rk4_stability_limits_are_the_textbook_ones() -> None:
    # real axis: -2.785293563...; imaginary axis: 2 sqrt(2)
    real = brentq(lambda x: st.rk4_gain(-x) - 1.0, 2.0, 3.0)
    assert real == pytest.approx(2.785293563, abs=1e-8)
    assert st.rk4_gain(1j * 2.0 * math.sqrt(2.0)) == pytest.approx(1.0, abs=1e-12)
    assert st.rk4_gain(1j * 2.9) > 1.0 and st.rk4_gain(1j * 2.7) < 1.0


def test_contact_mode_of_a_spring_mass_against_its_analytic_frequency() -> None:
    m, k_e = 0.5, 2.0e8
    world = OneDofWorld(Axis1D(m), UnilateralSpring(x_e=1e-3, k_e=k_e, t_on=0.0))
    found = st.modes(world)
    contact = [md.lam for md in found if md.where == "in contact"]
    omega = math.sqrt(k_e / m)
    assert max(abs(lam) for lam in contact) == pytest.approx(omega, rel=1e-5)
    T = 1e-3
    # smallest n with |R(1.2 i omega T / n)| <= 1, from the imaginary-axis limit 2 sqrt(2)
    expected = math.ceil(st.MARGIN * omega * T / (2.0 * math.sqrt(2.0)))
    assert st.stable_substeps(T, found) == expected
    st.check_integration_step(world, T, T / expected)  # stable: no error
    with pytest.raises(ParameterError, match=rf"at least {expected} RK4 steps.*in contact"):
        st.check_integration_step(world, T, T / (expected - 1))


def test_an_unstable_plant_mode_is_not_the_integrators() -> None:
    # a fast physically unstable mode (+1e5 1/s) beside a slow stable one (-1 1/s)
    class Diverging(OneDofWorld):
        def derivative(self, t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
            return np.array([1e5 * y[0], -y[1]])

    world = Diverging(Axis1D(1.0, x0=1e-3))
    assert sorted(round(md.lam.real) for md in st.modes(world)) == [-1, 100000]
    st.check_integration_step(world, 1e-3, 1e-3)


def test_jacobian_of_a_linear_world_is_exact() -> None:
    world = OneDofWorld(Axis1D(2.0, damping=3.0, stiffness=50.0))
    J = st.jacobian(world, 0.0, np.array([0.1, -0.2]), np.zeros(1))
    np.testing.assert_allclose(J, [[0.0, 1.0], [-25.0, -1.5]], rtol=1e-6, atol=1e-6)
