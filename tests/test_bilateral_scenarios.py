"""Scenarios bilateral-1dof and bilateral-delay: the transparency claims of physics notes D.6
measured on shortened runs, the failing literal manifold, the CLI and the bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.cli import main
from slidingmodes.experiment.files import load_builtin

# 8 s of the 20 s stroke: free motion, the wall at 6.2 s, 1.8 s of growing contact force
SHORT = {"duration": 8.0}


@pytest.fixture(scope="module")
def pair():
    return load_builtin("bilateral-1dof").run(SHORT)


def test_pair_meets_the_ideal_sensor_thresholds(pair):
    m = pair.metrics
    assert m["contact_fraction"] > 0.15
    assert m["rms_ex_free"] < 1e-6
    assert m["rms_ex_contact"] < 3e-6
    assert m["rms_eF_free"] < 0.2
    assert m["rms_eF_contact"] < 0.05
    assert m["max_eF_contact"] < 0.3
    assert abs(m["peak_force_ratio"] - 1.0) < 0.02
    assert m["master_saturation"] == 0.0


def test_metrics_recompute_from_the_channels(pair):
    tr = pair.trajectory
    for ch in ("t", "x_m", "x_s", "F_h", "F_e"):
        assert ch in tr
    t, alpha = tr["t"], pair.params.alpha
    e_x = tr["x_m"] / alpha - tr["x_s"]
    e_F = tr["F_h"] - pair.params.beta * tr["F_e"]
    free = (t >= 1.0) & (tr["F_e"] <= 0)
    contact = (t >= 1.0) & (tr["F_e"] > 0)
    assert_allclose(np.sqrt(np.mean(e_x[free] ** 2)), pair.metrics["rms_ex_free"], rtol=1e-12)
    assert_allclose(np.sqrt(np.mean(e_F[contact] ** 2)), pair.metrics["rms_eF_contact"],
                    rtol=1e-12)


def test_free_motion_force_error_is_the_virtual_tool_damping(pair):
    """Physics notes D.4: in free motion e_F is the designed B_v x_m' (M_v x_m'' is ~1e-3 of
    it on this slow stroke). A least-squares fit of e_F on the true x_m' recovers B_v."""
    tr = pair.trajectory
    t = tr["t"]
    free = (t >= 1.0) & (tr["F_e"] <= 0)
    v = tr["v_m"][free]
    B_fit = float(v @ tr["e_F"][free] / (v @ v))
    assert_allclose(B_fit, pair.params.B_v, rtol=0.02)


def test_slave_stops_at_the_wall(pair):
    tr = pair.trajectory
    pen = tr["x_s"] - pair.params.x_w
    c = tr["F_e"] > 0
    assert np.all(pen[c] > 0) and np.all(pen[~c] <= 0)
    # the master is held back: the operator's intended path runs ahead of x_m in contact
    assert np.max(tr["x_h"][c] - tr["x_m"][c]) > 1e-3


def test_literal_manifold_fails_the_free_motion_force_bound():
    r = load_builtin("bilateral-1dof").run({**SHORT, "manifold": "literal"})
    m = r.metrics
    assert m["rms_eF_free"] > 1.0  # bound 0.2 N; the operator fights the pinned master
    assert m["contact_fraction"] == 0.0  # the slave never reaches the wall
    assert m["master_saturation"] > 0.1


@pytest.mark.filterwarnings("ignore::slidingmodes.manifolds.bilateral.DesignRuleWarning")
def test_delay_sweep_finds_the_contact_stability_limit(tmp_path):
    sc = load_builtin("bilateral-delay")
    r = sc.run({**SHORT, "delays": [0.0, 1e-3, 5e-3]})
    m = r.metrics
    assert m["status"][0] == "transparent" and m["status"][1] == "transparent"
    assert m["status"][2] == "contact-unstable"
    assert m["contact_oscillation"][2] > 10 * m["contact_oscillation"][0]
    # the damping rule with the link round trip predicts the boundary between 1 and 5 ms
    assert 1e-3 <= m["predicted_contact_delay"] < 5e-3
    # the study's verdict: both claims hold on this grid (d* = 1.04 ms in [1, 5) ms)
    assert r.metrics["pass"] == {
        "zero-delay run transparent": True,
        "predicted_contact_delay in [1, 5) ms (the last delay without a contact limit cycle, "
        "the first with one)": True}
    figs = sc.figures(r, tmp_path)
    assert figs and all(f.stat().st_size > 10_000 for f in figs)
    assert "sweep" in r.tables


