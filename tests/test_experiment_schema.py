"""Schema and builder additions made for the multibody scenario files: references relative to
the initial configuration, "initial" frame poses, a table placed relative to the contact frame,
selectable estimators and saturations, [[checks]], initial_force = "model", zero pushes, the
five-bar's torque bound and workspace check, early preset errors."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose
from pydantic import ValidationError

from slidingmodes.control.estimators import DisturbanceObserver, ExactModel
from slidingmodes.control.saturation import ClipSaturation, NormSaturation
from slidingmodes.errors import ConfigError, ParameterError, UnknownNameError
from slidingmodes.experiment.build import build_experiment
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.build_parts import reference
from slidingmodes.experiment.schema import Experiment
from slidingmodes.references import Ramp, SumReference

FRAME = "panda_hand_tcp"


def axis_experiment(**extra: Any) -> dict[str, Any]:
    """A 1-DOF axis starting at x0 = 0.1 m, tracking a constant (cheap to build)."""
    exp: dict[str, Any] = {
        "plant": {"type": "axis", "mass": 1.0, "x0": 0.1},
        "sensors": [{"signal": "x"}],
        "timing": {"control_period": 1e-3, "duration": 0.01},
        "controller": {"position_signal": "x"},
        "levels": [{"name": "x", "law": {"type": "linear", "D": 50.0},
                    "objectives": [{"type": "tracking", "name": "x",
                                    "task": {"type": "joint", "indices": [0]},
                                    "reference": {"type": "constant", "value": 0.0},
                                    "G": 20.0}]}],
    }
    exp.update(extra)
    return exp


def panda_experiment(objectives: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    exp: dict[str, Any] = {
        "plant": {"type": "robot", "name": "panda"},
        "sensors": [{"signal": "q"}, {"signal": "v"}],
        "timing": {"control_period": 1e-3, "duration": 0.01},
        "controller": {"velocity_signal": "v"},
        "levels": [{"name": "a", "law": {"type": "linear", "D": 50.0}, "objectives": objectives}],
        "simulation": {"contact_frame": FRAME},
    }
    exp.update(extra)
    return exp


def build(raw: dict[str, Any]) -> dict[str, Any]:
    return build_experiment(Experiment.model_validate(raw))


# ------------------------------------------------------------------------ reference_origin
def test_initial_origin_adds_the_starting_task_value_on_a_one_dof_axis() -> None:
    raw = axis_experiment()
    raw["levels"][0]["objectives"][0]["reference_origin"] = "initial"
    parts = build(raw)
    ref = parts.levels[0].manifolds[0].reference
    assert_allclose(ref.evaluate(0.3)[0], [0.1], rtol=0, atol=0)  # x0 + 0
    parts = build(axis_experiment())  # absolute: as written
    assert_allclose(parts.levels[0].manifolds[0].reference.evaluate(0.3)[0], [0.0], atol=0)


def test_initial_origin_folds_into_the_reference_exactly() -> None:
    """x0 + ramps equals, to the bit, the same references written with absolute numbers; the
    offset goes to the first term of a sum only."""
    x0 = np.array([0.30689058567481, -2.7e-16, -0.48688220477053])
    spec = Experiment.model_validate(panda_experiment([{
        "type": "tracking", "task": {"type": "frame_position", "frame": FRAME},
        "reference": {"type": "sum", "parts": [
            {"type": "ramp", "start": [0.0, 0.0, 0.0], "end": [0.0, 0.0, 0.035], "duration": 1.5},
            {"type": "ramp", "start": [0.0, 0.0, 0.0], "end": [0.1, 0.0, 0.0], "t0": 2.0,
             "duration": 2.0}]},
        "G": 20.0}])).levels[0].objectives[0].reference  # type: ignore[union-attr]
    shifted = reference(spec, x0)
    absolute = SumReference((Ramp(x0, x0 + np.array([0.0, 0.0, 0.035]), 0.0, 1.5),
                             Ramp(np.zeros(3), [0.1, 0.0, 0.0], 2.0, 2.0)))
    for t in np.linspace(0.0, 4.5, 37):
        for a, b in zip(shifted.evaluate(float(t)), absolute.evaluate(float(t))):
            assert np.array_equal(a, b)


def test_initial_origin_uses_the_robots_home_pose() -> None:
    """A frame-position reference with origin 'initial' starts at the TCP's home position,
    computed here independently with Pinocchio's forward kinematics of the plant's model."""
    raw = panda_experiment([{
        "type": "tracking", "name": "hand",
        "task": {"type": "frame_position", "frame": FRAME,
                 "directions": [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]},
        "reference_origin": "initial",
        "reference": {"type": "constant", "value": [0.01, 0.0, 0.0]}, "G": 20.0}])
    parts = build(raw)
    pl = parts.plant
    m = pl.pin_model
    d = m.createData()
    pin.framesForwardKinematics(m, d, pl.q0)
    p0 = d.oMf[m.getFrameId(FRAME)].translation
    r = parts.levels[0].manifolds[0].reference.evaluate(0.0)[0]
    assert_allclose(r, [p0[0] + 0.01, p0[1], -p0[2]], rtol=0, atol=1e-15)


def test_reference_of_the_wrong_size_for_the_task_is_refused() -> None:
    raw = axis_experiment()
    obj = raw["levels"][0]["objectives"][0]
    obj["reference_origin"] = "initial"
    obj["reference"] = {"type": "constant", "value": [0.0, 0.0]}
    with pytest.raises(ConfigError, match=r"levels\[0\]\.objectives\[0\]\.reference: 2 comp"):
        build(raw)


# ----------------------------------------------------------------- "initial" poses, table
def test_initial_plane_point_rotation_and_table_offset() -> None:
    raw = panda_experiment(
        [{"type": "virtual_constraint", "name": "plane",
          "task": {"type": "point_on_plane", "frame": FRAME, "point": "initial",
                   "normal": [0.0, 0.0, 1.0]}, "G": 20.0},
         {"type": "tracking", "name": "ori",
          "task": {"type": "frame_orientation", "frame": FRAME, "base_rotation": "initial"},
          "reference": {"type": "constant", "value": [0.0, 0.0, 0.0]}, "G": 20.0}],
        environment=[{"type": "table", "origin": "contact_frame", "point": [0.0, 0.0, -0.03],
                      "stiffness": 1e4}])
    parts = build(raw)
    pl, mdl = parts.plant, parts.model
    fid = pl.frame_id(FRAME)
    p0 = pl.frame_position(pl.q0, fid)
    # the table lies 3 cm below the TCP's home position, in the world that is simulated
    assert_allclose(parts.table.point, p0 + np.array([0.0, 0.0, -0.03]), rtol=0, atol=0)
    assert parts.world.table is parts.table
    # at home the plane error and the orientation error are zero; elsewhere they are not
    from slidingmodes.core.model import Context

    plane, ori = (m.task for m in parts.levels[0].manifolds)
    for q, zero in ((pl.q0, True), (pl.q0 + 0.05, False)):
        ctx = Context(0.0, 1e-3, q, np.zeros(7), {}, mdl.evaluate(q, np.zeros(7)))
        phi, e_ori = plane.compute(ctx).x, ori.compute(ctx).x
        if zero:
            assert_allclose(phi, 0.0, atol=1e-15)
            assert_allclose(e_ori, 0.0, atol=1e-12)
        else:
            p = pl.frame_position(q, fid)
            assert_allclose(phi, [p[2] - p0[2]], rtol=1e-12, atol=1e-15)
            assert np.linalg.norm(e_ori) > 1e-3


def test_table_relative_to_the_contact_frame_needs_the_frame() -> None:
    raw = panda_experiment([{"type": "tracking", "task": {"type": "joint"},
                             "reference_origin": "initial",
                             "reference": {"type": "constant", "value": 0.0}, "G": 5.0}],
                           environment=[{"type": "table", "origin": "contact_frame",
                                         "point": [0.0, 0.0, -0.03], "stiffness": 1e4}],
                           simulation={})
    with pytest.raises(ConfigError, match="contact_frame"):
        build(raw)


# ------------------------------------------------------------------ select, checks, force
def test_select_chooses_an_estimator_and_a_saturation() -> None:
    raw = axis_experiment()
    raw["controller"]["estimator"] = {
        "type": "select", "choice": "dob",
        "options": {"dob": {"type": "disturbance_observer", "g": 200.0}, "exact": {"type": "exact"}}}
    raw["controller"]["actuation"] = {"type": "direct", "saturation": {
        "type": "select", "choice": "norm",
        "options": {"norm": {"type": "norm", "bound": 3.0},
                    "clip": {"type": "clip", "lower": -1.0, "upper": 1.0}}}}
    parts = build(raw)
    est = parts.controller.estimator
    assert isinstance(est, DisturbanceObserver) and est.g == 200.0
    assert isinstance(parts.actuation.saturation, NormSaturation)
    raw["controller"]["estimator"]["choice"] = "exact"
    raw["controller"]["actuation"]["saturation"]["choice"] = "clip"
    parts = build(raw)
    assert isinstance(parts.controller.estimator, ExactModel)
    assert isinstance(parts.actuation.saturation, ClipSaturation)
    raw["controller"]["estimator"]["choice"] = "magic"
    with pytest.raises(ValidationError, match=r"'magic' is not one of the options \(dob, exact\)"):
        Experiment.model_validate(raw)


def test_checks_name_the_parameter_before_anything_is_built() -> None:
    raw = axis_experiment(checks=[{"condition": True, "parameter": "D", "allowed": "x"},
                                  {"condition": False, "parameter": "D_plane", "value": 2500.0,
                                   "allowed": "D T < 2"}],
                          plant={"type": "urdf", "path": "does-not-exist.urdf"})
    with pytest.raises(ParameterError, match=r"'D_plane' = 2500\.0.*D T < 2"):
        build(raw)  # the missing URDF is never reached
    raw["checks"] = [{"condition": "yes", "parameter": "D", "allowed": "x"}]
    with pytest.raises(ValidationError, match=r"checks\.0\.condition"):
        Experiment.model_validate(raw)


def test_initial_force_model_is_the_models_gravity_torque() -> None:
    raw = panda_experiment([{"type": "tracking", "task": {"type": "joint"},
                             "reference_origin": "initial",
                             "reference": {"type": "constant", "value": 0.0}, "G": 5.0}])
    raw["controller"]["initial_force"] = "model"
    raw["controller"]["model"] = {"mass_scale": 1.2}
    parts = build(raw)
    m = parts.model.pin_model  # the controller's (scaled) model
    g = pin.computeGeneralizedGravity(m, m.createData(), parts.plant.q0)
    assert_allclose(parts.tau_init, g, rtol=1e-12, atol=1e-12)
    # "hold" is the true plant's: 1/1.2 of it
    raw["controller"]["initial_force"] = "hold"
    assert_allclose(build(raw).tau_init * 1.2, g, rtol=1e-9, atol=1e-9)


def test_a_zero_push_is_no_push() -> None:
    objs = [{"type": "tracking", "task": {"type": "joint"}, "reference_origin": "initial",
             "reference": {"type": "constant", "value": 0.0}, "G": 5.0}]
    push = {"type": "push", "frame": FRAME, "force": [0.0, 0.0, 0.0], "start": 0.1,
            "duration": 0.2}
    assert build(panda_experiment(objs, environment=[push])).world.push is None
    push["force"] = [0.0, 1.0, -2.0]
    w = build(panda_experiment(objs, environment=[push])).world
    assert w.push is not None and tuple(w.push.force) == (0.0, 1.0, -2.0)


# ----------------------------------------------------------------------------- five-bar
def five_bar_experiment(reference: dict[str, Any], **controller: Any) -> dict[str, Any]:
    return {
        "plant": {"type": "five_bar", "tau_max": 1.5},
        "sensors": [{"signal": "q"}, {"signal": "v"}],
        "timing": {"control_period": 1e-3, "duration": 2.0},
        "controller": {"velocity_signal": "v", "initial_force": "zero", **controller},
        "levels": [{"name": "handle", "law": {"type": "linear", "D": 50.0}, "objectives": [
            {"type": "tracking", "name": "handle",
             "task": {"type": "planar_frame_position", "frame": "handle"},
             "reference_origin": "initial", "reference": reference, "G": 20.0}]}],
        "simulation": {"projection": True, "projection_tol": 1e-10},
    }


CIRCLE = {"type": "circle", "center": [0.0, -0.02], "radius": 0.02, "omega": 1.0}


def test_five_bar_effort_bound_projection_tolerance_and_home_handle() -> None:
    parts = build(five_bar_experiment(
        CIRCLE, actuation={"type": "constrained", "saturation": {"type": "effort"}}))
    sat = parts.actuation.saturation
    assert isinstance(sat, ClipSaturation)
    assert_allclose(sat.lower, [-1.5, -1.5], atol=0)
    assert_allclose(sat.upper, [1.5, 1.5], atol=0)
    assert parts.world.projection_tol == 1e-10 and parts.world.projection
    # home handle P_0 from the five-bar's own forward kinematics (110, 70 deg)
    pl = parts.plant
    P0 = pl.handle_position(np.radians([110.0, 70.0]))
    ref = parts.levels[0].manifolds[0].reference
    assert_allclose(ref.center, P0 + np.array([0.0, -0.02]), rtol=0, atol=1e-15)


def test_five_bar_reference_outside_the_workspace_is_refused() -> None:
    big = dict(CIRCLE, center=[0.0, -0.15], radius=0.15)
    with pytest.raises(ParameterError, match=r"objectives\[0\]\.reference\.radius.*singular"):
        build(five_bar_experiment(big))
    far = {"type": "waypoints", "times": [0.0, 1.0, 2.0],
           "points": [[0.0, 0.0], [0.0, 0.5], [0.0, 0.0]]}
    with pytest.raises(ParameterError, match=r"objectives\[0\]\.reference'.*workspace"):
        build(five_bar_experiment(far))
    build(five_bar_experiment(dict(far, points=[[0.0, 0.0], [0.01, -0.01], [0.0, 0.0]])))


# ------------------------------------------------------------------------------ presets
def test_unknown_preset_fails_at_build_and_options_are_checked() -> None:
    with pytest.raises(UnknownNameError, match="panda-plane"):
        build(axis_experiment(preset="panda-plan"))
    from pydantic import BaseModel, ConfigDict

    class FiveBarOptions(BaseModel):  # an options model like a preset's
        model_config = ConfigDict(extra="forbid")
        settle_time: float = 0.5

    with pytest.raises(ConfigError, match=r"preset_options\.settle_tim.*'fivebar-task' takes "
                                          "settle_time"):
        preset_options(FiveBarOptions, "fivebar-task", {"settle_tim": 1.0})
    assert preset_options(FiveBarOptions, "fivebar-task", {"settle_time": 0.2}).settle_time == 0.2
    assert math.isfinite(preset_options(FiveBarOptions, "fivebar-task", {}).settle_time)
