"""TeleoperatorWorld.measured_q (the sites' loop's measured configuration, every control step):
the five-bar's closed configuration from the two base encoders against the true joint state the
integrated constrained dynamics reached, and its NaN cases."""

from __future__ import annotations

import math
import warnings

import numpy as np

from slidingmodes.engine import simulate_sites
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning


def _built():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        return load_builtin("bilateral-xy").build({"duration": 0.2})


def _view(q1: float, q2: float, xs: tuple[float, float]) -> dict[str, np.ndarray]:
    return {"q_a1": np.array([q1]), "q_a2": np.array([q2]), "x_s_x": np.array([xs[0]]),
            "x_s_y": np.array([xs[1]])}


def test_measured_q_is_the_true_closed_configuration_along_a_run() -> None:
    p = _built()
    tr = simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, tau_init=p.tau_init)
    q_true = np.column_stack([tr[f"q_{i}"] for i in range(4)])
    assert np.ptp(q_true[:, 1]) > 1e-4  # the elbows moved: not only the home posture
    for k in range(0, tr.n, 37):
        xs = (float(tr["x_s_x"][k]), float(tr["x_s_y"][k]))
        q = p.world.measured_q(_view(q_true[k, 0], q_true[k, 2], xs))
        # the dynamics keep the loop closed to rounding (Baumgarte): the elbows agree closely
        np.testing.assert_allclose(q[:4], q_true[k], rtol=0, atol=1e-10)
        assert q[4] == xs[0] and q[5] == xs[1]


def test_measured_q_nan_when_the_encoders_read_nan_or_the_loop_cannot_close() -> None:
    w = _built().world
    c = math.acos(1.0 / 3.0)  # the elbows coincide: (-l_b + l_1 / 3, l_1 sin c) both
    for q1, q2 in ((math.nan, 1.2), (1.9, math.inf), (c, math.pi - c)):
        q = w.measured_q(_view(q1, q2, (1e-3, -2e-3)))
        assert q.shape == (6,) and np.all(np.isnan(q[:4]))
        assert q[4] == 1e-3 and q[5] == -2e-3
