"""``slidingmodes analyze`` and the check ``run`` makes first.

* ``analyze --json`` prints one object: per mode the spectral radius, poles, margins and
  ``stable``; at the top level ``stable`` and ``limits``; a mode without a linear model is named
  with the reason (the relay laws of boundary-layer, a scenario without operating points);
* ``--out DIR`` writes analysis.json and the figure;
* ``run`` refuses (exit 2, nothing simulated) a PZT design whose force mode is unstable on the
  linear model, naming the mode, its radius and the nearest stable k_e; ``--force`` lets it run;
  the check costs a fraction of a second for the default scenario (measured here, reported, not
  asserted: speed is for benchmarks).
"""

from __future__ import annotations

import io
import json
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from slidingmodes.cli import main


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


def test_analyze_json_boundary_layer() -> None:
    rc, out, _ = _cli(["analyze", "boundary-layer", "--json", "--no-limits"])
    assert rc == 0
    d = json.loads(out)
    assert d["stable"] is True and d["limits"] == {}
    assert "law relay" in d["not_linear"] and "relay" in d["not_linear"]["law relay"]
    for m in d["modes"].values():
        assert 0 < m["spectral_radius"] < 1 and m["stable"] is True
        assert m["poles"] and m["margins"][0]["phase_margin_deg"] > 0


def test_analyze_pzt_limits_and_figure(tmp_path: Path) -> None:
    rc, out, err = _cli(["analyze", "pzt-force-limit", "--json", "--out", str(tmp_path)])
    assert rc == 0, err
    d = json.loads(out)
    assert set(d["modes"]) == {"position/free", "position/contact", "force"}
    assert d["limits"]["k_e"]["value"] == pytest.approx(20.63e6, rel=0.02)
    assert json.loads((tmp_path / "analysis.json").read_text()) == d
    assert (tmp_path / "analysis.png").stat().st_size > 10_000


def test_analyze_says_what_it_cannot_linearize() -> None:
    rc, out, _ = _cli(["analyze", "fivebar-task", "--json", "--no-limits"])
    assert rc == 0
    d = json.loads(out)
    assert d["modes"] == {} and d["stable"] is None and "operating points" in d["not_linear"]["all"]


def test_run_refuses_an_unstable_design(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    rc, out, err = _cli(["run", "pzt-force-limit", "--set", "k_e=2.5e7", "--out",
                         str(tmp_path / "r"), "--quiet", "--no-figures"])
    assert rc == 2 and out == ""
    assert "force" in err and "spectral radius 1.03" in err and "nearest stable k_e = 2.06" in err
    assert "\n" not in err.strip()  # one line
    assert not (tmp_path / "r" / "metrics.json").exists()
    print(f"refused in {time.perf_counter() - t0:.2f} s: {err.strip()}")


def test_run_refuses_a_design_whose_linear_model_overflows(tmp_path: Path) -> None:
    """A 1e-300 kg stack: 1/m overflows, the linearized loop's matrices hold inf (the analysis
    raised numpy's LinAlgError, an internal error); refused naming the parameter."""
    rc, out, err = _cli(["run", "pzt-force-limit", "--set", "mass=1e-300", "--out",
                         str(tmp_path / "r"), "--quiet", "--no-figures"])
    assert rc == 2 and out == ""
    assert "parameter 'mass' = 1e-300" in err and "finite" in err
    assert "internal error" not in err
    assert not (tmp_path / "r").exists()


def test_analyze_refuses_an_overflowing_design_and_an_earlier_analysis(tmp_path: Path) -> None:
    """analyze: the 1e-300 kg stack named (was an internal LinAlgError, exit 1); --out holding
    an earlier analysis is refused before any analysis unless --overwrite (it was replaced
    silently); a file as --out is refused."""
    rc, _, err = _cli(["analyze", "pzt-force-limit", "--no-limits", "--set", "mass=1e-300"])
    assert rc == 2 and "parameter 'mass' = 1e-300" in err and "internal error" not in err
    out = tmp_path / "a"
    assert _cli(["analyze", "pzt-force-limit", "--no-limits", "--out", str(out)])[0] == 0
    before = (out / "analysis.json").read_bytes()
    (out / "analysis.json").write_text("mine")
    rc, _, err = _cli(["analyze", "pzt-force-limit", "--no-limits", "--out", str(out)])
    assert rc == 2 and "--overwrite" in err and (out / "analysis.json").read_text() == "mine"
    rc, _, _ = _cli(["analyze", "pzt-force-limit", "--no-limits", "--out", str(out),
                     "--overwrite"])
    assert rc == 0 and (out / "analysis.json").read_bytes() == before
    (tmp_path / "f").write_text("x")
    rc, _, err = _cli(["analyze", "pzt-force-limit", "--no-limits", "--out", str(tmp_path / "f")])
    assert rc == 2 and "a folder" in err


def test_a_long_link_delay_runs_without_a_linear_check(tmp_path: Path) -> None:
    """50 control periods of delay: beyond what the linear analysis models (its cost grows with
    the delay: minutes); run says there is no check, and runs (it chatters: exit 3)."""
    rc, _, err = _cli(["run", "bilateral-1dof", "--set", "delay=0.05", "--set", "duration=1",
                       "--out", str(tmp_path / "r"), "--quiet", "--no-figures"])
    assert "no linear check before the run (the link delay of 50 control periods" in err
    assert rc == 3 and (tmp_path / "r" / "metrics.json").exists()


def test_check_before_the_default_run_is_quick() -> None:
    from slidingmodes.linearize.precheck import check_before_run

    check_before_run("pzt-force-limit", {}, {})  # warm (imports)
    t0 = time.perf_counter()
    res = check_before_run("pzt-force-limit", {}, {})
    print(f"check before the default run: {time.perf_counter() - t0:.3f} s")
    assert res.stable and len(res.modes) == 3
