"""The control bound: eq. (6) keeps direction and bound; the applied command feeds the estimate
(anti-windup, physics notes A.5)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.actuation import GainActuation
from slidingmodes.control.saturation import ClipSaturation, NormSaturation, symmetric_clip
from slidingmodes.engine import simulate
from slidingmodes.errors import ParameterError
from slidingmodes.experiment.files import load_builtin


def test_norm_saturation_keeps_direction_and_bound(rng):
    sat = NormSaturation(3.0)
    for _ in range(500):
        u = rng.standard_normal(7) * rng.uniform(0.1, 10.0)
        v, active = sat.apply(u)
        n = np.linalg.norm(u)
        assert active == (n > 3.0)
        assert np.linalg.norm(v) <= 3.0 * (1 + 1e-15)
        if active:
            assert_allclose(np.linalg.norm(v), 3.0, rtol=1e-14)
            assert_allclose(v / np.linalg.norm(v), u / n, rtol=1e-13)  # same direction
        else:
            assert np.array_equal(v, u)


def test_clip_is_per_actuator(rng):
    sat = ClipSaturation([-1.0, -2.0], [1.0, 5.0])
    for _ in range(200):
        u = rng.uniform(-10, 10, 2)
        v, active = sat.apply(u)
        assert_allclose(v, np.clip(u, [-1, -2], [1, 5]))
        assert active == bool(np.any(v != u))
    with pytest.raises(ParameterError, match="upper"):
        ClipSaturation([1.0], [0.0])
    with pytest.raises(ParameterError, match="bound"):
        symmetric_clip([-1.0])
    with pytest.raises(ParameterError, match="bound"):
        NormSaturation(0.0)


class _WindupActuation(GainActuation):
    """A wrong actuation that reports the *requested* force as applied (what anti-windup avoids)."""

    def apply(self, tau, state=None):
        u = self.command(tau, state)
        ua, active = self.saturation.apply(u)
        return ua, tau, active


def test_applied_command_feeds_the_estimate_antiwindup():
    """The PZT starts at 21 um but the amplifier is limited to 52 V (20.8 um): saturated until
    x_r falls below 20.8 um (t ~ 1.3 s). Feeding the applied voltage back, the loop recovers at
    once; feeding the requested one, the estimate winds up and the release overshoots."""
    p = {"duration": 2.5, "u_max": 52.0, "contact_time": 100.0}

    def run(windup: bool):
        parts = load_builtin("pzt-force-limit").build(p)
        ctrl = parts.controller
        if windup:
            act = ctrl.actuation
            ctrl.actuation = _WindupActuation(act.gain, act.saturation)
        return simulate(parts.world, ctrl, parts.sensors, parts.timing,
                        tau_init=parts.tau_init, engine="reference")

    good, bad = run(False), run(True)
    for tr in (good, bad):
        assert np.max(tr["u"]) <= 52.0 and np.all(np.isfinite(tr["u"]))
        assert np.count_nonzero(tr["saturated"]) > 10000
    t = good["t"]
    after = t > 1.6
    e_good = np.max(np.abs(good["e_x_0"][after]))
    e_bad = np.max(np.abs(bad["e_x_0"][after]))
    assert e_good < 5e-9  # back on the reference within a few ms of the release
    assert e_bad > 20 * e_good
