"""The sampled-data simulator: timing, sensors (noise, quantization, averaging), ZOH, files."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import EquivalentControlEstimate
from slidingmodes.control.reaching import Linear
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.engine import simulate
from slidingmodes.environment.contact import UnilateralSpring
from slidingmodes.errors import ParameterError
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.axis import Axis1D
from slidingmodes.plants.piezo import PiezoStack
from slidingmodes.references import Sinusoid
from slidingmodes.sim.sampling import Timing
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.world import OneDofWorld


def controller(ax: Axis1D, T: float, ref=None):
    man = TrackingManifold(JointTask([0], 1), ref or Sinusoid(0.0, 0.01, 5.0), 20.0, name="x")
    return SlidingModeController(ax.nominal_model(), [Level("x", [man], Linear(100.0))],
                                 estimator=EquivalentControlEstimate(), period=T,
                                 position_signal="x")


def test_zoh_holds_the_command_exactly():
    """A free mass under a held force: x(T) = x0 + v0 T + u T^2 / (2 m) (RK4 is exact here)."""
    ax = Axis1D(2.0, x0=0.1, v0=-0.3)
    w = OneDofWorld(ax)
    for compiled in (True, False):
        y = w.integrate(w.initial_state(), 0.0, np.array([4.0]), 1e-3, 10, compiled=compiled)
        T = 1e-2
        assert_allclose(y, [0.1 - 0.3 * T + 4.0 * T**2 / 4.0, -0.3 + 4.0 * T / 2.0], rtol=1e-13)


def test_compiled_integrator_matches_reference_on_pzt_with_contact():
    w = OneDofWorld(PiezoStack(), UnilateralSpring(19.3e-6, 10e6))
    y0 = w.initial_state()
    rec_a = np.zeros((50, 4))
    rec_b = np.zeros((50, 4))
    a = w.integrate(y0, 0.0, np.array([60.0]), 5e-6, 50, rec_a, compiled=True)
    b = w.integrate(y0, 0.0, np.array([60.0]), 5e-6, 50, rec_b, compiled=False)
    assert_allclose(a, b, rtol=1e-13, atol=1e-20)
    assert_allclose(rec_a, rec_b, rtol=1e-13, atol=1e-20)
    assert np.any(w.signals(np.zeros(50), rec_a)["F_e"] > 0)  # the contact was reached


def test_timing_must_divide():
    ax = Axis1D(1.0)
    c = controller(ax, 1e-3)
    w = OneDofWorld(ax)
    with pytest.raises(ParameterError, match="sensor period"):
        simulate(w, c, [Sensor("x", period=3e-4)], Timing(1e-3, 1e-4, 0.01))
    with pytest.raises(ParameterError, match="integration_step"):
        simulate(w, c, [Sensor("x")], Timing(1e-3, 3e-4, 0.01))
    with pytest.raises(ParameterError, match="controller's period"):
        simulate(w, c, [Sensor("x")], Timing(2e-3, 1e-4, 0.01))
    with pytest.raises(ParameterError, match="duration"):
        Timing(1e-3, 1e-4, -1.0)


def test_averaging_over_the_control_period():
    """A sensor at T/5, averaged: the controller's x at t_k is the mean of the true x at
    t_k - 4T/5, ..., t_k (read off the trajectory recorded at every integration step)."""
    T = 1e-3
    ax = Axis1D(1.0, x0=0.02, v0=0.5)
    c = controller(ax, T)
    n_sub = 10  # integration steps per sensor period
    tr = simulate(OneDofWorld(ax), c, [Sensor("x", period=T / 5, average=True)],
                  Timing(T, T / 5 / n_sub, 0.05), record="integration", engine="reference")
    x = tr["x"]
    per = 5 * n_sub
    for k in range(1, 40):
        row = k * per
        window = x[row - per + n_sub : row + 1 : n_sub]  # the 5 sensor instants
        assert window.size == 5
        assert_allclose(tr["x_meas"][row + 1], np.mean(window), rtol=1e-12, atol=1e-15)
        # the controller's sample k (used from t_k on) is held over the next period
        assert_allclose(tr["x_meas"][row + 1 : row + per + 1], tr["x_meas"][row + 1], rtol=0)


def test_quantization_and_seeded_noise():
    T = 1e-3
    ax = Axis1D(1.0, x0=0.0)
    q = 1e-4

    def run(seed, noise=0.0, quant=0.0):
        c = controller(ax, T)
        return simulate(OneDofWorld(ax), c, [Sensor("x", quantization=quant, noise_std=noise)],
                        Timing(T, T / 10, 2.0), seed=seed)

    tr = run(0, quant=q)
    k = tr["x_meas"] / q
    assert_allclose(k, np.round(k), atol=1e-9)
    assert np.max(np.abs(tr["x_meas"] - tr["x"])) <= q / 2 + 1e-15
    a, b, c = run(1, noise=1e-4), run(1, noise=1e-4), run(2, noise=1e-4)
    assert_allclose(a["x_meas"], b["x_meas"], rtol=0, atol=0)
    assert not np.allclose(a["x_meas"], c["x_meas"])
    resid = a["x_meas"] - a["x"]
    assert abs(np.std(resid) / 1e-4 - 1) < 0.05  # 2000 samples
    # the controller acted on the measurement, not on the true state
    assert not np.allclose(a["e_x_0"], a["x"] - a["ref_x_0"])


def test_trajectory_parquet_round_trip(tmp_path):
    ax = Axis1D(1.0, x0=0.01)
    tr = simulate(OneDofWorld(ax), controller(ax, 1e-3), [Sensor("x")], Timing(1e-3, 1e-4, 0.05),
                  meta={"note": "roundtrip"})
    p = tmp_path / "t.parquet"
    tr.to_parquet(p)
    back = Trajectory.from_parquet(p)
    assert list(back) == list(tr)
    for k in tr:
        assert_allclose(back[k], tr[k], rtol=0, atol=0)
    assert back.specs["x"] == tr.specs["x"]
    assert back.meta["note"] == "roundtrip"
    with pytest.raises(KeyError, match="valid channels"):
        tr["nope"]
