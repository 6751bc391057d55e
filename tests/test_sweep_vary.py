"""Monte Carlo parameters drawn per seed (``sweep --vary``) and the check before a sweep.

The drawn values are checked against the seeds' own streams computed here, their recording in
the table against the closed-form metric of the synthetic scenario (y = k x^2 with x drawn), and
the check before a sweep against the linear model's known limit of pzt-force-limit (the force
mode is unstable above about 20.6 N/um at T = 50 us, ``slidingmodes analyze``).
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from slidingmodes.cli import main
from slidingmodes.errors import ParameterError, UnknownNameError
from slidingmodes.sweep.plan import build_plan, parse_vary
from slidingmodes.sweep.runner import run_sweep
from test_sweep import Quadratic


def _stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))


def test_parse_vary() -> None:
    d = parse_vary(["x=uniform(0.9, 1.1)", "k=normal(2,0.5)"])
    assert (d["x"].kind, d["x"].a, d["x"].b, d["x"].text) == ("uniform", 0.9, 1.1,
                                                              "uniform(0.9,1.1)")
    assert (d["k"].kind, d["k"].a, d["k"].b) == ("normal", 2.0, 0.5)
    for bad in ("x=uniform(1,0.5)", "x=normal(1,0)", "x=gauss(1,2)", "x=uniform(1)", "x",
                "x=uniform(a,b)"):
        with pytest.raises(ParameterError):
            parse_vary([bad])
    with pytest.raises(ParameterError):
        parse_vary(["x=uniform(0,1)", "x=uniform(0,2)"])


def test_values_come_from_each_seeds_own_stream() -> None:
    sc = Quadratic()
    vary = parse_vary(["x=uniform(-2,3)"])
    plan = build_plan(sc, {}, seeds=5, vary=vary)
    xs = [r.params["x"] for r in plan.runs]
    assert xs == [float(_stream(s, "x").uniform(-2.0, 3.0)) for s in range(5)]
    assert all(-2.0 <= x < 3.0 for x in xs) and len(set(xs)) == 5
    # adding a grid and a second varied parameter changes no seed's draw of x
    both = build_plan(sc, {"fail_at": [50.0, 60.0]}, seeds=5,
                      vary=parse_vary(["x=uniform(-2,3)", "k=normal(2,0.1)"]))
    assert [r.params["x"] for r in both.runs] == xs * 2
    assert [r.params["k"] for r in both.runs[:5]] == [
        float(_stream(s, "k").normal(2.0, 0.1)) for s in range(5)]
    assert plan.describe()["vary"] == {"x": "uniform(-2,3)"}
    # the designs the check sees: each grid value with x at the smallest and the largest draw
    designs = both.designs()
    assert len(designs) == 2 * 4 and all("seed" not in d for d in designs)
    assert {d["x"] for d in designs} == {min(xs), max(xs)}


def test_vary_is_validated() -> None:
    sc = Quadratic()
    with pytest.raises(ParameterError, match="--seeds"):
        build_plan(sc, {}, vary=parse_vary(["x=uniform(0,1)"]))
    with pytest.raises(ParameterError, match="--grid or --set"):
        build_plan(sc, {"x": [1.0]}, seeds=2, vary=parse_vary(["x=uniform(0,1)"]))
    with pytest.raises(UnknownNameError):
        build_plan(sc, {}, seeds=2, vary=parse_vary(["nope=uniform(0,1)"]))
    with pytest.raises(ParameterError, match="x"):  # a draw outside the parameter's range
        build_plan(sc, {}, seeds=3, vary=parse_vary(["x=uniform(100,200)"]))


class CheckedQuadratic(Quadratic):
    """Quadratic with a check of its own beyond the parameter model (as a scenario file builds
    its experiment in ``parameters``): x above ``X_MAX`` is refused; the calls are counted."""

    X_MAX = 2.5
    calls = 0

    def parameters(self, overrides=None):  # type: ignore[no-untyped-def]
        p = super().parameters(overrides)
        type(self).calls += 1
        if p.x > self.X_MAX:
            raise ParameterError("x", p.x, f"at most {self.X_MAX} (the scenario's own check)")
        return p


def test_the_scenarios_own_check_runs_once_per_design() -> None:
    """Every run's values go through the parameter model; the scenario's own check (the
    costly one of a scenario file) runs per design (the smallest and the largest draw), not
    per seed, and still refuses a drawn value before anything runs."""
    CheckedQuadratic.calls = 0
    plan = build_plan(CheckedQuadratic(), {}, seeds=50, vary=parse_vary(["x=uniform(-2,2)"]))
    assert len(plan.runs) == 50 and CheckedQuadratic.calls == len(plan.designs()) == 2
    with pytest.raises(ParameterError, match="own check"):  # the largest draw is above 2.5
        build_plan(CheckedQuadratic(), {}, seeds=50, vary=parse_vary(["x=uniform(-2,3)"]))


def test_varied_values_are_recorded_in_the_table(tmp_path: Path) -> None:
    plan = build_plan(Quadratic(), {"k": [1.5, 2.0]}, seeds=3,
                      vary=parse_vary(["x=normal(1,0.3)"]))
    s = run_sweep(plan, tmp_path, processes=False, metric_figures=False)
    assert (s.done, s.failed) == (6, 0)
    df = pd.read_parquet(tmp_path / "results.parquet")
    assert list(df.columns[3:6]) == ["k", "seed", "x"]
    assert_allclose(df["x"], [r.params["x"] for r in plan.runs], rtol=0, atol=0)
    assert_allclose(df["y"], df["k"] * df["x"] ** 2, rtol=1e-12, atol=0)
    # the spread of every metric per grid value, against the rows it summarizes
    sp = pd.read_parquet(tmp_path / "spread.parquet").set_index(["k", "metric"])
    for k in (1.5, 2.0):
        y = (k * df.loc[df["k"] == k, "x"] ** 2).to_numpy()
        row = sp.loc[(k, "y")]
        assert row["n"] == 3 and row["unit"] == "m"
        assert_allclose([row["mean"], row["std"], row["min"], row["median"], row["max"]],
                        [y.mean(), y.std(ddof=1), y.min(), np.median(y), y.max()], rtol=1e-12)
        assert sp.loc[(k, "positive"), "mean"] == np.mean(df.loc[df["k"] == k, "x"] > 0)
    # resuming with another law of x is refused: the stored runs were drawn from this one
    other = build_plan(Quadratic(), {"k": [1.5, 2.0]}, seeds=3,
                       vary=parse_vary(["x=normal(1,0.4)"]))
    with pytest.raises(ParameterError, match="vary"):
        run_sweep(other, tmp_path, processes=False, metric_figures=False)


def test_sweep_refuses_an_unstable_design_before_running(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    import psutil

    me = psutil.Process()
    before = {p.pid for p in me.children(recursive=True)}
    rc = main(["sweep", "pzt-force-limit", "--grid", "k_e=1e7,3e7", "--set", "duration=0.01",
               "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "spectral radius" in err and "force" in err and "--force" in err
    assert "Traceback" not in err
    assert not out.exists()  # nothing ran, nothing written
    # the local cluster started beside the design check is closed with its worker processes
    # (multiprocessing's resource tracker stays: one per process, it ends with it)
    left = [p for p in me.children(recursive=True) if p.pid not in before and p.is_running()
            and p.status() != psutil.STATUS_ZOMBIE
            and "multiprocessing.resource_tracker" not in " ".join(p.cmdline())]
    assert left == [], [p.cmdline() for p in left]


def test_sweep_checks_each_design_once_and_force_skips_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import slidingmodes.cli.analyze as cli_analyze
    import slidingmodes.sweep.runner as runner

    checked: list[dict[str, object]] = []
    monkeypatch.setattr(cli_analyze, "check_design", lambda name, ov: checked.append(dict(ov)))
    ran: list[int] = []

    def fake_run(plan, out, **kw):  # type: ignore[no-untyped-def]
        ran.append(len(plan.runs))
        return runner.SweepSummary(total=len(plan.runs), done=len(plan.runs),
                                   results=Path(out) / "results.parquet")

    monkeypatch.setattr(runner, "run_sweep", fake_run)
    started: list[list[str]] = []

    class FakeStart:  # the local cluster started beside the checks: closed by the command
        def __init__(self, workers: int, *, imports: tuple[str, ...] = ()) -> None:
            started.append(["started"])

        def close(self) -> None:
            started[-1].append("closed")

    import slidingmodes.sweep.cluster as cluster

    monkeypatch.setattr(cluster, "LocalStart", FakeStart)
    argv = ["sweep", "pzt-force-limit", "--grid", "F_r=8,11.5", "--seeds", "4", "--vary",
            "mass_scale=uniform(0.9,1.1)", "--set", "duration=0.01", "--out", str(tmp_path / "s"),
            "--quiet"]
    assert main(argv) == 0 and ran == [8]
    # two grid values x (smallest, largest) drawn mass_scale; the seed is not part of a design
    assert len(checked) == 4 and {c["F_r"] for c in checked} == {8, 11.5}
    assert all("seed" not in c and c["duration"] == 0.01 for c in checked)
    assert started == [["started", "closed"]]
    checked.clear()
    assert main([*argv, "--force"]) == 0 and checked == [] and ran == [8, 8]
    assert started == [["started", "closed"]]  # nothing to overlap: run_sweep starts its own
