"""The ``fivebar-task`` scenario: shortened runs through the API and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.cli import main
from slidingmodes.errors import ParameterError, UnknownNameError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.plants.five_bar import ACTUATED, FiveBarPlant


@pytest.fixture(scope="module")
def result():
    return load_builtin("fivebar-task").run({"duration": 0.8})


def test_handle_tracks_the_circle_while_the_loop_holds(result):
    m = result.metrics
    assert m["max_constraint_error"] < 1e-6  # the bound on the loop closure [m]
    assert m["rms_tracking_error"] < 5e-6  # after the designed transient (t >= 0.5 s)
    assert m["max_tracking_error"] < 2e-5
    assert m["fault_samples"] == 0
    assert m["rank_loss_samples"] == 0
    assert m["max_abs_tau_a"] <= 2.0
    tr = result.trajectory
    for name in ("p_handle_0", "p_handle_1", "p_ref_0", "p_ref_1", "phi_0", "phi_1",
                 "lambda_0", "lambda_1", "q_0", "q_3", "v_2", "tau_0", "tau_3", "tau_a_0",
                 "tau_a_1", "sigma_handle_0"):
        assert name in tr
        assert tr.specs[name].unit  # every channel documented with a unit
    # the reference is the circle P0 + r (-sin wt, cos wt - 1) through home
    t = tr["t"]
    p: FiveBarPlant = FiveBarPlant()
    P0 = p.handle_position(np.radians([110.0, 70.0]))
    r, w = result.params.radius, 2 * np.pi / result.params.circle_period
    ref = np.column_stack([P0[0] - r * np.sin(w * t), P0[1] + r * (np.cos(w * t) - 1.0)])
    assert_allclose(tr.stack("p_ref"), ref, rtol=0, atol=1e-15)
    # passive joints get no torque; the metric units are stated
    assert_allclose(tr["tau_1"], 0.0, atol=0)
    assert result.metric_specs["max_constraint_error"].unit == "m"


def test_recorded_multipliers_are_pinocchios(result):
    """The lambda channel at recorded states equals Pinocchio's constrained dynamics with the
    recorded motor torques and the plant's friction (rows of the run, independent solver)."""
    plant = FiveBarPlant()
    model = plant.pin_model
    data = model.createData()
    fa = model.frames[model.getFrameId("tip_1")]
    fb = model.frames[model.getFrameId("tip_2")]
    cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, fa.parentJoint, fa.placement,
                                  fb.parentJoint, fb.placement, pin.ReferenceFrame.LOCAL)
    cms = pin.StdVec_RigidConstraintModel()
    cms.append(cm)
    cds = pin.StdVec_RigidConstraintData()
    cds.append(cm.createData())
    pin.initConstraintDynamics(model, data, cms, cds)
    prox = pin.ProximalSettings(1e-14, 1e-10, 50)
    tr = result.trajectory
    Q, V, TA = tr.stack("q"), tr.stack("v"), tr.stack("tau_a")
    lam = tr.stack("lambda")
    for k in (1, 100, 400, 799):
        tau = np.zeros(4)
        tau[list(ACTUATED)] = TA[k]
        tau -= plant.friction(V[k])
        pin.constraintDynamics(model, data, Q[k], V[k], tau, cms, cds, prox)
        lam_ref = (data.oMi[fa.parentJoint].rotation @ data.lambda_c)[:2]
        # the world adds Baumgarte terms proportional to the (tiny) residual
        assert_allclose(lam[k], lam_ref, rtol=1e-8, atol=1e-12)


def test_cli_run_writes_metrics_and_figure(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", "fivebar-task", "--set", "duration=0.2", "--set", "settle_time=0.1",
               "--out", str(out), "--json", "--quiet"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    stored = json.loads((out / "metrics.json").read_text())
    assert stored == printed
    assert stored["max_constraint_error"] < 1e-6
    assert (out / "fivebar_task.png").stat().st_size > 10_000
    assert (out / "trajectory.parquet").is_file()


def test_describe_lists_parameters_with_units(capsys):
    assert main(["describe", "fivebar-task"]) == 0
    text = capsys.readouterr().out
    for word in ("radius", "circle_period", "baumgarte", "tau_max", "N m", "1/s",
                 "lambda_0"):
        assert word in text


def test_bad_parameters_are_refused_before_running(capsys):
    sc = load_builtin("fivebar-task")
    with pytest.raises(ParameterError, match="estimator"):
        sc.parameters({"estimator": "magic"})
    with pytest.raises(ParameterError, match="D"):
        sc.parameters({"D": 3000.0})
    with pytest.raises(UnknownNameError):
        sc.parameters({"radiuss": 0.01})
    with pytest.raises(ParameterError, match="radius"):
        sc.run({"radius": 0.15, "duration": 0.01})  # passes near a singular posture
    assert main(["run", "fivebar-task", "--set", "saturation=box", "--json", "--quiet"]) == 2
    assert "saturation" in capsys.readouterr().err
