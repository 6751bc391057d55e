"""Sweeps on Dask: plan validation, results against known answers, failures, resume after a kill.

A synthetic scenario with a closed-form metric (y = k x^2, a seeded normal draw) checks the table
and the failure handling on an in-process cluster; the kill-and-restart check drives the real CLI
on pzt-force-limit (shortened) in a subprocess with two worker processes, kills the whole process
group with SIGKILL once about half the runs are done, and restarts it.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from numpy.testing import assert_allclose

from slidingmodes.cli import main
from slidingmodes.core.results import RunResult, ScenarioParams
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import MetricSpec
from slidingmodes.errors import ConfigError, ParameterError, UnknownNameError
from slidingmodes.experiment.scenario import Scenario, param
from slidingmodes.sweep import runner
from slidingmodes.sweep.plan import build_plan, parse_grid, parse_grid_values
from slidingmodes.sweep.resolve import resolve_scenario
from slidingmodes.sweep.results import flatten_numeric
from slidingmodes.sweep.runner import LOOPBACK, run_sweep

RTOL = 1e-12  # the synthetic metric is computed in closed form


class QuadParams(ScenarioParams):
    x: float = param(1.0, "m", "input x", ge=-100, le=100)
    k: float = param(2.0, "1/m", "coefficient k of y = k x^2")
    seed: int = param(0, "1", "seed of the normal draw")
    fail_at: float = param(1e9, "m", "the run raises when x >= fail_at")


class Quadratic(Scenario):
    """Not registered: handed to the sweep as an object."""

    name = "test-quadratic"
    summary = "y = k x^2 and a seeded normal draw"
    Params = QuadParams

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        if p.x >= p.fail_at:
            raise RuntimeError(f"x = {p.x} reached fail_at = {p.fail_at}")
        t = np.linspace(0.0, 1.0, 5)
        traj = Trajectory({"t": t, "y": p.k * p.x**2 * t})
        metrics = {"y": p.k * p.x**2, "draw": float(np.random.default_rng(p.seed).normal()),
                   "positive": p.x > 0, "count": 3, "undefined": None,
                   "nested": {"a": 2 * p.x, "pair": [p.x, -p.x]}, "label": "text"}
        specs = {"y": MetricSpec("m", "k x^2"), "draw": MetricSpec("1", "N(0,1) draw"),
                 "positive": MetricSpec("1", "x > 0"), "count": MetricSpec("1", "three"),
                 "undefined": MetricSpec("1", "never defined"),
                 "nested": MetricSpec("m", "2x and (x, -x)"), "label": MetricSpec("1", "text")}
        return RunResult(self.name, p, traj, metrics, specs)


class Killer(Quadratic):
    """Kills its worker process at x = 2 (a crash no exception handler sees)."""

    name = "test-killer"

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        if p.x == 2.0:
            os._exit(3)
        return super().execute(p, progress)


def test_parse_grid_values() -> None:
    assert parse_grid_values("F_r", "8,11.5,15,22.5") == [8, 11.5, 15, 22.5]
    assert parse_grid_values("b", "true,false") == [True, False]
    assert parse_grid_values("w", "[1,2],[3,4]") == [[1, 2], [3, 4]]
    assert parse_grid_values("law", "linear,relay") == ["linear", "relay"]
    assert parse_grid(["F_r=8,9", "T=1e-4"]) == {"F_r": [8, 9], "T": [1e-4]}
    for bad in (["F_r"], ["F_r="], ["=1,2"], ["F_r=1", "F_r=2"], ["law=a,,b"]):
        with pytest.raises(ParameterError):
            parse_grid(bad)


def test_plan_validation() -> None:
    sc = Quadratic()
    plan = build_plan(sc, {"x": [1, 2], "k": [0.5]}, seeds=3, fixed={"fail_at": 5.0})
    assert len(plan.runs) == 6 and plan.swept_names == ["x", "k", "seed"]
    assert [(r.swept["x"], r.swept["seed"]) for r in plan.runs] == \
        [(1.0, 0), (1.0, 1), (1.0, 2), (2.0, 0), (2.0, 1), (2.0, 2)]
    assert len({r.run_id for r in plan.runs}) == 6
    # ids are stable across plans and depend on every parameter
    again = build_plan(sc, {"x": [1, 2], "k": [0.5]}, seeds=3, fixed={"fail_at": 5.0})
    assert [r.run_id for r in again.runs] == [r.run_id for r in plan.runs]
    other = build_plan(sc, {"x": [1, 2], "k": [0.5]}, seeds=3, fixed={"fail_at": 6.0})
    assert not {r.run_id for r in other.runs} & {r.run_id for r in plan.runs}

    with pytest.raises(UnknownNameError) as e:
        build_plan(sc, {"xx": [1]})
    assert e.value.suggestions[0] == "x" and "valid" in str(e.value)
    with pytest.raises(ParameterError, match="'x'"):
        build_plan(sc, {"x": [1, 200]})  # 200 > le=100, found before any run
    with pytest.raises(ParameterError, match="not both"):
        build_plan(sc, {"x": [1]}, fixed={"x": 2})
    with pytest.raises(ParameterError, match="distinct"):
        build_plan(sc, {"x": [1, 1.0]})
    with pytest.raises(ParameterError, match="seed"):
        build_plan(sc, {"seed": [1, 2]}, seeds=2)

    class NoSeed(Scenario):
        name, summary = "no-seed", "a scenario without seed"

        class Params(ScenarioParams):
            a: float = param(1.0, "1", "a")

        def execute(self, p: Any, progress: Any = None) -> RunResult:  # pragma: no cover
            raise NotImplementedError

    with pytest.raises(ParameterError, match="no 'seed' parameter"):
        build_plan(NoSeed(), {"a": [1, 2]}, seeds=3)
    assert len(build_plan(NoSeed(), {"a": [1, 2]}, seeds=1).runs) == 2

    # a plan too large to validate and hold is refused before any run is validated
    from slidingmodes.sweep.plan import MAX_RUNS

    with pytest.raises(ParameterError, match=f"at most {MAX_RUNS} runs.*2 x x 1000000 seeds"):
        build_plan(sc, {"x": [1, 2]}, seeds=10**6)
    with pytest.raises(ParameterError, match=r"'--grid' = 1000000 .*1000 x x 1000 k"):
        build_plan(sc, {"x": list(range(1000)), "k": list(range(1000))})


def test_flatten_numeric() -> None:
    f = flatten_numeric({"a": 1, "b": {"c": 2.5, "d": [1, 2]}, "e": None, "s": "x",
                         "long": list(range(100)), "ok": True})
    assert set(f) == {"a", "b.c", "b.d.0", "b.d.1", "e", "ok"} and np.isnan(f["e"])


def test_sweep_table_failures_and_resume_in_process(tmp_path: Path) -> None:
    sc = Quadratic()
    xs, seeds = [-1.0, 0.5, 2.0, 3.0], 2
    plan = build_plan(sc, {"x": xs, "k": [1.5, 2.0]}, seeds=seeds, fixed={"fail_at": 2.5})
    seen: list[tuple[int, int, int]] = []
    s = run_sweep(plan, tmp_path, workers=2, processes=False, progress=lambda *a: seen.append(a))
    n = len(plan.runs)
    n_fail = 2 * seeds  # x = 3 >= fail_at for both k
    assert (s.total, s.skipped, s.done, s.failed) == (n, 0, n - n_fail, n_fail)
    assert seen[0] == (0, 0, n) and seen[-1] == (n - n_fail, n_fail, 0) and len(seen) == n + 1

    df = pd.read_parquet(tmp_path / "results.parquet")
    assert len(df) == n and list(df["run_id"]) == [r.run_id for r in plan.runs]
    ok = df[df.status == "ok"]
    assert_allclose(ok["y"], ok["k"] * ok["x"] ** 2, rtol=RTOL, atol=0)
    assert_allclose(ok["nested.a"], 2 * ok["x"], rtol=RTOL, atol=0)
    assert_allclose(ok["nested.pair.1"], -ok["x"], rtol=RTOL, atol=0)
    expected_draw = [np.random.default_rng(int(sd)).normal() for sd in ok["seed"]]
    assert_allclose(ok["draw"], expected_draw, rtol=RTOL, atol=0)
    assert df["undefined"].isna().all() and "label" not in df
    assert df["x"].dtype == float and df["seed"].dtype == np.int64
    failed = df[df.status == "failed"]
    assert set(failed["x"]) == {3.0} and len(failed) == n_fail
    assert all(e.startswith("RuntimeError: x = 3.0 reached fail_at") for e in failed["error"])
    assert failed["y"].isna().all()
    fid = failed["run_id"].iloc[0]
    assert "Traceback" in (tmp_path / "runs" / fid / "error.txt").read_text()
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "y.png" in figs and "nested.pair.0.png" in figs

    # the sweep's page: one row per run, links to the run reports, metric ranges
    from test_report import parse

    assert main(["report", str(tmp_path)]) == 0
    page = parse(tmp_path / "report.html")
    runs_rows = page.tables["runs"][1:]
    assert [r[0] for r in runs_rows] == list(df["run_id"])
    assert [r[-2] for r in runs_rows] == list(df["status"])
    linked = [h for h in page.links if h.endswith("/report.html")]
    assert len(linked) == n - n_fail and all((tmp_path / unquote(h)).is_file() for h in linked)
    ranges = {r[0]: r for r in page.tables["metric-ranges"][1:]}
    assert ranges["count"][1:4] == ["3", "3", "3"] and ranges["undefined"][4] == f"0/{n - n_fail}"
    assert main(["report", str(tmp_path), "--compare", str(tmp_path)]) == 2

    markers = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*/done.json")}
    assert len(markers) == n
    s2 = run_sweep(plan, tmp_path, workers=2, processes=False, metric_figures=False)
    assert (s2.skipped, s2.done, s2.failed, s2.failed_total) == (n, 0, 0, n_fail)
    assert {p: p.stat().st_mtime_ns for p in markers} == markers
    # the failed runs only, when asked; here they fail again, the others stay untouched
    s3 = run_sweep(plan, tmp_path, workers=2, processes=False, retry_failed=True,
                   metric_figures=False)
    assert (s3.skipped, s3.failed) == (n - n_fail, n_fail)
    changed = {p for p in markers if p.stat().st_mtime_ns != markers[p]}
    assert {p.parent.name for p in changed} == set(failed["run_id"])


def test_a_run_that_kills_its_worker_is_recorded_and_the_others_finish(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # two runs a task (one task per worker): the batch that holds x = 2 dies with its worker,
    # and its runs are then run again alone after the rest, so that only x = 2 is lost
    monkeypatch.setattr(runner, "BATCHES_PER_WORKER", 1)
    assert runner.batch_size(4, 2) == 2
    plan = build_plan(Killer(), {"x": [1.0, 2.0, 3.0, 4.0]})
    s = run_sweep(plan, tmp_path, workers=2, metric_figures=False)  # worker processes
    assert (s.done, s.failed) == (3, 1)
    df = pd.read_parquet(tmp_path / "results.parquet").set_index("x")
    assert df.loc[2.0, "status"] == "failed" and df.loc[2.0, "error"].startswith("KilledWorker")
    assert (df.loc[[1.0, 3.0, 4.0], "status"] == "ok").all()
    assert_allclose(df.loc[[1.0, 3.0, 4.0], "y"], 2.0 * np.array([1.0, 9.0, 16.0]), rtol=RTOL,
                    atol=0)


def test_batch_size() -> None:
    """One run a task for a short plan, several for a long one, never more than MAX_BATCH, and
    at least BATCHES_PER_WORKER tasks per worker while that allows more than one run a task."""
    assert runner.batch_size(0, 2) == 1 and runner.batch_size(15, 2) == 1
    assert runner.batch_size(16, 2) == 2 and runner.batch_size(40, 2) == 5
    assert runner.batch_size(1000, 2) == runner.MAX_BATCH == runner.batch_size(10**5, 64)
    for n, w in [(40, 2), (100, 3), (1000, 16)]:
        b = runner.batch_size(n, w)
        assert b == 1 or -(-n // b) >= runner.BATCHES_PER_WORKER * w


def test_sweep_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    base = ["sweep", "pzt-force-limit", "--out", str(out)]
    assert main([*base, "--grid", "F_x=1,2"]) == 2
    err = capsys.readouterr().err
    assert "unknown parameter of 'pzt-force-limit' 'F_x'" in err and "F_r" in err
    assert main([*base, "--grid", "F_r=8,-1"]) == 2
    assert "'F_r'" in capsys.readouterr().err
    assert main([*base, "--grid", "F_r"]) == 2
    assert "PARAM=v1,v2" in capsys.readouterr().err
    assert main([*base, "--grid", "F_r=8", "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main([*base, "--grid", "F_r=8", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    many = (os.cpu_count() or 1) + 1  # more local workers than cores: refused, nothing started
    assert main([*base, "--grid", "F_r=8", "--workers", str(many)]) == 2
    assert f"'--workers' = {many}" in (err := capsys.readouterr().err) and "--scheduler" in err
    assert main([*base, "--seeds", str(10**12)]) == 2
    assert "split it into several sweeps" in capsys.readouterr().err
    assert main([*base, "--grid", "F_r=8", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "study.toml"), "--out", str(out), "--grid", "F_r=8"]) == 2
    assert "study.toml" in capsys.readouterr().err
    assert not out.exists()  # nothing started
    with pytest.raises(ConfigError):
        resolve_scenario(tmp_path / "x.toml")

    # an unreachable scheduler: a clear error within 10 s
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    t0 = time.monotonic()
    rc = main([*base, "--grid", "F_r=8", "--set", "duration=0.01", "--scheduler",
               f"tcp://127.0.0.1:{port}"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert rc == 1 and "cannot reach the Dask scheduler" in err and "Traceback" not in err
    assert elapsed < 10.0
    assert not out.exists()  # nothing written either
    assert main([*base, "--grid", "F_r=8", "--scheduler", "no-port-here"]) == 2
    assert "tcp://HOST:PORT" in capsys.readouterr().err


def test_local_cluster_listens_on_loopback_only() -> None:
    import psutil

    from slidingmodes.sweep.runner import connect

    me = psutil.Process()
    before = {c.laddr for c in me.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}
    with connect(workers=2, processes=False) as client:
        info = client.scheduler_info()
        listening = [c.laddr for c in me.net_connections(kind="inet")
                     if c.status == psutil.CONN_LISTEN and c.laddr not in before]
    addresses = [info["address"], *info["workers"]]
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
    assert len(listening) >= 3 and all(a.ip == "127.0.0.1" for a in listening), listening


def test_sweep_refuses_a_scheduler_without_workers(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, **LOOPBACK) as cluster:
        rc = main(["sweep", "pzt-force-limit", "--grid", "F_r=8", "--out", str(tmp_path / "s"),
                   "--scheduler", cluster.scheduler_address, "--quiet"])
    assert rc == 1 and "has no workers" in capsys.readouterr().err


def test_sweep_on_an_existing_scheduler(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, **LOOPBACK) as cluster:
        rc = main(["sweep", "pzt-force-limit", "--grid", "F_r=11.5,22.5", "--set", "duration=0.4",
                   "--set", "x_r_omega=20", "--set", "C=8000", "--set", "contact_time=0.157",
                   "--scheduler", cluster.scheduler_address, "--out", str(tmp_path), "--quiet", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 2 and summary["failed"] == 0
    df = pd.read_parquet(tmp_path / "results.parquet")
    # physics: the 11.5 N limit is reached (force mode) and held; 22.5 N is never reached and
    # the load cell sees k_e (x_r - x_e) = 10 N/um (21 - 19.3) um = 17 N
    lim, free = df.set_index("F_r").loc[11.5], df.set_index("F_r").loc[22.5]
    assert lim["samples_force_mode"] > 0 and lim["rms_force_error_limited"] < 0.1
    assert free["samples_force_mode"] == 0
    assert_allclose(free["max_F_e"], 17.0, rtol=0.02, atol=0)  # 16.8: x lags x_r at 20 rad/s


def test_sweep_of_a_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    example = tmp_path / "file" / "pzt_force_limit.toml"
    assert main(["export", "pzt-force-limit", "--out", str(example)]) == 0
    rc = main(["sweep", str(example), "--grid", "F_r=11.5,22.5", "--set", "duration=0.4",
               "--set", "x_r_omega=20", "--set", "C=8000", "--set", "contact_time=0.157",
               "--workers", "1",
               "--out", str(tmp_path / "sweep"), "--quiet", "--json"])
    # (the file's scenario object travels to a worker process)
    assert rc == 0, capsys.readouterr().err
    df = pd.read_parquet(tmp_path / "sweep" / "results.parquet").set_index("F_r")
    assert (df["status"] == "ok").all() and len(df) == 2
    assert df.loc[11.5, "samples_force_mode"] > 0 and df.loc[22.5, "samples_force_mode"] == 0
    assert_allclose(df.loc[22.5, "max_F_e"], 17.0, rtol=0.02, atol=0)  # k_e (x_r - x_e)
    plan = json.loads((tmp_path / "sweep" / "sweep.json").read_text())
    assert plan["scenario_ref"] == str(example)


def _sweep_cmd(out: Path, duration: float) -> list[str]:
    return [sys.executable, "-m", "slidingmodes", "sweep", "pzt-force-limit",
            "--grid", "F_r=8,11.5,15,22.5", "--seeds", "3", "--workers", "2",
            "--set", f"duration={duration}", "--set", "contact_time=4.8",
            "--set", "position_noise=1e-9", "--out", str(out), "--json"]


def _markers(out: Path) -> dict[str, tuple[int, str]]:
    return {p.parent.name: (p.stat().st_mtime_ns, p.read_text())
            for p in (out / "runs").glob("*/done.json")}


def _kill_after(cmd: list[str], out: Path, n_kill: int) -> int:
    """Start the sweep, SIGKILL its whole process group once n_kill runs are done."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, env=env)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if out.joinpath("runs").is_dir() and len(_markers(out)) >= n_kill:
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        for _ in range(200):  # the workers go with the group
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
    return len(_markers(out))


