"""The compound world of the bilateral scenarios: operator, wall with contact switching,
compiled right-hand side against the numpy reference and against analytic motions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.environment.contact import UnilateralSpring
from slidingmodes.environment.operator import HarmonicPath, Operator
from slidingmodes.errors import ParameterError, UnknownNameError
from slidingmodes.sim.bilateral_world import AxisDevice, CoupledAxesWorld


def _world(x0s=0.0):
    op = Operator(5000.0, 25.0, HarmonicPath.stroke(4e-3, 20.0))
    return CoupledAxesWorld([
        AxisDevice("m", 0.3, 0.5, 0.2, 1e-4, operator=op),
        AxisDevice("s", 3.95e6, 3.95e6, 1257.0, 1e-4, wall=UnilateralSpring(0.8e-3, 2e5),
                   x0=x0s),
    ])


def test_paths_are_the_stated_curves(rng):
    t = rng.uniform(0, 40, size=50)
    xh, vh = HarmonicPath.stroke(4e-3, 20.0).evaluate(t)
    w = 2 * math.pi / 20.0
    assert_allclose(xh[:, 0], 4e-3 * (1 - np.cos(w * t)), rtol=0, atol=1e-15)
    assert_allclose(vh[:, 0], 4e-3 * w * np.sin(w * t), rtol=0, atol=1e-15)
    c = HarmonicPath.circle([0.0, 0.313], 4e-3, 20.0)
    xc, vc = c.evaluate(t)
    assert_allclose(np.linalg.norm(xc - [0.0, 0.313 + 4e-3], axis=1), 4e-3, rtol=1e-12)
    assert_allclose(c.evaluate([0.0])[0][0], [0.0, 0.313], atol=1e-15)
    h = 1e-6
    fd = (c.evaluate(t + h)[0] - c.evaluate(t - h)[0]) / (2 * h)
    assert_allclose(vc, fd, rtol=0, atol=1e-10)


def test_compiled_rhs_matches_the_reference(rng):
    world = _world()
    for _ in range(30):
        y = np.concatenate([rng.uniform(-1e-3, 9e-3, 1), rng.uniform(0.7e-3, 0.9e-3, 1),
                            rng.normal(size=2) * 1e-3])
        u = rng.normal(size=2) * [5.0, 1e4]
        t = float(rng.uniform(0, 40))
        ref = world.derivative(t, y, u)
        rec = np.zeros((1, 4))
        y1 = world.integrate(y, t, u, 1e-6, 1, rec)
        y1r = world.integrate(y, t, u, 1e-6, 1, compiled=False)
        assert_allclose(y1, y1r, rtol=1e-12, atol=1e-18)
        assert_allclose(rec[0], y1, rtol=0, atol=0)
        # the physics written out: D.2 / D.3 with the stroke x_h = 4 mm (1 - cos(2 pi t / 20))
        w = 2 * math.pi / 20.0
        xh, vh = 4e-3 * (1 - math.cos(w * t)), 4e-3 * w * math.sin(w * t)
        Fh = 5000.0 * (xh - y[0]) + 25.0 * (vh - y[2])
        Fe = 2e5 * max(y[1] - 0.8e-3, 0.0)
        am = (u[0] + Fh - 0.5 * y[2] - 0.2 * math.tanh(y[2] / 1e-4)) / 0.3
        a_s = (u[1] - Fe - 3.95e6 * y[3] - 1257.0 * math.tanh(y[3] / 1e-4)) / 3.95e6
        assert_allclose(ref, [y[2], y[3], am, a_s], rtol=1e-12, atol=1e-15)


def test_operator_holding_a_point_is_a_damped_oscillator():
    """m x'' = C_h (x_h - x) - B_h x' with u = 0: the analytic damped response."""
    C, B, m, xh = 5000.0, 25.0, 0.3, 2e-3
    op = Operator(C, B, HarmonicPath([xh], [0.0], [0.0], 0.0))
    world = CoupledAxesWorld([AxisDevice("m", m, operator=op), AxisDevice("s", 1.0)])
    y = world.initial_state()
    ts = np.arange(1, 201) * 1e-3
    X = world.integrate_ticks(y, 0.0, np.zeros(2), 1e-5, 100, 200)
    wn, z = math.sqrt(C / m), B / (2 * math.sqrt(C * m))
    wd = wn * math.sqrt(1 - z * z)
    ref = xh * (1 - np.exp(-z * wn * ts) * (np.cos(wd * ts) + z * wn / wd * np.sin(wd * ts)))
    assert_allclose(X[:, 0], ref, rtol=0, atol=1e-10)
    F = world.signals(ts, X)["F_h"]
    assert_allclose(F, C * (xh - X[:, 0]) - B * X[:, 2], rtol=1e-12, atol=1e-12)


