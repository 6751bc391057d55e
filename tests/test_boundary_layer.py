"""The discrete-time boundary layer (paper Sec. II-A; physics notes B): O(T^2) or O(T)."""

from __future__ import annotations

import math

import pytest

from slidingmodes.experiment.files import load_builtin


@pytest.fixture(scope="module")
def study():
    return load_builtin("boundary-layer").run()


def test_slopes(study):
    slope = study.metrics["slope"]
    for law in ("deadbeat", "DT_0.5", "deadbeat_m0.8", "deadbeat_m1.2"):
        assert abs(slope[law] - 2.0) <= 0.10, (law, slope[law])
    for law in ("fixed_D", "relay", "relay_eq"):
        assert abs(slope[law] - 1.0) <= 0.10, (law, slope[law])


def test_intersample_and_sample_slopes_agree(study):
    m = study.metrics
    for law in m["slope"]:
        assert abs(m["slope"][law] - m["slope_samples"][law]) <= 0.05, law


def test_layer_thickness_against_physics_notes(study):
    m = study.metrics
    i = m["T"].index(1e-3)
    assert abs(m["sup_sigma"]["deadbeat"][i] / 2.94e-5 - 1) <= 0.10
    assert abs(m["sup_sigma"]["fixed_D"][i] / 5.85e-4 - 1) <= 0.10
    assert abs(m["sup_sigma"]["relay"][i] / 6.7e-2 - 1) <= 0.15


def test_layer_thickness_against_analytic_prediction(study):
    """sup|sigma| ~ T^2 max|tau_eq'|/(m c) for D = c/T and T max|tau_eq'|/(m D) for fixed D."""
    m = study.metrics
    for law in ("deadbeat", "fixed_D"):
        for meas, pred in zip(m["sup_sigma"][law], m["predicted"][law]):
            assert abs(meas / pred - 1) < 0.05, (law, meas, pred)


def test_deadbeat_with_differenced_velocity_is_unstable():
    r = load_builtin("boundary-layer").run({"laws": ["deadbeat_diff", "DT_0.5"],
                                            "T_values": [1e-3, 2e-3], "duration": 3.0})
    assert r.metrics["stable"]["deadbeat_diff"] is False
    assert r.metrics["stable"]["DT_0.5"] is True
    assert math.isnan(r.metrics["slope"]["deadbeat_diff"])


def test_study_passes_on_the_claims_it_measures(study):
    """Every law that should be stable is, each slope within 0.2 of the order the paper claims,
    each analytic layer of physics notes B.1 within 10 % (the default study: all hold)."""
    flags = study.metrics["pass"]
    assert all(flags.values()), flags
    for law in ("relay", "relay_eq", "fixed_D", "DT_0.5", "deadbeat", "deadbeat_m0.8",
                "deadbeat_m1.2"):
        assert f"stable[{law}] (sup |sigma| bounded at every T)" in flags
    assert "slope[deadbeat] = 2 +- 0.2 (O(T^2))" in flags
    assert "slope[fixed_D] = 1 +- 0.2 (O(T^1))" in flags
    assert "prediction_error[DT_0.5] < 0.1" in flags
    assert study.metrics["prediction_error"]["fixed_D"] < 0.01


def test_coarse_sampling_fails_the_claims(tmp_path, capsys):
    """At T = 5-20 ms DT_0.5's linearized loop is unstable at 10 and 20 ms: the check before the
    run covers every T of the grid (it took representative_T only) and refuses, exit 2; forced,
    the relay with equivalent control leaves O(T) (its layer 45 % off its analytic value) and
    DT_0.5 diverges: the study exits 3 and names the false flags."""
    from slidingmodes.cli import main
    args = ["run", "boundary-layer", "--json", "--quiet", "--no-figures",
            "--set", "T_values=[0.005,0.01,0.02]", "--set", 'laws=["relay_eq","DT_0.5","deadbeat"]']
    assert main([*args, "--out", str(tmp_path / "checked")]) == 2
    err = capsys.readouterr().err
    assert "parameter 'T_values'" in err and "mode 'law DT_0.5' at T = 0.02 s" in err
    assert not (tmp_path / "checked").exists()
    rc = main([*args, "--force", "--out", str(tmp_path / "o")])
    assert rc == 3
    err = capsys.readouterr().err
    assert "prediction_error[relay_eq] < 0.1" in err
    assert "stable[DT_0.5]" in err
    assert "slope[deadbeat]" not in err  # deadbeat keeps O(T^2) there
