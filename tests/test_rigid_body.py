"""Rigid-body plants and models through Pinocchio: loading, errors, dynamics against independent
Pinocchio algorithms and finite differences."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.reaching import Linear
from slidingmodes.core.types import Measurement
from slidingmodes.errors import FaultWarning, ModelError, ParameterError, UnknownNameError
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.rigid_body import (
    ROBOTS,
    RigidBodyModel,
    RigidBodyPlant,
    load_robot,
    load_urdf,
)
from slidingmodes.references import Constant

RTOL = 1e-10


@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


def _state(plant: RigidBodyPlant, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return plant.q0 + 0.4 * rng.standard_normal(plant.nq), rng.standard_normal(plant.nv)


@pytest.mark.parametrize("name, nv", [("panda", 7), ("ur5", 6), ("double_pendulum", 2)])
def test_robots_load_with_expected_dof(name: str, nv: int) -> None:
    model = load_robot(name)
    assert model.nq == nv and model.nv == nv
    plant = RigidBodyPlant.from_robot(name)
    assert plant.urdf_path is not None and plant.urdf_path.is_file()
    assert plant.joint_names == list(model.names)[1:]


def test_panda_fingers_locked_and_home(panda: RigidBodyPlant) -> None:
    assert "panda_finger_joint1" not in panda.joint_names
    assert panda.locked_joints == ROBOTS["panda"].lock
    assert_allclose(panda.q0, ROBOTS["panda"].home, rtol=0, atol=0)
    assert_allclose(panda.effort_limit, [87, 87, 87, 87, 12, 12, 12], rtol=0, atol=1e-12)


def test_unknown_names_list_what_exists(panda: RigidBodyPlant) -> None:
    with pytest.raises(UnknownNameError, match="panda") as exc:
        load_robot("pandaa")
    assert set(ROBOTS) <= set(exc.value.valid)
    with pytest.raises(UnknownNameError, match="panda_hand_tcp"):
        panda.frame_id("panda_hand_tpc")
    with pytest.raises(UnknownNameError, match="panda_joint1"):
        load_urdf(panda.urdf_path, lock_joints=["no_such_joint"])  # type: ignore[arg-type]


def test_bad_urdf_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(ModelError, match="cannot parse URDF"):
        load_urdf(bad)
    with pytest.raises(ModelError, match="not found"):
        load_urdf(tmp_path / "missing.urdf")


def test_plant_rejects_bad_initial_state(panda: RigidBodyPlant) -> None:
    with pytest.raises(ParameterError, match="q0"):
        RigidBodyPlant(panda.pin_model, q0=np.zeros(3))
    with pytest.raises(ParameterError, match="viscous_friction"):
        RigidBodyPlant(panda.pin_model, viscous_friction=-1.0)
    with pytest.raises(ParameterError, match="feedforward"):
        RigidBodyModel(panda.pin_model, feedforward="some")


def test_model_state_against_independent_pinocchio_terms(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    model = panda.nominal_model()
    m = panda.pin_model
    d = m.createData()
    for _ in range(5):
        q, v = _state(panda, rng)
        ms = model.evaluate(q, v)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert_allclose(ms.M, M, rtol=RTOL, atol=1e-12)
        assert_allclose(ms.M, ms.M.T, rtol=0, atol=0)
        assert np.linalg.eigvalsh(ms.M).min() > 0
        assert_allclose(ms.P @ ms.M, np.eye(7), rtol=0, atol=1e-10)
        # b + g from the Coriolis matrix and the gravity vector (a different algorithm than RNEA)
        C = pin.computeCoriolisMatrix(m, d, q, v)
        g = pin.computeGeneralizedGravity(m, d, q)
        assert_allclose(ms.n, C @ v + g, rtol=RTOL, atol=1e-10)
    grav = panda.nominal_model(feedforward="gravity").evaluate(q, v)
    assert_allclose(grav.n, pin.rnea(m, d, q, np.zeros(7), np.zeros(7)), rtol=RTOL, atol=1e-10)
    none = panda.nominal_model(feedforward="none").evaluate(q, v)
    assert_allclose(none.n, 0.0, rtol=0, atol=0)


def test_mass_scale_scales_inertia(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    q, v = _state(panda, rng)
    ms1 = panda.nominal_model().evaluate(q, v)
    ms2 = panda.nominal_model(mass_scale=1.3).evaluate(q, v)
    assert_allclose(ms2.M, 1.3 * ms1.M, rtol=1e-12, atol=1e-14)
    assert_allclose(ms2.n, 1.3 * ms1.n, rtol=1e-12, atol=1e-12)
    with pytest.raises(ParameterError, match="mass_scale"):
        panda.nominal_model(mass_scale=0.0)


def test_plant_acceleration_aba_matches_crba_solve(rng: np.random.Generator) -> None:
    plant = RigidBodyPlant.from_robot("panda", viscous_friction=0.7)
    for _ in range(5):
        q, v = _state(plant, rng)
        tau = 10 * rng.standard_normal(7)
        a = plant.acceleration(q, v, np.zeros(0), tau, 0.0)
        M = plant.mass_matrix(q)
        ref = np.linalg.solve(M, tau - plant.bias(q, v, np.zeros(0), 0.0))
        assert_allclose(a, ref, rtol=1e-9, atol=1e-9)
        assert_allclose(plant.bias(q, v, np.zeros(0), 0.0),
                        pin.nonLinearEffects(plant.pin_model, plant.pin_model.createData(), q, v)
                        + 0.7 * v, rtol=RTOL, atol=1e-10)


def test_frame_state_against_finite_differences(
    panda: RigidBodyPlant, rng: np.random.Generator
) -> None:
    fid = panda.frame_id("panda_hand_tcp")
    for _ in range(3):
        q, v = _state(panda, rng)
        p, pd, J = panda.frame_state(q, v, fid)
        assert_allclose(p, panda.frame_position(q, fid), rtol=0, atol=1e-15)
        h = 1e-6
        fd = (panda.frame_position(q + h * v, fid) - panda.frame_position(q - h * v, fid)) / (2 * h)
        assert_allclose(pd, fd, rtol=1e-7, atol=1e-9)
        assert_allclose(pd, J @ v, rtol=1e-14, atol=1e-15)
        R = panda.frame_rotation(q, fid)
        assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-12)


def test_model_frame_kinematics_match_plant(panda: RigidBodyPlant, rng: np.random.Generator) -> None:
    model = panda.nominal_model()
    fid = model.frame_id("panda_link5")
    q, v = _state(panda, rng)
    ms = model.evaluate(q, v)
    p, _, Jl = panda.frame_state(q, v, fid)
    assert_allclose(model.frame_position(ms, fid), p, rtol=0, atol=1e-14)
    assert_allclose(model.frame_jacobian(ms, fid)[:3], Jl, rtol=0, atol=1e-14)
    assert_allclose(model.frame_rotation(ms, fid), panda.frame_rotation(q, fid), rtol=0, atol=1e-14)
    # J' v: derivative of J(q(t)) v along q(t) = q + t v (q'' = 0)
    h = 1e-6

    def jv(qq: np.ndarray) -> np.ndarray:
        return model.frame_jacobian(model.evaluate(qq, v), fid) @ v

    fd = (jv(q + h * v) - jv(q - h * v)) / (2 * h)
    assert_allclose(model.frame_bias_acceleration(model.evaluate(q, v), fid), fd,
                    rtol=1e-6, atol=1e-7)


def test_nan_configuration_is_a_defined_fault(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    posture = TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(panda.q0), 5.0,
                               name="posture")
    ctrl = SlidingModeController(model, [Level("posture", [posture], Linear(20.0))],
                                 period=1e-3, velocity_signal="v")
    good = Measurement(0.0, {"q": panda.q0.copy(), "v": np.zeros(7)})
    ctrl.reset(good)
    out0 = ctrl.step(good)
    bad_q = panda.q0.copy()
    bad_q[3] = np.nan
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out1 = ctrl.step(Measurement(1e-3, {"q": bad_q, "v": np.zeros(7)}))
    assert any(issubclass(w.category, FaultWarning) for w in rec)
    assert out1.channels["fault"] == 1.0
    assert_allclose(out1.u, out0.u, rtol=0, atol=0)  # the last valid command is held
    assert np.all(np.isfinite(out1.u))
