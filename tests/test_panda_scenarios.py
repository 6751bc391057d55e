"""The Panda scenarios, shortened: what they must show (issue 3), their CLI, figures and the
backend switch. Full-length numbers come from ``slidingmodes run panda-plane`` / ``panda-contact``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ModelError, ParameterError, UnknownNameError
from slidingmodes.experiment.build_parts import world as make_world
from slidingmodes.experiment.files import load_builtin

pytestmark = pytest.mark.filterwarnings("ignore::slidingmodes.errors.RankLossWarning")

PLANE_SHORT = {
    "duration": 3.0, "push_start": 1.0, "push_duration": 0.2, "recovery_window": 0.5,
    "leave_start": 1.8, "leave_ramp": 0.3, "leave_end": 2.3, "transient_window": 0.8,
}
CONTACT_SHORT = {"duration": 3.0, "slide_start": 1.6, "slide_duration": 1.2,
                 "slide_length": 0.05}


@pytest.fixture(scope="module")
def plane_result() -> Any:
    return load_builtin("panda-plane").run(PLANE_SHORT)


@pytest.fixture(scope="module")
def contact_result() -> Any:
    return load_builtin("panda-contact").run(CONTACT_SHORT)


def _finite(m: Any) -> bool:
    if isinstance(m, dict):
        return all(_finite(v) for v in m.values())
    return isinstance(m, (int, float)) and math.isfinite(m)


def test_panda_plane_shows_what_it_must(plane_result: Any) -> None:
    m = plane_result.metrics
    assert _finite(m)
    # the plane holds to 1e-5 m outside the push window, also while the path leaves it
    assert m["max_constraint_error"] < 1e-5
    assert m["leave_constraint_error"] < 1e-5
    # ... while the lower level gives way along the normal by the path's excursion
    assert abs(m["leave_normal_error"] - 0.02) < 0.02 * 0.02
    # the rank report names the conflict: the hand level loses the plane's direction
    assert m["rank_loss"] == {"plane": 0, "hand": 1, "posture": 3}
    assert m["rank_loss_fraction"]["hand"] == 1.0
    tr = plane_result.trajectory
    assert np.all(tr["rank_loss_hand"] == 1.0)
    assert any("level 'hand' lost 1 of 3" in w for w in plane_result.extra["warnings"])
    # the push: transient only, recovered with the designed dynamics, cut >= 10x by the DOB
    peak = m["push_peak_error"]
    assert peak["without_observer"] > 1e-3
    assert m["push_reduction"] >= 10.0
    assert m["push_recovery_deviation"]["without_observer"] < 0.02
    # the in-plane error follows its designed transient
    assert m["in_plane_transient_deviation"] < 0.01
    assert m["fault_samples"] == 0 and m["saturated_samples"] == 0
    for k in ("q_0", "v_6", "tau_3", "p_ee_2", "e_plane_0"):
        assert k in tr and tr.specs[k].unit
    assert "without_observer" in plane_result.tables


def test_panda_contact_shows_what_it_must(contact_result: Any) -> None:
    m = contact_result.metrics
    assert _finite(m)
    assert m["mode_switches"] == 1 and 0.5 < m["contact_time"] < 1.5
    assert m["force_error_rms_relative"] < 0.02  # RMS normal-force error < 2 % of f_ref
    assert m["tangential_error_max"] < 1e-3  # tangential tracking error < 1 mm
    assert m["max_constraint_error"] < 1e-4
    # the compliant axis follows its design G e + e' = -Gamma g
    assert m["compliance_offset_max"] > 1e-5
    assert m["compliance_deviation"] < 0.1 * m["compliance_offset_max"]
    tr = contact_result.trajectory
    for k in ("q_0", "v_6", "tau_3", "F_e_2", "p_ee_2", "contact_contact"):
        assert k in tr


def test_figures_are_written(plane_result: Any, contact_result: Any, tmp_path: Path) -> None:
    for name, res in (("panda-plane", plane_result), ("panda-contact", contact_result)):
        paths = load_builtin(name).figures(res, tmp_path)
        assert paths and all(p.is_file() and p.stat().st_size > 10_000 for p in paths)


def test_cli_run_json_and_describe(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(["run", "panda-contact", "--set", "duration=1.3", "--set", "settle_time=0.1",
                 "--out", str(out), "--json", "--quiet", "--no-figures"])
    text = capsys.readouterr().out
    assert code == 0
    metrics = json.loads(text)
    assert "max_constraint_error" in metrics
    assert json.loads((out / "metrics.json").read_text())["max_constraint_error"] == \
        metrics["max_constraint_error"]
    assert main(["describe", "panda-plane"]) == 0
    desc = capsys.readouterr().out
    assert "rad" in desc and "push_force" in desc and "N" in desc
    assert main(["describe", "panda-contact"]) == 0
    assert "backend" in capsys.readouterr().out


def test_bad_parameters_fail_before_running(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "panda-contact", "--set", "backend=bullet", "--json"]) == 2
    assert "backend" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="D_plane"):
        load_builtin("panda-plane").parameters({"D_plane": 2500.0})
    with pytest.raises(UnknownNameError, match="panda_hand_tcp"):
        load_builtin("panda-contact").run({"frame": "panda_hnd", "duration": 0.01})


def test_backend_switch_uses_the_same_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = load_builtin("panda-contact")
    parts = sc.build({"duration": 0.01})
    exp = sc.experiment(sc.parameters({"duration": 0.01}))
    world = make_world(exp, parts.plant, parts.timing.integration_step, parts.tau_init,
                       parts.table)
    assert {"q", "v", "F_e", "p_ee"} <= set(world.sample(0.0, world.initial_state()))
    # without the MuJoCo backend the run stops with a clear error, before simulating
    em = sc.experiment(sc.parameters({"duration": 0.01, "backend": "mujoco"}))
    monkeypatch.setitem(sys.modules, "slidingmodes.sim.mujoco_backend", None)
    with pytest.raises(ModelError, match="backend 'mujoco' is not available"):
        make_world(em, parts.plant, parts.timing.integration_step, parts.tau_init, parts.table)
