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