def test_wall_contact_switching():
    """A slave released inside the wall bounces off it: x = x_w + d cos(w t) in contact, then
    free flight at the exit speed d w (no damping, no friction)."""
    k, m, xw, d = 2e5, 2.0, 1e-3, 1e-5
    world = CoupledAxesWorld([AxisDevice("m", 1.0),
                              AxisDevice("s", m, wall=UnilateralSpring(xw, k), x0=xw + d)])
    w = math.sqrt(k / m)
    t_exit = math.pi / (2 * w)
    h = t_exit / 2000
    n = 4000
    X = world.integrate_ticks(world.initial_state(), 0.0, np.zeros(2), h, 1, n)
    t = h * np.arange(1, n + 1)
    sig = world.signals(t, X)
    inside = t < t_exit - 2 * h
    after = t > t_exit + 2 * h
    assert_allclose(X[inside, 1], xw + d * np.cos(w * t[inside]), rtol=0, atol=1e-12)
    assert_allclose(X[after, 1], xw - d * w * (t[after] - t_exit), rtol=0, atol=1e-10)
    assert np.all(sig["F_e"][after] == 0.0)
    assert_allclose(sig["F_e"][inside], k * (X[inside, 1] - xw), rtol=1e-12)


def test_signals_and_owners():
    world = _world()
    y = np.array([1e-3, 0.9e-3, 0.0, 0.0])
    s = world.sample(3.0, y)
    assert set(s) >= {"x_m", "x_s", "v_m", "v_s", "F_h", "F_e", "x_h", "q"}
    assert_allclose(s["F_e"], 2e5 * 0.1e-3, rtol=1e-12)
    assert_allclose(s["q"], [1e-3, 0.9e-3], rtol=0, atol=0)
    assert world.signal_owner("F_e") == 1 and world.signal_owner("x_h") == 0
    with pytest.raises(UnknownNameError, match="device signal"):
        world.signal_owner("F_x")


@pytest.mark.parametrize("kw,field", [
    ({"name": "x", "mass": 1.0}, "name"),
    ({"name": "m", "mass": 0.0}, "m.mass"),
    ({"name": "s", "mass": 1.0, "damping": -1.0}, "s.damping"),
    ({"name": "s", "mass": 1.0, "coulomb_speed": 0.0}, "s.coulomb_speed"),
])
def test_bad_devices(kw, field):
    with pytest.raises(ParameterError) as ei:
        AxisDevice(**kw)
    assert ei.value.field == field


def test_bad_operators_and_placements():
    path = HarmonicPath.stroke(4e-3, 20.0)
    with pytest.raises(ParameterError, match="C_h"):
        Operator(0.0, 25.0, path)
    with pytest.raises(ParameterError, match="B_h"):
        Operator(5000.0, -1.0, path)
    with pytest.raises(ParameterError, match="operator"):
        AxisDevice("s", 1.0, operator=Operator(5000.0, 25.0, path))
    with pytest.raises(ParameterError, match="wall"):
        AxisDevice("m", 1.0, wall=UnilateralSpring(0.0, 1.0))
    with pytest.raises(ParameterError, match="devices"):
        CoupledAxesWorld([AxisDevice("m", 1.0), AxisDevice("m", 1.0)])
    with pytest.raises(ParameterError, match="period"):
        HarmonicPath.stroke(1e-3, 0.0)
