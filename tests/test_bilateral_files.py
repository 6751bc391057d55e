"""Teleoperation in scenario files: compound plants, operators, walls, coupling objectives, the
link and [[cases]], checked against the physics notes' numbers and the manifolds' own modal maps;
bad combinations fail with clear errors before anything runs."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.core.model import Context, ModelState
from slidingmodes.errors import ConfigError, ParameterError
from slidingmodes.experiment.build import build_experiment
from slidingmodes.experiment.build_run import run_experiment
from slidingmodes.experiment.files import dump_toml, load_builtin, load_scenario
from slidingmodes.experiment.schema import Experiment
from slidingmodes.manifolds.bilateral import DesignRuleWarning, bilateral_pair
from slidingmodes.manifolds.multilateral import Topology, modal_matrix

ALPHA = 20.0 / 3.0


def pair(**kw: Any) -> dict[str, Any]:
    """A cheap bilateral pair (light slave, no friction, ideal sensors) as experiment tables."""
    exp: dict[str, Any] = {
        "name": "pair",
        "plant": {"type": "compound", "devices": [
            {"type": "axis", "name": "m", "mass": 0.3, "force_limit": 20.0},
            {"type": "axis", "name": "s", "mass": 1.0, "force_limit": 1e3}]},
        "environment": [
            {"type": "operator", "device": "m", "stiffness": 5000.0, "damping": 25.0,
             "path": {"type": "stroke", "amplitude": 4e-3, "period": 2.0}},
            {"type": "spring_contact", "device": "s", "x_e": 0.1e-3, "k_e": 2e5}],
        "sensors": [{"signal": "x_m"}, {"signal": "x_s"}, {"signal": "F_h"},
                    {"signal": "F_e"}],
        "timing": {"control_period": 1e-3, "substeps": 10, "duration": 0.3},
        "controller": {"rank_tol": 1e-14, "initial_force": "zero",
                       "estimator": {"type": "disturbance_observer", "g": math.inf},
                       "actuation": {"type": "direct", "saturation": {"type": "effort"}}},
        "levels": [{"name": "coupling", "law": {"type": "linear", "D": [100.0, 60.0]},
                    "objectives": [{"type": "teleoperation", "masters": ["m"], "slaves": ["s"],
                                    "alpha": ALPHA, "beta": 1.0, "C_x": 20.0, "M_v": 1.0,
                                    "B_v": 100.0}]}],
    }
    exp.update(kw)
    return exp


def build(raw: dict[str, Any]) -> dict[str, Any]:
    return build_experiment(Experiment.model_validate(raw))


def jacobian(mans: list[Any], nv: int, signals: list[str]) -> np.ndarray:
    ms = ModelState(np.eye(nv), np.eye(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv),
                    np.zeros(nv))
    ctx = Context(0.0, 1e-3, np.zeros(nv), np.zeros(nv), {s: np.zeros(1) for s in signals}, ms)
    return np.vstack([m.evaluate(ctx, m.new_state()).J for m in mans])


def load(tmp_path: Path, raw: dict[str, Any]) -> Any:
    p = tmp_path / "t.toml"
    p.write_text(dump_toml(raw))
    return load_scenario(p)


# ------------------------------------------------------------------------- devices and paths
def test_geared_stage_is_the_reflected_micro_stage_of_the_notes():
    """Physics notes D.3: J = 1e-7 kg m^2, 1:1000, lead 1 mm -> m_s = 3.95e6 kg, F_c = 1257 N,
    |f_s| <= 6.3e4 N, 2048 counts -> 0.5 nm at the stage."""
    raw = pair()
    raw["plant"]["devices"][1] = {
        "type": "geared_stage", "name": "s", "motor_inertia": 1e-7, "gear": 1000.0,
        "lead": 1e-3, "motor_damping": 1e-7, "motor_coulomb": 2e-4, "torque_limit": 1e-2,
        "encoder_counts": 2048}
    raw["sensors"][1]["quantization"] = "encoder"
    parts = build(raw)
    d = parts.plant.device("s")
    r = 1e-3 / (2 * math.pi * 1000)
    assert_allclose([d.mass, d.damping, d.coulomb, d.force_limit, d.resolution],
                    [1e-7 / r**2, 1e-7 / r**2, 2e-4 / r, 1e-2 / r, 2 * math.pi * r / 2048],
                    rtol=1e-15)
    assert_allclose([d.mass, d.coulomb, d.force_limit, d.resolution],
                    [3.95e6, 1257.0, 6.3e4, 0.49e-9], rtol=0.01)
    assert parts.sensors[1].quantization == d.resolution
    assert parts.bounds == [20.0, d.force_limit]
    assert_allclose(parts.model.M, np.diag([0.3, d.mass]), rtol=0)


@pytest.mark.parametrize("path,expected", [
    ({"type": "stroke", "amplitude": 2e-3, "period": 4.0, "start": 1e-3},
     lambda t: 1e-3 + 2e-3 * (1 - np.cos(2 * np.pi * t / 4.0))),
    ({"type": "sinusoid", "offset": 1e-3, "amplitude": 2e-3, "omega": 3.0, "phase": 0.7},
     lambda t: 1e-3 + 2e-3 * np.cos(3.0 * t + 0.7)),
    ({"type": "harmonic", "center": 1e-3, "sin_amplitude": 2e-3, "omega": 3.0},
     lambda t: 1e-3 + 2e-3 * np.sin(3.0 * t)),
    ({"type": "constant", "value": 1.5e-3}, lambda t: np.full_like(t, 1.5e-3)),
])
def test_operator_paths_are_the_stated_curves(path, expected, rng):
    raw = pair()
    raw["environment"][0]["path"] = path
    op = build(raw).operators["m"]
    t = rng.uniform(0.0, 10.0, 40)
    assert_allclose(op.path.evaluate(t)[0][:, 0], expected(t), rtol=1e-12, atol=1e-17)
    assert (op.stiffness, op.damping) == (5000.0, 25.0)


def test_mass_scale_by_device_and_pattern_and_the_hold_force():
    raw = pair()
    raw["controller"]["model"] = {"mass_scale": {"m": 1.2, "s*": 0.8}}
    raw["controller"]["initial_force"] = "hold"
    raw["environment"][0]["path"]["start"] = 1e-3  # the operator pulls at t = 0
    raw["plant"]["devices"][1]["x0"] = 0.3e-3  # and the slave sits 0.2 mm in the wall
    parts = build(raw)
    assert_allclose(parts.model.M, np.diag([0.3 * 1.2, 1.0 * 0.8]), rtol=1e-15)
    # what holds both still: -F_h on the master, +F_e on the slave
    assert_allclose(parts.tau_init, [-5000.0 * 1e-3, 2e5 * 0.2e-3], rtol=1e-12)


# -------------------------------------------------------------------------------- couplings
def test_pair_objective_is_the_bilateral_pair():
    parts = build(pair())
    mans = parts.levels[0].manifolds
    ref = bilateral_pair(ALPHA, 1.0, C_x=20.0, M_v=1.0, B_v=100.0)
    sig = ["F_h", "F_e"]
    assert_allclose(jacobian(mans, 2, sig), jacobian(ref, 2, sig), rtol=0, atol=0)
    assert_allclose(jacobian(mans, 2, sig), [[1.0, -ALPHA], [1.0, ALPHA]], rtol=0)
    assert mans[1].K_F == (1 + ALPHA / ALPHA) / 1.0 and mans[1].forces == [("F_h", 1.0),
                                                                            ("F_e", -1.0)]


@pytest.mark.parametrize("masters,slaves,w", [(["m1", "m2"], ["s"], [0.6, 0.4]),
                                              (["m"], ["s1", "s2"], None)])
def test_multilateral_rows_are_the_modal_matrix_on_any_device_order(masters, slaves, w):
    """The stacked Jacobian is the N x N modal matrix of slidingmodes.manifolds.multilateral
    with its columns placed where the devices sit in q (slaves listed first here)."""
    raw = pair()
    names = slaves + masters
    raw["plant"]["devices"] = [{"type": "axis", "name": n, "mass": 0.3 if n[0] == "m" else 1.0}
                               for n in names]
    raw["environment"] = []
    raw["sensors"] = [{"signal": f"x_{n}"} for n in names]
    obj = raw["levels"][0]["objectives"][0]
    obj.update({"masters": masters, "slaves": slaves, "gamma": 0.0})
    if w:
        obj["weights"] = w
    raw["levels"][0]["law"]["D"] = 50.0
    parts = build(raw)
    top = Topology(len(masters), len(slaves), tuple(w or ()))
    A = modal_matrix(top, ALPHA, 0.0)  # columns: masters, then slaves
    order = [names.index(n) for n in masters + slaves]
    sig = ["F_h" + m[1:] for m in masters] + ["F_e" + s[1:] for s in slaves]
    J = jacobian(parts.levels[0].manifolds, len(names), sig)
    assert_allclose(J[:, order], A, rtol=0, atol=0)
    cp = parts.couplings[0]
    assert cp.master_forces == ["F_h" + m[1:] for m in masters]
    assert cp.slave_forces == ["F_e" + s[1:] for s in slaves]


def test_lower_level_objectives_give_the_teleoperation_run():
    """A pair written with position_coupling + force_coupling runs exactly as 'teleoperation'."""
    a = Experiment.model_validate(pair())
    raw = pair()
    raw["levels"][0]["objectives"] = [
        {"type": "position_coupling", "name": "x", "terms": {"m": 1.0, "s": -ALPHA}, "C": 20.0},
        {"type": "force_coupling", "name": "F", "velocity": {"m": 1.0, "s": ALPHA},
         "forces": {"F_h": 1.0, "F_e": -1.0}, "K_F": 2.0, "B_v": 100.0, "damped": "m"}]
    b = Experiment.model_validate(raw)
    ta, _ = run_experiment(a)
    tb, _ = run_experiment(b)
    assert np.max(np.abs(ta["x_m"])) > 1e-4  # the operator moved it
    for k in ("x_m", "x_s", "F_h", "F_e", "f_m", "f_s", "zeta_x", "zeta_F"):
        assert np.array_equal(ta[k], tb[k]), k


def test_literal_force_objective_is_the_papers_manifold():
    raw = pair()
    raw["levels"][0]["objectives"][0]["force_manifold"] = "literal"
    mans = build(raw).levels[0].manifolds
    assert_allclose(jacobian(mans, 2, ["F_e"])[1], [25.0, 0.0], rtol=0)
    raw["levels"][0]["objectives"] = [
        {"type": "position_coupling", "terms": {"m": 1.0, "s": -ALPHA}, "C": 20.0},
        {"type": "literal_force", "master": "m", "beta": 1.0, "C_m": 4000.0, "Q_m": 30.0}]
    mans = build(raw).levels[0].manifolds
    assert_allclose(jacobian(mans, 2, ["F_e"])[1], [30.0, 0.0], rtol=0)


def test_split_over_an_ideal_link_gives_two_sites():
    raw = pair(simulation={"link": {"split": True}})
    parts = build(raw)
    assert [s.name for s in parts.sites] == ["master", "slave"]
    assert [list(s.devices) for s in parts.sites] == [[0], [1]]
    assert parts.sites[0].controller is not parts.sites[1].controller
    assert [s.name for s in build(pair()).sites] == ["central"]


def test_five_bar_device_home_encoder_and_its_warning():
    from slidingmodes.plants.five_bar import ACTUATED, FiveBarPlant

    sc = load_builtin("bilateral-xy")
    exp = sc.experiment(sc.parameters({"master_encoder_counts": 2048, "duration": 0.01}))
    parts = build_experiment(exp)
    fb = parts.plant.five_bar
    plant = FiveBarPlant()
    q0, _, _ = plant.initial_state()
    assert_allclose(fb.home, plant.handle_position(q0[list(ACTUATED)]), rtol=0, atol=0)
    assert parts.sensors[0].quantization == 2 * math.pi / (2048 * 10.0)
    # the circle starts at the handle's home
    assert_allclose(parts.operators["m"].path.evaluate([0.0])[0][0], fb.home, atol=1e-15)
    with pytest.warns(DesignRuleWarning, match="reduction"):
        sc.parameters({"master_encoder_counts": 2048, "master_reduction": 5.0})


# ------------------------------------------------------------------------------------- cases
def test_cases_prefix_their_channels_and_one_case_does_not(tmp_path):
    raw = pair(cases=[{"name": "a", "prefix": "a_"},
                      {"name": "b", "prefix": "b_", "environment": []}])
    tr, parts = run_experiment(Experiment.model_validate(raw))
    assert [c.name for c in parts.cases] == ["a", "b"]
    assert {"t", "a_F_e", "b_F_e"} <= set(tr) and "F_e" not in tr
    assert np.max(tr["a_F_e"]) > 0 and np.max(tr["b_F_e"]) == 0  # b has no wall
    raw["cases"][1]["enabled"] = False
    tr1, _ = run_experiment(Experiment.model_validate(raw))
    assert "F_e" in tr1 and "a_F_e" not in tr1
    assert np.array_equal(tr1["F_e"], tr["a_F_e"])


def test_multilateral_topology_runs_one_case(tmp_path):
    sc = load_builtin("multilateral")
    r = sc.run({"topology": "dual-slave", "duration": 1.2})
    # the case's own metrics, the overall flag, and the actuator health every run gets
    assert set(r.metrics) == {"dual-slave", "all_pass", "actuators", "no_chattering"}
    assert "x_s1" in r.trajectory and "dual_x_s1" not in r.trajectory


# --------------------------------------------------------------------------------- bad input
def _obj(**kw: Any) -> Any:
    return lambda r: r["levels"][0]["objectives"][0].update(**kw)


BAD = [
    (_obj(gamma=-ALPHA), r"'gamma' = -6\.66.*gamma != -alpha"),
    (lambda r: r["plant"]["devices"][0].update(mass=0.0),
     r"plant\.devices\[0\]\.mass = 0\.0.*\[kg\]"),
    (lambda r: r["plant"]["devices"][0].update(mas=0.3), r"plant\.devices\[0\]\.mas: unknown key"),
    (lambda r: r["plant"]["devices"][1].update(name="x"), "must start with 'm'"),
    (lambda r: r.update(simulation={"link": {"delay": 1.5e-3}}),
     "'delay' = 0.0015.*multiple of the control period"),
    (lambda r: r.update(simulation={"link": {"loss": 1.0}}), r"simulation\.link\.loss = 1\.0"),
    (_obj(M_v=0.3), "'M_v' = 0.3.*nominal master mass 0.3 kg"),
    (lambda r: r["environment"][0].update(device="mm"),
     r"environment\[0\]\.device: unknown device 'mm'; devices: m, s"),
    (lambda r: r["environment"][1].update(device="m"), "one wall per slave"),
    (lambda r: r["environment"][1].pop("device"), r"environment\[1\]\.device: unknown device"),
    (lambda r: r["environment"][0].update(device="s"), "not a master"),
    (lambda r: r["environment"][0].update(path={"type": "circle", "start": [0.0, 0.0],
                                                "radius": 1e-3, "period": 1.0}),
     "2 axes, but 'm' moves in 1"),
    (_obj(coupling="pairs", slaves=["s", "s"]), "as many masters as slaves"),
    (_obj(force_manifold="literal", slaves=["s", "s"]), "one master, one slave"),
    (_obj(masters=["s"], slaves=["m"]), "'s' is not a master"),
    (_obj(masters=["m.x"]), "only a five-bar has"),
    (_obj(slaves=["z"]), r"slaves: unknown coordinate.*'z'"),
    (lambda r: r["sensors"][2].update(quantization="encoder"), "'F_h' is not a device position"),
    (lambda r: r["sensors"].pop(1), "position sensor of every device"),
    (lambda r: r["sensors"].append({"signal": "F_x"}), "unknown device signal 'F_x'"),
    (lambda r: r["controller"].update(model={"mass_scale": {"q*": 1.0}}),
     r"mass_scale\.q\*: unknown device or pattern 'q\*'"),
    (lambda r: r["controller"].update(position_signal="x_m"), "position_signal = 'q'"),
    (lambda r: r["controller"]["actuation"].update(type="gain"), "takes 'direct'"),
    (lambda r: r.update(cases=[{"name": "a", "enabled": False}]), "at least one case"),
    (lambda r: r.update(cases=[{"name": "a"}, {"name": "a"}]), "case names must be distinct"),
]


@pytest.mark.parametrize("change,match", BAD)
def test_bad_teleoperation_files_fail_before_running(change, match, tmp_path):
    """Each mistake is a ConfigError naming the file and the field (or the parameter and what
    is allowed), raised when the file is loaded."""
    raw = copy.deepcopy(pair())
    change(raw)
    with pytest.raises(ConfigError, match=match) as ei:
        load(tmp_path, raw)
    assert str(ei.value).startswith(str(tmp_path / "t.toml"))


def test_builder_errors_carry_the_field():
    raw = pair()
    raw["levels"][0]["objectives"][0]["M_v"] = 0.2
    with pytest.raises(ParameterError) as ei:
        build(raw)
    assert ei.value.field == "M_v" and ei.value.value == 0.2


@pytest.mark.parametrize("change,match", [
    (lambda r: r["environment"].append({"type": "operator", "device": "m", "stiffness": 1.0,
                                        "damping": 1.0, "path": {"type": "constant",
                                                                 "value": 0.0}}),
     "compound plants"),
    (lambda r: r.update(simulation={"link": {"split": True}}), "simulation.link"),
    (lambda r: r["levels"][0]["objectives"].append(
        {"type": "position_coupling", "terms": {"m": 1.0}, "C": 1.0}), "compound plant"),
    (lambda r: r["controller"].update(model={"mass_scale": {"m": 1.0}}), "one number"),
])
def test_teleoperation_parts_on_a_single_plant_are_refused(change, match, tmp_path):
    raw: dict[str, Any] = {
        "plant": {"type": "axis", "mass": 1.0}, "sensors": [{"signal": "x"}], "environment": [],
        "timing": {"control_period": 1e-3, "duration": 0.01},
        "controller": {"position_signal": "x"},
        "levels": [{"name": "x", "law": {"type": "linear", "D": 50.0}, "objectives": [
            {"type": "tracking", "task": {"type": "joint", "indices": [0]},
             "reference": {"type": "constant", "value": 0.0}, "G": 20.0}]}]}
    change(raw)
    with pytest.raises(ConfigError, match=match):
        load(tmp_path, raw)


def test_design_margin_warns_and_the_builtin_errors_name_their_parameter():
    with pytest.warns(DesignRuleWarning, match="B_v"):
        load_builtin("bilateral-1dof").parameters({"delay": 5e-3})
    with pytest.raises(ParameterError, match="sensor_period") as ei:
        load_builtin("bilateral-1dof").parameters({"sensor_period": 3e-4})
    assert ei.value.field == "sensor_period"
    with pytest.raises(ParameterError, match="M_v"):
        load_builtin("bilateral-xy").parameters({"M_v": 0.3})  # < the handle inertia 0.35 kg