def test_delay_study_flags_a_prediction_the_measurement_contradicts():
    """The study passes on what it claims: d* between the last delay without a contact limit
    cycle and the first with one; a flag is left out where the sweep cannot show it."""
    from slidingmodes.scenarios.bilateral_delay.preset import pass_flags
    grid = [0.0, 1e-3, 2e-3]
    ok = pass_flags(grid, ["transparent", "transparent", "contact-unstable"], 1.04e-3)
    assert all(ok.values()) and len(ok) == 2
    # B_v = 300 N s/m (measured: the boundary stays between 1 and 2 ms, d* = 3.9 ms)
    bad = pass_flags(grid, ["stable", "stable", "contact-unstable"], 3.89e-3)
    assert list(bad.values()) == [False, False]
    # no limit cycle on the grid: nothing to bracket; no zero delay: no reference run
    assert pass_flags([1e-3, 2e-3], ["transparent", "stable"], 1e-3) == {}
    # the first delay already oscillates: nothing below it to bracket with
    assert list(pass_flags([0.0], ["contact-unstable"], 0.0)) == ["zero-delay run transparent"]


def test_cli_run_json_and_files(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", "bilateral-1dof", "--json", "--quiet", "--out", str(out),
               "--set", "duration=2", "--set", "master_resolution=1e-5",
               "--set", "force_noise=0.02"])
    # a 10 um master encoder and 20 mN force noise (notes D.6's coarse row) miss the nominal pass
    # table and chatter (the slave's force at its bound in ~30 % of the samples): a failed run,
    # exit 3, with its metrics and files still written
    assert rc == 3
    m = json.loads(capsys.readouterr().out)
    assert m["status"] == "failed" and "no chattering" in m["reason"]
    for k in ("rms_ex_free", "rms_ex_contact", "rms_eF_free", "rms_eF_contact",
              "peak_force_ratio"):
        assert k in m
    assert m["rms_ex_free"] < 10e-6 and m["rms_eF_free"] < 0.5  # notes D.6, 10 um / 20 mN row
    assert json.loads((out / "metrics.json").read_text())["rms_ex_free"] == m["rms_ex_free"]
    assert (out / "bilateral_1dof.png").stat().st_size > 10_000
    info = json.loads((out / "run.json").read_text())
    assert info["param_units"]["k_e"] == "N/m"


def test_cli_describe_lists_units(capsys):
    assert main(["describe", "bilateral-1dof"]) == 0
    text = capsys.readouterr().out
    for word in ("alpha", "N s/m", "N/m", "delay", "manifold", "F_h", "x_s"):
        assert word in text


@pytest.mark.parametrize("setting,field", [
    ("gamma=-6.666666666666667", "gamma"),
    ("master_mass=0", "master_mass"),
    ("C_h=-5000", "C_h"),
    ("B_h=0", "B_h"),
    ("delay=0.0015", "delay"),
    ("delay=100", "a one-way delay shorter than the run"),  # was a 75 GiB analysis: MemoryError
    ("delay=1e300", "a one-way delay shorter than the run"),  # was an internal ValueError
    ("D_x=2500", "D_x"),  # D T >= 2
    ("D_x=700", "nearest stable D_x"),  # the linearized loop: D_x < 452.7 with the observer
    ("M_v=0.3", "M_v"),  # = the master mass: marginal, refused
    ("manifold=printed", "manifold"),
])
def test_bad_inputs_fail_before_running(setting, field, capsys):
    rc = main(["run", "bilateral-1dof", "--json", "--quiet", "--no-figures", "--set", setting])
    assert rc == 2
    assert field in capsys.readouterr().err
