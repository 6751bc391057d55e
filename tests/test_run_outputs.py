"""Output goes only where the user said, and a failed run says so (issue 13.2, 13.3)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slidingmodes.analysis.health import divergence, run_failure
from slidingmodes.cli import main
from slidingmodes.core.results import RunResult, ScenarioParams
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec
from slidingmodes.runs import slug

SHORT = ["--set", "duration=0.005", "--no-figures", "--quiet"]
#: a refusal before any work comes well within this (loading the scenario included)
BEFORE_WORK = 10.0


def test_slug_never_leaves_the_folder() -> None:
    assert slug("../../etc/passwd") == "etc-passwd"
    assert slug("pzt-force-limit") == "pzt-force-limit"
    assert slug("..") == "run" and slug("") == "run" and slug("/") == "run"
    assert len(slug("x" * 500)) == 64
    assert "/" not in slug("a/b\\c d") and ".." not in slug("a/../b")


def test_a_scenario_name_does_not_choose_the_folder(tmp_path: Path, monkeypatch: Any,
                                                    capsys: Any) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    src = work / "pzt.toml"
    assert main(["export", "pzt-force-limit", "--out", str(src)]) == 0
    text = src.read_text()
    assert 'name = "pzt-force-limit"' in text
    src.write_text(text.replace('name = "pzt-force-limit"', 'name = "../../escaped"', 1))
    assert main(["run", str(src), *SHORT]) == 0
    capsys.readouterr()
    assert not (tmp_path / "escaped").exists() and not any(tmp_path.glob("escaped*"))
    made = [p for p in (work / "runs").iterdir()]
    assert len(made) == 1 and made[0].name.startswith("escaped-")


@pytest.mark.parametrize("case", ["file", "below-file", "non-empty"])
def test_bad_out_is_refused_before_running(case: str, tmp_path: Path, capsys: Any) -> None:
    f = tmp_path / "a-file"
    f.write_text("x")
    full = tmp_path / "full"
    full.mkdir()
    (full / "old.png").write_text("stale")
    out = {"file": f, "below-file": f / "run", "non-empty": full}[case]
    t0 = time.perf_counter()
    code = main(["run", "pzt-force-limit", "--out", str(out), "--quiet"])  # full run if not refused
    assert code == 2 and time.perf_counter() - t0 < BEFORE_WORK
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err
    assert f.read_text() == "x" and (full / "old.png").read_text() == "stale"


def test_overwrite_replaces_the_folder_entirely(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale_figure.png").write_text("from an earlier run")
    assert main(["run", "pzt-force-limit", *SHORT, "--out", str(out), "--overwrite"]) == 0
    capsys.readouterr()
    assert not (out / "stale_figure.png").exists()
    assert (out / "metrics.json").is_file() and (out / "run.json").is_file()
    assert json.loads((out / "run.json").read_text())["status"] == "ok"


def test_export_and_report_out_are_not_overwritten_silently(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "x.toml"
    out.write_text("mine")
    assert main(["export", "pzt-force-limit", "--out", str(out)]) == 2
    assert out.read_text() == "mine"
    assert main(["export", "pzt-force-limit", "--out", str(out), "--overwrite"]) == 0
    assert "[parameters]" in out.read_text()
    run = tmp_path / "run"
    assert main(["run", "pzt-force-limit", *SHORT, "--out", str(run)]) == 0
    page = tmp_path / "page.html"
    page.write_text("mine")
    assert main(["report", str(run), "--out", str(page)]) == 2
    assert page.read_text() == "mine"
    assert main(["report", str(run), "--out", str(page), "--overwrite"]) == 0
    assert "<html" in page.read_text().lower()
    capsys.readouterr()


def test_a_run_faulted_throughout_exits_3_and_says_why(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "run"
    code = main(["run", "pzt-force-limit", "--set", "duration=0.005", "--set", "fault_start=0",
                 "--set", "fault_duration=1", "--no-figures", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3
    assert "run failed: every control sample was faulted" in err
    info = json.loads((out / "run.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert info["status"] == "failed" and "faulted" in info["failure"]
    assert metrics["status"] == "failed" and metrics["reason"] == info["failure"]


def _result(channels: dict[str, np.ndarray], metrics: dict[str, Any]) -> RunResult:
    specs = {"t": ChannelSpec("s", "time"), "x": ChannelSpec("m", "position (true)"),
             "x_meas": ChannelSpec("m", "measured position")}
    traj = Trajectory(channels, specs)
    return RunResult("test", ScenarioParams(), traj, metrics, {})


def test_divergence_is_the_integrators_not_a_sensor_fault() -> None:
    t = np.linspace(0.0, 1.0, 11)
    x = np.zeros(11)
    x[6:] = np.nan
    meas = np.zeros(11)
    meas[2:4] = np.nan  # a sensor fault the controller handled: not divergence
    ok = _result({"t": t, "x": np.zeros(11), "x_meas": meas, "fault": np.zeros(11)}, {"a": 1.0})
    assert run_failure(ok) is None
    bad = _result({"t": t, "x": x, "x_meas": meas, "fault": np.zeros(11)}, {"a": 1.0})
    reason = run_failure(bad)
    assert reason is not None and "diverged at t = 0.6 s" in reason and "'x'" in reason
    assert "integrator" in reason and "sensor" not in reason
    huge = np.zeros(11)
    huge[3:] = 1e9
    assert "beyond" in (divergence(Trajectory({"t": t, "x": huge},
                                             {"x": ChannelSpec("m", "x")})) or "")
    nan_metrics = _result({"t": t, "x": np.zeros(11)}, {"a": math.nan, "b": None})
    assert "metrics could not be computed" in (run_failure(nan_metrics) or "")
