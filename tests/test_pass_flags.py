"""Pass flags named after their metric (analysis.health.threshold_flags) and the panda
scenarios' flags: a run a bench engineer would reject fails (exit 3) and the reason gives the
measured values; a flag whose samples the run lacks is left out, never passed."""

from __future__ import annotations

import json
import math
from pathlib import Path

from slidingmodes.analysis.health import false_flags, threshold_flags
from slidingmodes.cli import main


def test_threshold_flags_leave_out_what_the_run_lacks_and_name_the_measured_values() -> None:
    m = {"a": 0.5, "b": math.nan, "c": None, "nested": {"x": 3.0}, "flag": True}
    flags = threshold_flags(m, [("a < 1", lambda v: v < 1), ("b < 1", lambda v: v < 1),
                                ("c < 1", lambda v: v < 1), ("missing < 1", lambda v: v < 1),
                                ("nested.x < 2", lambda v: v < 2), ("flag < 2", lambda v: v < 2)])
    assert flags == {"a < 1": True, "nested.x < 2": False}  # undefined, absent, bool: left out
    m["pass"] = flags
    assert false_flags(m) == "pass flags not met: nested.x < 2 (measured: nested.x = 3)"
    m["pass"] = {"a < 1": True}
    assert false_flags(m) is None
    m["pass"] = {"no chattering": False}  # not named after a metric: no measured value
    assert false_flags(m) == "pass flags not met: no chattering"


def _run(tmp: Path, name: str, *sets: str) -> tuple[int, dict, dict]:
    out = tmp / f"{name}-{len(list(tmp.iterdir()))}"
    rc = main(["run", name, *[a for s in sets for a in ("--set", s)], "--json",
               "--quiet", "--no-figures", "--out", str(out)])
    return (rc, json.loads((out / "metrics.json").read_text()),
            json.loads((out / "run.json").read_text()))


def test_panda_plane_fails_a_push_that_saturates_the_torques(tmp_path: Path) -> None:
    """A 1 MN push at 0.1 s: before these flags the run passed (exit 0) with the torques at their
    effort limits in 399 of 500 samples and the plane's recovery 200 % off its design."""
    rc, m, run = _run(tmp_path, "panda-plane", "push_force=1e6", "push_start=0.1", "duration=0.5")
    assert rc == 3 and m["status"] == "failed"
    assert m["pass"]["saturated_samples < 1 % of the samples"] is False
    assert m["pass"]["push_recovery_deviation.with_observer < 0.1"] is False
    assert m["saturated_samples"] > 300
    assert "saturated_samples = " in run["failure"]
    # the push window covers the rest of the run: no in-plane error after the transient there
    assert "in_plane_error_rms < 1 mm" not in m["pass"]


def test_panda_contact_flags(tmp_path: Path) -> None:
    """No contact within 0.5 s: only the flags the run has samples for. 2 N of force-sensor
    noise: the normal force is not tracked to 2 % (17 % measured) and the run fails."""
    rc, m, _ = _run(tmp_path, "panda-contact", "duration=0.5")
    assert rc == 0 and m["contact_time"] is None  # NaN in JSON: no contact
    assert set(m["pass"]) == {"saturated_samples < 1 % of the samples",
                              "no chattering (chattering index < 5 /s, every actuator)"}
    rc, m, run = _run(tmp_path, "panda-contact", "force_noise=2", "duration=2")
    assert rc == 3 and m["pass"]["force_error_rms_relative < 0.02"] is False
    assert m["force_error_rms_relative"] > 0.02 and "force_error_rms_relative = " in run["failure"]


def test_fivebar_task_fails_when_its_motors_sit_at_their_bound(tmp_path: Path) -> None:
    """tau_max = 0.01 N m: the motors are at their bound in 257 of 1000 samples (the default
    run: none), the run fails on that flag; the loop closure still holds (1.4e-15 m)."""
    rc, m, run = _run(tmp_path, "fivebar-task", "tau_max=0.01", "duration=1")
    assert rc == 3 and m["pass"]["saturated_samples < 1 % of the samples"] is False
    assert m["pass"]["max_constraint_error < 1 um"] is True
    assert "saturated_samples = " in run["failure"]
