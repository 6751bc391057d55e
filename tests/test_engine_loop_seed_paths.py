"""The shortcuts of a Monte Carlo seed's work around the 1-DOF loop, each against its definition:
the presampled noise (drawn in place) against the SensorBank's own draws, the reused sampling of
a Sinusoid against its computation, and the in-place contact force against the broadcasting form.
"""

from __future__ import annotations

import numpy as np
import pytest

from slidingmodes import references
from slidingmodes.engine.loop import presampled_noise
from slidingmodes.environment.contact import UnilateralSpring
from slidingmodes.references import SAMPLE_REUSE_MIN, Sinusoid
from slidingmodes.sim.sensors import Sensor, SensorBank


def test_the_presampled_noise_is_what_the_sensor_bank_draws():
    # a noiseless sensor between two noisy ones (its stream is skipped, not drawn), two samples
    # of the second per period, more periods than one of the bank's 4096-value blocks
    sensors = [Sensor("x", noise_std=2.0), Sensor("v"), Sensor("F_e", noise_std=0.5)]
    per_period = np.array([1, 1, 2], dtype=np.int64)
    n_ctrl = 2500
    noise, off = presampled_noise(sensors, 17, n_ctrl, per_period)
    assert noise.size == (1 + n_ctrl) + (1 + 2 * n_ctrl)
    bank = SensorBank(sensors, 17)
    zero = {"x": np.zeros(1), "v": np.zeros(1), "F_e": np.zeros(1)}
    x, f = [], []
    bank.sample(0.0, zero, [0, 1, 2])
    m = bank.read()
    x.append(m["x"][0] / 2.0)
    f.append(m["F_e"][0] / 0.5)
    for _ in range(n_ctrl):
        bank.sample(0.0, zero, [0, 1, 2])
        f.append(bank.read()["F_e"][0] / 0.5)
        bank.sample(0.0, zero, [2])
        m = bank.read()
        x.append(m["x"][0] / 2.0)
        f.append(m["F_e"][0] / 0.5)
    np.testing.assert_array_equal(noise[off[0]:off[0] + 1 + n_ctrl], x)
    np.testing.assert_array_equal(noise[off[2]:], f)
    assert off[1] == off[2] == 1 + n_ctrl  # the noiseless sensor draws nothing


def test_no_noise_gives_an_empty_array():
    noise, off = presampled_noise([Sensor("x"), Sensor("v")], 3, 100, np.ones(2, dtype=np.int64))
    assert noise.size == 0 and off.tolist() == [0, 0]


def test_a_sinusoids_reused_sampling_is_its_computation():
    n = SAMPLE_REUSE_MIN + 7
    t = np.arange(n) * 5e-5
    r = Sinusoid([2e-5], [1e-5], 0.7, 0.3)
    direct = r.offset + r.amplitude * np.cos(r.omega * t[:, None] + r.phase)  # the definition
    first = r.sample(t)
    again = Sinusoid([2e-5], [1e-5], 0.7, 0.3).sample(t.copy())  # an equal one, equal instants
    np.testing.assert_array_equal(first, direct)
    np.testing.assert_array_equal(again, direct)
    again[:] = 0.0  # a copy: the kept values are not the caller's
    np.testing.assert_array_equal(r.sample(t), direct)
    # another reference, other instants: computed anew
    other = Sinusoid([2e-5], [1e-5], 0.7 * (1 + 1e-15), 0.3)
    np.testing.assert_array_equal(
        other.sample(t), other.offset + other.amplitude * np.cos(other.omega * t[:, None]
                                                                 + other.phase))
    t2 = t.copy()
    t2[-1] += 1e-9
    np.testing.assert_array_equal(r.sample(t2)[-1], r.offset + r.amplitude
                                  * np.cos(r.omega * t2[-1] + r.phase))
    assert references._LAST_SINUSOID_SAMPLE[0] is not None


def _broadcast_force(c: UnilateralSpring, x, v, t):
    pen = np.asarray(x) - c.x_e
    f = np.where(pen > 0, c.k_e * pen + c.c_e * np.asarray(v), 0.0)
    f = np.where(np.asarray(t) >= c.t_on, f, 0.0)
    return np.maximum(f, 0.0)


@pytest.mark.parametrize("c_e", [0.0, 12.5])
def test_the_contact_force_is_its_broadcasting_definition(c_e):
    n = 1524
    rng = np.random.default_rng(5)
    c = UnilateralSpring(x_e=2.05e-5, k_e=1.3e6, c_e=c_e, t_on=0.02)
    Y = np.empty((n, 4))  # a trajectory's state: x and v are strided columns
    Y[:, 0] = 2.05e-5 + rng.standard_normal(n) * 1e-7
    Y[:, 1] = rng.standard_normal(n) * 1e-2
    t = np.arange(n) * 5e-5
    x, v = Y[:, 0], Y[:, 1]
    x[3], v[4], x[5], v[6], v[7], x[8] = np.nan, np.nan, c.x_e, np.inf, -np.inf, np.inf
    x[9], v[9] = c.x_e + 1e-9, -1e6  # pushing out of the contact: clipped at 0
    t[10] = np.nan
    with np.errstate(all="ignore"):
        got = c.force(x, v, t)
        want = _broadcast_force(c, x, v, t)
    assert got.shape == want.shape == (n,)
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert (got > 0).sum() > n // 4 and (got == 0).sum() > n // 4  # both sides were there
    # short input, broadcasting and scalars: the same numbers
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(c.force(x[:10], v[:10], t[:10]),
                                      _broadcast_force(c, x[:10], v[:10], t[:10]))
    assert float(c.force(2.06e-5, 0.0, 1.0)) == float(_broadcast_force(c, 2.06e-5, 0.0, 1.0))
    np.testing.assert_array_equal(c.force(x[:10], 0.5, 1.0), _broadcast_force(c, x[:10], 0.5, 1.0))
    assert np.ndim(c.force(2.06e-5, 0.0, 1.0)) == 0