def test_sweep_killed_and_restarted_does_not_rerun_finished_runs(tmp_path: Path) -> None:
    total = 12
    for attempt, duration in enumerate((16.0, 32.0)):  # the limit is reached from 7 s on
        out = tmp_path / f"sweep{attempt}"
        n_done = _kill_after(_sweep_cmd(out, duration), out, n_kill=total // 2)
        if n_done < total:
            break
    assert 0 < n_done < total, f"the sweep finished before it could be killed ({n_done} runs)"
    before = _markers(out)

    res = subprocess.run(_sweep_cmd(out, duration), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads(res.stdout)
    assert summary["skipped"] == len(before) and summary["done"] == total - len(before)
    after = _markers(out)
    assert len(after) == total
    assert {k: after[k] for k in before} == before  # finished runs untouched

    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == total and (df.status == "ok").all()
    assert sorted(zip(df.F_r, df.seed)) == sorted((f, s) for f in (8, 11.5, 15, 22.5)
                                                  for s in range(3))
    for fr, g in df.groupby("F_r"):
        assert g["max_F_e"].nunique() == 3  # the seed reaches the sensor noise
        if fr < 17:  # limit below the 17 N of position tracking: force mode holds F_r
            assert (g["samples_force_mode"] > 0).all()
            assert (g["rms_force_error_limited"] < 0.1).all()
        else:
            assert (g["samples_force_mode"] == 0).all()
            assert_allclose(g["max_F_e"], 17.0, rtol=0.01, atol=0)
    meta = json.loads(pq.read_schema(out / "results.parquet").metadata[b"slidingmodes"])
    assert len(list((out / "figures").glob("*.png"))) == len(meta["metric_columns"])


def test_sweep_refuses_a_server_that_is_not_a_dask_scheduler(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Something listens at the address but answers garbage (here a frame header announcing
    2.6 EiB): a clear error that says so, exit 1, nothing written."""
    import struct
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def serve() -> None:
        for _ in range(2):  # the plain probe, then Dask's connection
            try:
                c, _ = srv.accept()
            except OSError:
                return
            c.sendall(struct.pack("Q", 3 * 10**18) + b"garbage")
            time.sleep(0.5)
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    out = tmp_path / "s"
    try:
        rc = main(["sweep", "pzt-force-limit", "--out", str(out), "--grid", "F_r=8",
                   "--scheduler", f"tcp://127.0.0.1:{port}"])
    finally:
        srv.close()
    err = capsys.readouterr().err
    assert rc == 1 and "did not answer as a Dask scheduler" in err and "Traceback" not in err
    assert not out.exists()


def test_runs_queued_behind_a_run_that_kills_its_worker_are_not_lost(tmp_path: Path) -> None:
    # one worker, one run a task: the runs queued on the worker die with it at x = 2 (twice: the
    # scheduler's retry) and are run again alone after the rest; only x = 2 is recorded as failed
    plan = build_plan(Killer(), {"x": [2.0, 1.0, 3.0, 4.0, 5.0]})
    s = run_sweep(plan, tmp_path, workers=1, metric_figures=False)
    assert (s.done, s.failed) == (4, 1)
    df = pd.read_parquet(tmp_path / "results.parquet").set_index("x")
    assert df.loc[2.0, "status"] == "failed" and df.loc[2.0, "error"].startswith("KilledWorker")
    assert (df.drop(index=2.0)["status"] == "ok").all()


def test_batches_keep_the_order_and_end_with_one_run_a_task() -> None:
    """Every pending run once, in order; the last ``workers`` batches' worth one run a task,
    the rest in tasks of batch_size runs."""
    for n, w in [(0, 2), (5, 2), (40, 2), (100, 2), (1000, 2), (37, 3)]:
        todo = list(range(n))
        got = runner.batches(todo, w)  # type: ignore[arg-type]
        assert [r for b in got for r in b] == todo
        size = runner.batch_size(n, w)
        tail = min(n, size * w) if size > 1 else n
        assert all(len(b) == 1 for b in got[len(got) - tail:])
        assert all(1 <= len(b) <= size for b in got)
        assert sum(len(b) == size for b in got) >= (n - tail) // size
