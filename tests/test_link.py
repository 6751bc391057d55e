"""The communication link and the split controller: no link reproduces the centralized loop
(and the core simulator), delays shift the remote data by exactly d samples, lost packets are
held and marked."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.errors import ParameterError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.sim.link import Link, Site, simulate_sites
from slidingmodes.sim.sampling import Timing
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.simulate import simulate

ALPHA = 20.0 / 3.0


def _parts(**kw):
    sc = load_builtin("bilateral-1dof")
    p = sc.parameters({"duration": 1.5, "stroke": 20e-3, "slave_encoder_counts": 0, **kw})
    return p, sc.build(p.model_dump())



def _run(p, parts, sites=None):
    return simulate_sites(parts.world, sites or parts.sites, parts.sensors,
                          parts.timing, link=parts.link, seed=p.seed)


def test_link_validation():
    with pytest.raises(ParameterError, match="multiple of the control period") as ei:
        Link(1.5e-3).delay_steps(1e-3)
    assert ei.value.field == "delay"
    assert Link(3e-3).delay_steps(1e-3) == 3
    with pytest.raises(ParameterError, match="delay"):
        Link(-1e-3)
    with pytest.raises(ParameterError, match="loss"):
        Link(0.0, 1.0)
    with pytest.raises(ParameterError, match="delay"):
        load_builtin("bilateral-1dof").parameters({"delay": 2.5e-3})


def test_centralized_loop_is_the_core_simulator():
    """One site, no link: the same run as slidingmodes.sim.simulate.simulate (vector sensor)."""
    p, parts = _parts()
    mine = _run(p, parts)
    _, parts2 = _parts()
    ctrl = parts2.sites[0].controller
    sensors = [Sensor("q", period=p.sensor_period, average=True),
               Sensor("F_h", period=p.sensor_period, average=True),
               Sensor("F_e", period=p.sensor_period, average=True)]
    core = simulate(parts2.world, ctrl, sensors, parts2.timing)
    for k, atol in (("x_m", 1e-12), ("x_s", 1e-13), ("F_h", 1e-8), ("f_m", 1e-8), ("f_s", 1e-3)):
        assert_allclose(mine[k], core[k], rtol=1e-9, atol=atol)
    assert np.max(np.abs(mine["x_m"])) > 1e-3  # the run did move


def test_split_without_delay_is_the_centralized_controller():
    p, parts = _parts()
    central = _run(p, parts)
    ps, parts_s = _parts(split=True)
    assert [s.name for s in parts_s.sites] == ["master", "slave"]
    split = _run(ps, parts_s)
    # identical up to rounding (the split sides integrate the forces as running sums); the
    # slave force carries the rounding of the modal accelerations times m_s = 3.95e6 kg
    for k, rtol in (("x_m", 1e-9), ("x_s", 1e-9), ("F_h", 1e-9), ("F_e", 1e-9), ("f_m", 1e-9),
                    ("f_s", 1e-7)):
        assert_allclose(split[k], central[k], rtol=rtol, atol=rtol * np.max(np.abs(central[k])))
    assert_allclose(split["master_sigma_coupling_1"], central["sigma_coupling_1"], rtol=1e-9,
                    atol=1e-12)


@pytest.mark.filterwarnings("ignore::slidingmodes.manifolds.bilateral.DesignRuleWarning")
@pytest.mark.parametrize("d", [1, 3])
def test_delay_shifts_the_remote_data_by_d_samples(d):
    p, parts = _parts(delay=d * 1e-3)
    tr = _run(p, parts)
    xm, xs = tr["x_m_meas"], tr["x_s_meas"]
    # the slave side sees x_m d samples late (the t = 0 value before the first arrival) ...
    xm_late = np.concatenate([np.full(d, xm[0]), xm[:-d]])
    assert_allclose(tr["slave_zeta_x"], xm_late - ALPHA * xs, rtol=0, atol=1e-15)
    # ... and the master side sees x_s late
    xs_late = np.concatenate([np.full(d, xs[0]), xs[:-d]])
    assert_allclose(tr["master_zeta_x"], xm - ALPHA * xs_late, rtol=0, atol=1e-15)
    assert np.count_nonzero(tr["lost_master_slave"]) == 0


def test_lost_packets_are_held_and_marked():
    loss = 0.2
    p, parts = _parts(loss=loss, seed=3)
    tr = _run(p, parts)
    lost = tr["lost_slave_master"] > 0.5
    n = lost.size
    assert abs(lost.sum() - loss * n) < 4 * math.sqrt(n * loss * (1 - loss))
    xs_used = (tr["x_m_meas"] - tr["master_zeta_x"]) / ALPHA  # what the master side used
    idx = np.flatnonzero(lost[1:]) + 1
    assert_allclose(xs_used[idx], xs_used[idx - 1], rtol=0, atol=1e-15)  # held
    ok = np.flatnonzero(~lost)
    assert_allclose(xs_used[ok], tr["x_s_meas"][ok], rtol=0, atol=1e-15)  # fresh otherwise
    # seeded: the same seed gives the same losses, another seed others
    tr2 = _run(*_parts(loss=loss, seed=3))
    tr3 = _run(*_parts(loss=loss, seed=4))
    assert np.array_equal(tr2["lost_slave_master"], tr["lost_slave_master"])
    assert not np.array_equal(tr3["lost_slave_master"], tr["lost_slave_master"])


def test_sites_must_own_each_device_once():
    _, parts = _parts()
    ctrl = parts.sites[0].controller
    with pytest.raises(ParameterError, match="sites"):
        simulate_sites(parts.world, [Site("a", ctrl, [0])], parts.sensors,
                       parts.timing)
    with pytest.raises(ParameterError, match="position sensor"):
        simulate_sites(parts.world, parts.sites, parts.sensors[2:], parts.timing)
    with pytest.raises(ParameterError, match="period"):
        simulate_sites(parts.world, parts.sites, parts.sensors,
                       Timing(2e-3, 1e-4, 1.0))
