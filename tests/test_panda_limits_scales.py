"""panda-limits at larger path_scale (issue 11, "Done when"): the compiled run over the whole
8.5 s holds every limit against its *declared* bound (no limit slips past it by more than the
health check's tolerance, analysis/health.limit_slip) and the preset's bounds on the true state
(max_joint_violation <= 0, |v|/v_max <= 1, |tau|/tau_max <= 1, the rate limit, the distances).
Before the insets, the strict box rule and the set-aside rule (docs/limits.md) 1.75 and 2.0 had
velocity limits past their bound by 1.3e-3-1.9e-2 rad/s and 2.0 joint 3 1.9e-5 rad past its
lower limit. A few seconds CPU each."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.analysis.health import limit_slip
from slidingmodes.errors import RankLossWarning
from slidingmodes.experiment.files import load_builtin

pytest.importorskip("pinocchio")


@pytest.mark.parametrize("scale", [1.75, 2.0])
def test_panda_limits_holds_its_limits_at_larger_path_scale(scale: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        res = load_builtin("panda-limits").run({"path_scale": scale,
                                                "compare_limits_off": False})
    tr = res.trajectory
    assert float(tr.t[-1]) >= 8.4
    assert limit_slip(tr) is None
    assert res.extra.get("failure") is None
    m = res.metrics
    assert m["max_joint_violation"] <= 0.0 and m["min_distance_margin"] >= 0.0
    assert m["max_velocity_ratio"] <= 1.0 and m["max_torque_ratio"] <= 1.0
    assert m["max_torque_rate"] <= 1000.0 * (1 + 1e-9)
    # the velocity limits brake before their declared bound (0.95 x URDF), not only within
    # the health check's tolerance
    gaps = [k for k in tr if k.startswith("gap_v")]
    assert max(float(np.max(tr[k])) for k in gaps) < 0.0
