"""The run path's shortcuts give what the plain definitions give (issue 9, target 4: a Monte
Carlo seed's work outside the loop).

* :func:`~slidingmodes.analysis.health.divergence` screens each channel with a sum (or its max
  and min) before looking at the samples: a channel is passed over only when no sample can be
  bad, and an overflowing sum of finite samples is not taken for a divergence;
* :func:`~slidingmodes.analysis.chatter.actuator_health` uses the channels in place (no copies)
  when no sample is faulted or non-finite: the same numbers as the definitions on copies;
* :func:`~slidingmodes.runs.write_run` writes the verdict its caller already has.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from slidingmodes.analysis.chatter import (
    actuator_health,
    bound_active,
    chattering_index,
    oscillation_frequency,
)
from slidingmodes.analysis.health import divergence
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec
from slidingmodes.experiment.files import load_builtin
from slidingmodes.runs import write_run

SPECS = {"t": ChannelSpec("s", "time"), "x": ChannelSpec("m", "position (true)"),
         "f": ChannelSpec("N", "force (true)")}


def _traj(x: np.ndarray, f: np.ndarray) -> Trajectory:
    return Trajectory({"t": np.arange(x.size) * 0.1, "x": x, "f": f}, SPECS)


def test_divergence_screen_finds_what_the_samples_show() -> None:
    warnings.simplefilter("error")  # the screen's overflowing sum must not warn (a run's record)
    n = 50
    zeros = np.zeros(n)
    big = np.full(n, 1e308)  # finite samples whose sum overflows: not a divergence
    assert divergence(_traj(zeros, big)) is None
    f = zeros.copy()
    f[7] = np.inf
    why = divergence(_traj(zeros, f))
    assert why is not None and "'f'" in why and "non-finite" in why and "t = 0.7 s" in why
    x = zeros.copy()
    x[3] = -np.inf  # a position: infinite is non-finite (not "beyond")
    why = divergence(_traj(x, zeros))
    assert why is not None and "'x'" in why and "non-finite" in why and "t = 0.3 s" in why
    x = zeros.copy()
    x[12:] = -2e6  # finite, beyond EXPLODED
    why = divergence(_traj(x, zeros))
    assert why is not None and "beyond 1e+06 m" in why and "t = 1.2 s" in why
    x[12:] = 9e5  # within: nothing
    assert divergence(_traj(x, big)) is None


def _command(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(4)
    t = np.arange(n) * 1e-3
    req = 2.0 * np.sin(2 * np.pi * 3.0 * t) + 0.05 * rng.standard_normal(n)
    return {"t": t, "u": np.clip(req, -1.5, 1.5), "u_req": req}


def _definitions(t: np.ndarray, u: np.ndarray, req: np.ndarray) -> dict[str, float]:
    uc, rc = np.column_stack([u.copy()]), np.column_stack([req.copy()])
    return {"saturation_fraction": float(bound_active(uc, rc)[0]),
            "chattering_index": float(chattering_index(t.copy(), uc)[0]),
            "oscillation_frequency": float(oscillation_frequency(t.copy(), uc)[0])}


def test_actuator_health_in_place_equals_the_definitions_on_copies() -> None:
    ch = _command(3001)
    want = _definitions(ch["t"], ch["u"], ch["u_req"])
    assert want["saturation_fraction"] > 0.1 and want["oscillation_frequency"] > 0
    assert actuator_health(ch) == {"u": want}  # no fault channel
    assert actuator_health({**ch, "fault": np.zeros(3001)}) == {"u": want}  # none faulted
    fault = np.zeros(3001)
    fault[100:140] = 1.0  # faulted samples are left out: the definitions on the others
    keep = fault == 0
    assert actuator_health({**ch, "fault": fault}) == {
        "u": _definitions(ch["t"][keep], ch["u"][keep], ch["u_req"][keep])}
    u = ch["u"].copy()
    u[5] = np.nan  # a non-finite sample is left out too
    good = np.isfinite(u)
    assert actuator_health({**ch, "u": u}) == {
        "u": _definitions(ch["t"][good], u[good], ch["u_req"][good])}
    # a second run of the same length (the kept window) gives the same numbers again
    assert actuator_health(ch) == {"u": want}


def test_write_run_writes_the_callers_verdict(tmp_path: Path) -> None:
    sc = load_builtin("pzt-force-limit")
    ch = _command(101)
    traj = Trajectory(ch, {"t": ChannelSpec("s", "time")})
    result = RunResult("pzt-force-limit", sc.parameters({"duration": 0.01}), traj,
                       {"a": 1.0}, {})
    write_run(sc, result, tmp_path / "told", figures=False, report=False,
              failure="pass flags not met: told")
    info = json.loads((tmp_path / "told" / "run.json").read_text())
    assert info["status"] == "failed" and info["failure"] == "pass flags not met: told"
    metrics = json.loads((tmp_path / "told" / "metrics.json").read_text())
    assert metrics["reason"] == "pass flags not met: told" and metrics["a"] == 1.0
    write_run(sc, result, tmp_path / "judged", figures=False, report=False)  # judged here
    assert json.loads((tmp_path / "judged" / "run.json").read_text())["status"] == "ok"
