"""The sweep store cannot lie (issue 13.9): resumed runs are verified, another plan is refused
unless extended, the table covers every run on disk, a lock keeps two sweeps apart, and killed
workers leave no temporary folders."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ParameterError
from slidingmodes.sweep import store
from slidingmodes.sweep.plan import build_plan
from slidingmodes.sweep.runner import TEMP_PREFIX, remove_stale_temp_folders, run_sweep
from test_sweep import Quadratic


def _sweep(plan: Any, out: Path, **kw: Any) -> Any:
    return run_sweep(plan, out, workers=1, processes=False, metric_figures=False, **kw)


def test_a_done_marker_without_its_metrics_is_run_again(tmp_path: Path) -> None:
    plan = build_plan(Quadratic(), {"x": [1.0, 2.0, 3.0]})
    assert _sweep(plan, tmp_path).done == 3
    victim = store.run_dir(tmp_path, plan.runs[1].run_id)
    (victim / "metrics.json").unlink()
    (store.run_dir(tmp_path, plan.runs[2].run_id) / "metrics.json").write_text("{trunc")
    s = _sweep(plan, tmp_path)
    assert (s.skipped, s.done) == (1, 2)
    assert (victim / "metrics.json").is_file()
    df = pd.read_parquet(tmp_path / "results.parquet")
    assert list(df["status"]) == ["ok"] * 3 and list(df["y"]) == [2.0, 8.0, 18.0]


def test_another_plan_is_refused_and_extend_keeps_every_run(tmp_path: Path) -> None:
    sc = Quadratic()
    first = build_plan(sc, {"x": [1.0, 2.0]}, seeds=2)
    assert _sweep(first, tmp_path).done == 4
    other = build_plan(sc, {"x": [1.0, 5.0]}, seeds=2)
    with pytest.raises(ParameterError, match="--extend"):
        _sweep(other, tmp_path)
    with pytest.raises(ParameterError, match="fixed values"):
        _sweep(build_plan(sc, {"x": [5.0]}, seeds=2, fixed={"k": 3.0}), tmp_path, extend=True)
    s = _sweep(other, tmp_path, extend=True)  # x = 5 added; the stored x = 2 stays
    assert (s.total, s.skipped, s.done) == (6, 4, 2)
    df = pd.read_parquet(tmp_path / "results.parquet")
    assert sorted(set(df["x"])) == [1.0, 2.0, 5.0] and len(df) == 6
    on_disk = {p.name for p in (tmp_path / "runs").iterdir()}
    assert set(df["run_id"]) == on_disk
    more = _sweep(build_plan(sc, {"x": [1.0]}, seeds=3), tmp_path, extend=True)
    assert (more.total, more.done) == (9, 3)  # seed 2 for every stored x


def test_a_second_sweep_of_a_locked_folder_exits_2(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "sweep"
    plan = build_plan(Quadratic(), {"x": [1.0]})
    with store.locked(out):
        with pytest.raises(ParameterError, match=r"\.sweep\.lock"):
            _sweep(plan, out)
        code = main(["sweep", "pzt-force-limit", "--grid", "F_r=8", "--out", str(out),
                     "--quiet"])
        assert code == 2
        assert ".sweep.lock" in capsys.readouterr().err
    assert _sweep(plan, out).done == 1  # released with the block


class KilledWhileWriting(Quadratic):
    """Kills its worker process while its run folder is being written (in a figure)."""

    name = "test-killed-writing"

    def figures(self, result: Any, outdir: Path) -> list[Path]:
        if result.params.x == 2.0:
            os._exit(3)
        return []


def test_killed_workers_leave_no_temporary_folders(tmp_path: Path, monkeypatch: Any) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))  # the worker processes' temporary folder
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    stale = tmp / f"{TEMP_PREFIX}999999999-abc"  # a pid that cannot be alive
    stale.mkdir()
    live = tmp / f"{TEMP_PREFIX}{os.getpid()}-abc"
    live.mkdir()
    assert remove_stale_temp_folders() == 1 and not stale.exists() and live.exists()
    live.rmdir()
    plan = build_plan(KilledWhileWriting(), {"x": [1.0, 2.0, 3.0]})
    s = run_sweep(plan, tmp_path / "sweep", workers=2, figures=True, metric_figures=False)
    assert (s.done, s.failed) == (2, 1)
    assert list(tmp.glob(f"{TEMP_PREFIX}*")) == []
