"""The engine's compiled rigid-body step (slidingmodes.engine) against the Python reference step.

Every comparison runs two controllers made of the *same* manifold objects, one with
``engine="reference"`` (SlidingModeController.step, the definition of the behaviour) and one with
``engine="compiled"`` stepped by the engine (:class:`~slidingmodes.engine.CompiledController`),
on the same measurements, and asks for the same command, the same channel
names in the same order and the same channel values (RTOL, with an absolute floor of RTOL times
the largest magnitude over the run of the vector the channel belongs to -- u_0..u_6 for u_3 --
plus 1e-14 in SI units for channels that are rounding noise). The small linear-algebra kernels
are checked against numpy/LAPACK, the frame kinematics against Pinocchio's own frame algorithms.
"""

from __future__ import annotations

import math
import re
import warnings
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.actuation import DirectActuation, GainActuation
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    ExactModel,
    NoEstimate,
    TaskDisturbanceObserver,
)
from slidingmodes.control.reaching import (
    BoundaryLayerRelay,
    FiniteTime,
    Linear,
    Relay,
    SuperTwisting,
)
from slidingmodes.control.saturation import ClipSaturation, NormSaturation, symmetric_clip
from slidingmodes.core.types import Measurement
from slidingmodes.engine import CompiledController, compile_step
from slidingmodes.errors import FaultWarning, ModelError, ParameterError, RankLossWarning
from slidingmodes.manifolds.frame import FrameOrientation, FramePose, FramePosition
from slidingmodes.manifolds.interaction import CompliantForceTracking, ContactSwitch
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.manifolds.virtual_constraint import (
    AxisAlignment,
    ConstraintFunction,
    FrameDistance,
    PointOnPlane,
    virtual_constraint,
)
from slidingmodes.plants.models import ConstantInertiaModel
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.references import Circle, Constant, Ramp, Sinusoid, SumReference, Waypoints

RTOL = 1e-10  # relative, with the floor RTOL x (largest magnitude of the channel's vector)
ATOL_SI = 1e-14  # [SI units] for channels that are rounding noise

pytest.importorskip("pinocchio")


# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def panda() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("panda")


@pytest.fixture(scope="module")
def ur5() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("ur5")


@pytest.fixture(scope="module")
def pendulum() -> RigidBodyPlant:
    return RigidBodyPlant.from_robot("double_pendulum", q0=[0.3, -0.4])


def pair(model: Any, levels: list[Level], **kw: Any) -> tuple[Any, ...]:
    """The reference and the compiled controller, sharing every part."""
    kw.setdefault("period", 1e-3)
    ref = SlidingModeController(model, levels, engine="reference", **kw)
    fast = CompiledController(SlidingModeController(model, levels, engine="compiled", **kw))
    return ref, fast


def run_pair(ref: SlidingModeController, fast: CompiledController,
             meas: list[Measurement], tau_init: Any = None) -> list[tuple[Any, Any]]:
    ref.reset(meas[0], tau_init)
    fast.reset(meas[0], tau_init)
    assert fast.fast is not None
    return [(ref.step(m), fast.step(m)) for m in meas]


def assert_same(outs: list[tuple[Any, Any]]) -> None:
    """Same command, same channel keys in the same order, same values (module docstring)."""
    for a, b in outs:
        assert list(a.channels) == list(b.channels)
    keys = list(outs[0][0].channels)
    R = np.array([[a.channels[k] for k in keys] for a, _ in outs])
    F = np.array([[b.channels[k] for k in keys] for _, b in outs])
    groups = [_group(k) for k in keys]
    scale = {g: float(np.max(np.abs(R[:, [i for i, h in enumerate(groups) if h == g]])))
             for g in set(groups)}
    for j, key in enumerate(keys):
        assert_allclose(F[:, j], R[:, j], rtol=RTOL, atol=RTOL * scale[groups[j]] + ATOL_SI,
                        err_msg=f"channel {key}")
    U = np.array([a.u for a, _ in outs])
    V = np.array([b.u for _, b in outs])
    assert_allclose(V, U, rtol=RTOL, atol=RTOL * np.max(np.abs(U)) + ATOL_SI)


def _group(key: str) -> str:
    """Channels of one vector share a scale: u_3 -> u, u_3_req -> u_req, e_hand_2 -> e_hand."""
    return re.sub(r"_\d+(_req)?$", r"\1", key)


def random_states(rng: np.random.Generator, q0: Any, n: int, *, dq: float = 0.2,
                  dv: float = 1.0, extra: dict[str, Any] | None = None) -> list[Measurement]:
    q0 = np.asarray(q0, dtype=float)
    out = []
    for k in range(n):
        sig = {"q": q0 + dq * rng.standard_normal(q0.size), "v": dv * rng.standard_normal(q0.size)}
        for name, f in (extra or {}).items():
            sig[name] = np.asarray(f(k), dtype=float)
        out.append(Measurement(k * 1e-3, sig))
    return out


def panda_plane_levels(model: Any, plant: RigidBodyPlant) -> list[Level]:
    """The three levels of panda-plane: plane constraint, 3-D hand in plane axes, posture."""
    fid = plant.frame_id("panda_hand_tcp")
    p0 = plant.frame_position(plant.q0, fid)
    tilt = 0.35
    n = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    t1 = np.array([1.0, 0.0, 0.0])
    S = np.vstack([t1, np.cross(n, t1), n])
    path = SumReference((Circle(S @ p0 + [0.02 - 0.05, 0.0, 0.0], 0.05, 1.5),
                         Ramp([0.0, 0.0, 0.0], [0.0, 0.0, 0.02], 0.05, 0.1)))
    return [
        Level("plane", [virtual_constraint(PointOnPlane(model, "panda_hand_tcp", point=p0,
                                                        normal=n), 20.0, name="plane")],
              Linear(100.0)),
        Level("hand", [TrackingManifold(FramePosition(model, "panda_hand_tcp", directions=S),
                                        path, 10.0, name="hand")], Linear(50.0)),
        Level("posture", [TrackingManifold(JointTask(range(7), 7, unit="rad"),
                                           Constant(plant.q0), 5.0, name="posture")],
              Linear(20.0)),
    ]


# ------------------------------------------------------------------------------------------------
# the small linear algebra against numpy
def _entries(module: Any, names: tuple[str, ...]) -> Any:
    """Jitted entries from Python to ``module``'s kernels ``names``: only compiled code calls
    them (``jit_options.CALLEE``: no CPython wrapper of their own)."""
    from types import SimpleNamespace

    from numba import njit

    def entry(fn: Any) -> Any:
        return njit(lambda *args: fn(*args))

    return SimpleNamespace(**{name: entry(getattr(module, name)) for name in names})


def test_linear_algebra_kernels_match_lapack(rng: np.random.Generator) -> None:
    from slidingmodes.engine import linalg

    la = _entries(linalg, ("jacobi_eigh", "tridiagonalize", "sturm_count", "reflect",
                           "tridiagonal_solve", "cholesky", "cholesky_solve", "cholesky_inverse"))

    for n, rank in ((7, 7), (7, 4), (3, 2), (6, 6), (2, 1)):
        B = rng.standard_normal((n, rank)) * rng.uniform(0.1, 3.0, rank)
        A = B @ B.T
        buf = np.zeros(8 * n * n + 8 * n)
        oA, oL, oW, oI, oV = 0, n * n, 2 * n * n, 3 * n * n, 4 * n * n
        ow, od, oe, ob, oz, oy, ol = (5 * n * n + i * n for i in range(7))
        buf[oA:oA + n * n] = A.ravel()
        s_ref = np.linalg.eigvalsh(A)
        scale = float(np.trace(A))
        # Jacobi: ascending eigenvalues, orthonormal vectors, reconstruction
        la.jacobi_eigh(buf, oA, n, oW, ow, oV)
        w, V = buf[ow:ow + n], buf[oV:oV + n * n].reshape(n, n)
        assert_allclose(w, s_ref, rtol=0, atol=1e-13 * scale)
        assert_allclose(V.T @ V, np.eye(n), rtol=0, atol=1e-13)
        assert_allclose(V @ np.diag(w) @ V.T, A, rtol=0, atol=1e-13 * scale)
        # Sturm count on the Householder tridiagonal form, at thresholds between eigenvalues
        la.tridiagonalize(buf, oA, n, oW, od, oe, ob)
        T = np.diag(buf[od:od + n]) + np.diag(buf[oe:oe + n - 1], 1) + np.diag(buf[oe:oe + n - 1], -1)
        assert_allclose(np.linalg.eigvalsh(T), s_ref, rtol=0, atol=1e-13 * scale)
        for x in (1e-8 * scale, 0.5 * (s_ref[n // 2] + s_ref[n // 2 - 1]), 2 * scale):
            assert la.sturm_count(buf, od, oe, n, x) == int(np.count_nonzero(s_ref < x))
        # the damped solve through T equals U diag(s / (s^2 + mu^2)) U^T r (kept directions)
        r = rng.standard_normal(n)
        mu = 1e-4 * scale
        s, U = np.linalg.eigh(A)
        f_ref = U @ ((U.T @ r) * np.maximum(s, 0) / (np.maximum(s, 0) ** 2 + mu * mu))
        buf[oz:oz + n] = r
        la.reflect(buf, oW, n, ob, oz, True)
        assert la.tridiagonal_solve(buf, od, oe, n, mu, oz, oy, ol)
        la.reflect(buf, oW, n, ob, oy, False)
        kept = U[:, s > 1e-8 * scale]
        assert_allclose(kept.T @ buf[oy:oy + n], kept.T @ f_ref, rtol=0,
                        atol=1e-10 * np.max(np.abs(f_ref)))
        # the reduction in place (the hierarchy's lowest level: A overwritten by the reflectors)
        buf[oI:oI + n * n] = A.ravel()
        la.tridiagonalize(buf, oI, n, oI, od, oe, ob)
        T = np.diag(buf[od:od + n]) + np.diag(buf[oe:oe + n - 1], 1) + np.diag(buf[oe:oe + n - 1], -1)
        assert_allclose(np.linalg.eigvalsh(T), s_ref, rtol=0, atol=1e-13 * scale)
        buf[oz:oz + n] = r
        la.reflect(buf, oI, n, ob, oz, True)
        assert la.tridiagonal_solve(buf, od, oe, n, mu, oz, oy, ol)
        la.reflect(buf, oI, n, ob, oy, False)
        assert_allclose(kept.T @ buf[oy:oy + n], kept.T @ f_ref, rtol=0,
                        atol=1e-10 * np.max(np.abs(f_ref)))
        if rank == n:  # Cholesky: factor, solve, inverse; the shifted factor fails past s_min
            assert la.cholesky(buf, oA, n, 0.0, oL)
            L = np.tril(buf[oL:oL + n * n].reshape(n, n))
            assert_allclose(L @ L.T, A, rtol=0, atol=1e-13 * scale)
            buf[oz:oz + n] = r
            la.cholesky_solve(buf, oL, n, oz, oy)
            assert_allclose(buf[oy:oy + n], np.linalg.solve(A, r), rtol=1e-10)
            la.cholesky_inverse(buf, oL, n, oW, oI)
            assert_allclose(buf[oI:oI + n * n].reshape(n, n), np.linalg.inv(A), rtol=1e-10,
                            atol=1e-12 * np.max(np.abs(np.linalg.inv(A))))
            assert la.cholesky(buf, oA, n, 0.99 * s_ref[0], oL)
            assert not la.cholesky(buf, oA, n, 1.01 * s_ref[0], oL)
            buf[oz:oz + n] = r
            la.tridiagonalize(buf, oA, n, oW, od, oe, ob)
            la.reflect(buf, oW, n, ob, oz, True)
            assert la.tridiagonal_solve(buf, od, oe, n, 0.0, oz, oy, ol)
            la.reflect(buf, oW, n, ob, oy, False)
            assert_allclose(buf[oy:oy + n], np.linalg.solve(A, r), rtol=1e-9)
        else:
            assert not la.cholesky(buf, oA, n, 1e-8 * scale, oL)


# ------------------------------------------------------------------------------------------------
# frame kinematics read in place from Pinocchio's Data
@pytest.mark.parametrize("robot,frames", [
    ("panda", ["panda_hand_tcp", "panda_link4", "panda_link0"]),
    ("ur5", ["tool0", "forearm_link"]),
    ("double_pendulum", ["link2", "link1"]),
])
def test_frame_kinematics_match_pinocchio(rng: np.random.Generator, robot: str,
                                          frames: list[str]) -> None:
    plant = RigidBodyPlant.from_robot(robot)
    model = plant.nominal_model()
    nv = model.nv
    levels = [Level("frames", [TrackingManifold(FramePosition(model, fr), Constant(np.zeros(3)),
                                                1.0, name=f"f{i}") for i, fr in enumerate(frames)],
                    Linear(1.0))]  # the lowest level may have more rows than nv
    c = SlidingModeController(model, levels, period=1e-3, velocity_signal="v")
    fast = compile_step(c, required=True)
    for _ in range(5):
        q = plant.q0 + rng.uniform(-1.0, 1.0, nv)
        err = fast.check_binding(q, rng.standard_normal(nv))  # placement, LWA J6, J'v
        assert err < 1e-12


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("estimator", [DisturbanceObserver(g=math.inf), DisturbanceObserver(g=300.0),
                                       ExactModel(), NoEstimate()])
def test_panda_plane_levels_random_states(rng: np.random.Generator, panda: RigidBodyPlant,
                                          estimator: Any) -> None:
    model = panda.nominal_model()
    ref, fast = pair(model, panda_plane_levels(model, panda), estimator=estimator,
                     actuation=DirectActuation(symmetric_clip(panda.effort_limit)),
                     velocity_signal="v")
    meas = random_states(rng, panda.q0, 40)
    outs = run_pair(ref, fast, meas, model.evaluate(panda.q0, np.zeros(7)).n)
    assert_same(outs)
    # the structural rank report of panda-plane: the hand loses its normal, the posture 3
    ch = outs[-1][1].channels
    assert (ch["rank_loss_plane"], ch["rank_loss_hand"], ch["rank_loss_posture"]) == (0, 1, 3)
    assert any(a.channels["saturated"] for a, _ in outs)  # the clip was active somewhere


def contact_levels(model: Any, plant: RigidBodyPlant, *, stacked: bool) -> list[Level]:
    """The levels of panda-contact (interaction manifold with force tracking and compliance,
    orientation, posture); ``stacked``: the orientation manifold shares the contact level."""
    fid = plant.frame_id("panda_hand_tcp")
    p0 = plant.frame_position(plant.q0, fid)
    R0 = plant.frame_rotation(plant.q0, fid)
    S = np.diag([1.0, 1.0, -1.0])
    path = SumReference((Ramp(S @ p0, S @ p0 + [0.0, 0.0, 0.03], 0.0, 0.05),
                         Ramp(np.zeros(3), [0.05, 0.0, 0.0], 0.02, 0.04)))
    contact = CompliantForceTracking(
        FramePosition(model, "panda_hand_tcp", directions=S), path, 20.0,
        compliance=[2e-3, 0.0, 0.0], force_axes=[2],
        force_reference=Sinusoid([10.0], [12.0], [120.0], -0.5 * math.pi), admittance=0.005,
        switch=ContactSwitch(f_on=1.0, lost_time=0.004), name="contact")
    ori = TrackingManifold(FrameOrientation(model, "panda_hand_tcp", base_rotation=R0),
                           Constant(np.zeros(3)), 20.0, name="orientation")
    post = TrackingManifold(JointTask(range(7), 7, unit="rad"), Constant(plant.q0), 5.0,
                            name="posture")
    if stacked:
        return [Level("contact", [contact, ori], Linear(60.0)), Level("posture", [post],
                                                                      Linear(20.0))]
    return [Level("contact", [contact], Linear(60.0)), Level("orientation", [ori], Linear(60.0)),
            Level("posture", [post], Linear(20.0))]


def force_profile(k: int) -> list[float]:
    """A table force that comes, goes (longer than lost_time) and comes back (world z up)."""
    on = 8 <= k < 20 or 30 <= k < 45
    return [0.3, -0.2, -6.0 - 0.2 * k] if on else [0.0, 0.0, 0.0]  # pressing: F_e points down


@pytest.mark.parametrize("stacked", [False, True])
@pytest.mark.parametrize("estimator", [EquivalentControlEstimate(),
                                       TaskDisturbanceObserver(150.0)])
def test_panda_contact_levels_switch_modes(rng: np.random.Generator, panda: RigidBodyPlant,
                                           stacked: bool, estimator: Any) -> None:
    model = panda.nominal_model()
    ref, fast = pair(model, contact_levels(model, panda, stacked=stacked), estimator=estimator,
                     actuation=DirectActuation(symmetric_clip(panda.effort_limit)),
                     velocity_signal="v")
    meas = random_states(rng, panda.q0, 55, dq=0.05, dv=0.3, extra={"F_e": force_profile})
    outs = run_pair(ref, fast, meas)
    assert_same(outs)
    modes = [a.channels["contact_contact"] for a, _ in outs]
    assert 0.0 in modes and 1.0 in modes and sum(np.diff(modes) != 0) >= 3  # free/contact/free...


def test_ur5_pose_and_laws(rng: np.random.Generator, ur5: RigidBodyPlant) -> None:
    """A 6-D pose above a posture that has no direction left (all lost), relay-type laws, a
    norm bound (eq. (6)) and the task-level disturbance observer."""
    model = ur5.nominal_model()
    fid = ur5.frame_id("tool0")
    R0 = ur5.frame_rotation(ur5.q0, fid)
    p0 = ur5.frame_position(ur5.q0, fid)
    pose_ref = SumReference((Constant(np.concatenate([p0, np.zeros(3)])),
                             Sinusoid(np.zeros(6), [0.02, 0.01, 0.0, 0.05, 0.0, 0.02], 3.0, 0.2)))
    levels = [
        Level("pose", [TrackingManifold(FramePose(model, "tool0", base_rotation=R0), pose_ref,
                                        15.0, name="pose")], BoundaryLayerRelay(40.0, 0.05)),
        Level("posture", [TrackingManifold(JointTask(range(6), 6, unit="rad"), Constant(ur5.q0),
                                           4.0, name="posture")], Relay(2.0)),
    ]
    ref, fast = pair(model, levels, estimator=TaskDisturbanceObserver(200.0),
                     actuation=DirectActuation(NormSaturation(120.0)), velocity_signal="v")
    outs = run_pair(ref, fast, random_states(rng, ur5.q0, 40, dq=0.1, dv=0.5))
    assert_same(outs)
    assert outs[-1][1].channels["rank_loss_posture"] == 6


def test_ur5_stacked_constraints_gain_actuation(rng: np.random.Generator,
                                                ur5: RigidBodyPlant) -> None:
    """Two constraints stacked in one level (point on a plane, tool axis along a direction), a
    distance constraint, a waypoint path, a finite-time law, gain actuation with a clip and the
    gravity-only feedforward."""
    model = ur5.nominal_model(feedforward="gravity")
    fid = ur5.frame_id("tool0")
    p0 = ur5.frame_position(ur5.q0, fid)
    z = ur5.frame_rotation(ur5.q0, fid)[:, 2]
    wp = Waypoints([0.0, 0.01, 0.03, 0.05], [[0.0], [0.01], [-0.01], [0.0]])
    levels = [
        Level("constraints", [
            virtual_constraint(PointOnPlane(model, "tool0", point=p0, normal=[0.0, 0.3, 1.0]),
                               10.0, name="plane"),
            virtual_constraint(AxisAlignment(model, "tool0", axis=[0, 0, 1], direction=z), 8.0,
                               name="axis")], Linear([80.0, 60.0, 60.0])),
        Level("distance", [TrackingManifold(
            FrameDistance(model, "tool0", "shoulder_link", distance=0.5), wp, 6.0,
            name="distance")], FiniteTime(3.0, 0.7)),
        Level("posture", [TrackingManifold(JointTask([0, 2, 4], 6), Constant(ur5.q0[[0, 2, 4]]),
                                           3.0, name="posture")], Linear(10.0)),
    ]
    ref, fast = pair(model, levels, estimator=ExactModel(),
                     actuation=GainActuation([2.0, 2.0, 1.5, 1.0, 1.0, 1.0],
                                             ClipSaturation(-40.0, 40.0)), velocity_signal="v")
    outs = run_pair(ref, fast, random_states(rng, ur5.q0, 40, dq=0.1, dv=0.5))
    assert_same(outs)


def test_double_pendulum_differenced_velocity(rng: np.random.Generator,
                                              pendulum: RigidBodyPlant) -> None:
    """Backward-differenced velocity (no velocity sensor), the error-difference rate, a
    low-pass equivalent-control estimate (finite g) and no feedforward."""
    model = pendulum.nominal_model(feedforward="none")
    levels = [
        Level("tip", [TrackingManifold(
            FramePosition(model, "link2", directions=[[1.0, 0.0, 0.0]]),
            Sinusoid([0.1], [0.05], [8.0]), 12.0, error_rate="difference", name="tip")],
            Linear(80.0)),
        Level("posture", [TrackingManifold(JointTask([0, 1], 2), Constant([0.3, -0.4]), 4.0,
                                           name="posture")], Linear(20.0)),
    ]
    ref, fast = pair(model, levels, estimator=EquivalentControlEstimate(g=120.0),
                     initial_velocity=[0.1, -0.2])
    q = np.array([0.3, -0.4])
    meas = []
    for k in range(60):  # a smooth path with an irregular sample time (dt = max(t - t_prev, T))
        q = q + 1e-3 * np.array([0.5 * math.cos(3 * k * 1e-3), -0.3]) + 1e-5 * rng.standard_normal(2)
        meas.append(Measurement(k * 1e-3 + (2e-3 if k > 30 else 0.0), {"q": q.copy()}))
    assert_same(run_pair(ref, fast, meas))


def test_force_limit_and_super_twisting_on_a_rigid_body(rng: np.random.Generator,
                                                       pendulum: RigidBodyPlant) -> None:
    """The force-limited manifold (both modes, the switches and their sigma_{k-1}) and the
    super-twisting law (its integral state over the run) in the rigid-body step."""
    from slidingmodes.manifolds.force_limit import ForceLimitedTracking

    model = pendulum.nominal_model()
    levels = [
        Level("x", [ForceLimitedTracking(JointTask([0], 2), Sinusoid([0.3], [0.05], [30.0]), 40.0,
                                         force_signal="F", F_r=Sinusoid([1.0], [0.2], [5.0]),
                                         eta_F=1e-3, D_F=500.0, delta_x=0.02)],
              SuperTwisting(3.0, 40.0)),
        Level("posture", [TrackingManifold(JointTask([1], 2), Constant([-0.4]), 4.0,
                                           name="posture")], SuperTwisting([2.0], [30.0])),
    ]
    ref, fast = pair(model, levels, estimator=EquivalentControlEstimate(g=200.0),
                     velocity_signal="v")
    force = np.concatenate([np.zeros(10), np.full(20, 2.0), np.zeros(15), np.full(15, 1.5)])
    meas = random_states(rng, pendulum.q0, 60, dq=0.02, dv=0.1,
                         extra={"F": lambda k: [force[k]]})
    outs = run_pair(ref, fast, meas)
    modes = [a.channels["force_mode"] for a, _ in outs]
    assert 0.0 in modes and 1.0 in modes  # both modes were visited
    assert_same(outs)


# ------------------------------------------------------------------------------------------------
# faults, warnings, errors: the same defined behaviour
def test_faults_hold_the_command_and_warn_once(rng: np.random.Generator,
                                               panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    ref, fast = pair(model, panda_plane_levels(model, panda), estimator=DisturbanceObserver(300.0),
                     velocity_signal="v")
    meas = random_states(rng, panda.q0, 30, dq=0.05, dv=0.2, extra={"temperature": lambda k: [20.0]})
    meas[0].signals["q"] = meas[0].signals["q"].copy()
    meas[0].signals["q"][3] = math.nan  # fault 1 at the very first sample
    meas[8].signals["v"] = meas[8].signals["v"].copy()
    meas[8].signals["v"][2] = math.inf  # fault 1
    meas[12].signals["temperature"] = np.array([math.nan])  # a signal the controller does not use
    meas[17].signals["v"] = np.full(7, 1e200)  # finite measurement, non-finite torque: fault 2
    meas[18].signals["v"] = np.full(7, 1e200)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        outs = run_pair(ref, fast, meas)
    assert_same(outs[1:])
    # a fault at the very first sample: the initial command is held, and recorded as such
    assert outs[0][0].channels == outs[0][1].channels
    first = outs[0][0]
    assert first.channels["fault"] == 1.0
    assert_allclose([first.channels[f"u_{i}"] for i in range(first.u.size)], first.u, rtol=0)
    assert_allclose(outs[0][1].u, outs[0][0].u, rtol=0, atol=0)
    for k, kind in ((8, 1.0), (12, 1.0), (17, 2.0), (18, 2.0)):
        assert outs[k][1].channels["fault"] == kind
        assert_allclose(outs[k][1].u, outs[k - 1][1].u, rtol=0, atol=0)  # held
    msgs = [str(w.message) for w in rec if issubclass(w.category, FaultWarning)]
    assert len(msgs) == 4  # one per kind and controller
    assert sorted(msgs[::2]) == sorted(msgs[1::2])  # the same texts from both engines


def test_replaced_pinocchio_data_is_rebound(rng: np.random.Generator,
                                            panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    ref, fast = pair(model, panda_plane_levels(model, panda), estimator=ExactModel(),
                     velocity_signal="v")
    meas = random_states(rng, panda.q0, 12, dq=0.05, dv=0.2)
    ref.reset(meas[0])
    fast.reset(meas[0])
    outs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankLossWarning)
        for k, m in enumerate(meas):
            if k == 6:  # the model gets a new Data: the compiled step must read the new buffers
                model.data = model.pin_model.createData()
            outs.append((ref.step(m), fast.step(m)))
    assert_same(outs)


def test_rank_warning_and_warnings_as_errors(rng: np.random.Generator,
                                             panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    ref, fast = pair(model, panda_plane_levels(model, panda), estimator=ExactModel(),
                     velocity_signal="v")
    meas = random_states(rng, panda.q0, 6, dq=0.05, dv=0.2)
    for c in (ref, fast):
        c.reset(meas[0])
    strip = re.compile(r"eigenvalue ratio \S+")
    texts = []
    for c in (ref, fast):
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            c.step(meas[0])
        texts.append(sorted(strip.sub("", str(w.message)) for w in rec))
    assert texts[0] == texts[1] and len(texts[0]) == 2
    assert "level 'hand' lost 1 of 3 directions" in texts[0][0]
    # a warning turned into an error leaves the step uncommitted on both engines
    for c in (ref, fast):
        c.reset(meas[0])
        with warnings.catch_warnings():
            warnings.simplefilter("error", RankLossWarning)
            with pytest.raises(RankLossWarning):
                c.step(meas[1])
    outs = [(ref.step(m), fast.step(m)) for m in meas[2:]]
    assert_same(outs)


def test_model_errors_are_the_same(panda: RigidBodyPlant) -> None:
    model = panda.nominal_model()
    fid = panda.frame_id("panda_hand_tcp")
    R0 = panda.frame_rotation(panda.q0, fid)
    flip = np.diag([1.0, -1.0, -1.0])  # pi about x: the chart's singularity
    cases = [
        (TrackingManifold(FrameOrientation(model, "panda_hand_tcp", base_rotation=R0 @ flip),
                          Constant(np.zeros(3)), 1.0, name="o"), "orientation chart origin"),
        (TrackingManifold(FrameDistance(model, "panda_hand_tcp", "panda_hand_tcp_joint",
                                        distance=0.1), Constant([0.0]), 1.0, name="d"),
         "coincide"),
    ]
    m0 = Measurement(0.0, {"q": panda.q0.copy(), "v": np.zeros(7)})
    for man, text in cases:
        for c in pair(model, [Level("x", [man], Linear(1.0))], velocity_signal="v"):
            c.reset(m0)
            with pytest.raises(ModelError, match=text) as exc:
                c.step(m0)
            msg = str(exc.value)
        assert text in msg


def test_support_and_engine_choice(panda: RigidBodyPlant) -> None:
    from slidingmodes.engine import unsupported_reason

    model = panda.nominal_model()
    m0 = Measurement(0.0, {"q": panda.q0.copy(), "v": np.zeros(7)})
    user = ConstraintFunction(lambda q: np.array([q[0] - 0.1]),
                              lambda q: np.eye(1, 7), nv=7, q_check=panda.q0)
    levels = [Level("c", [virtual_constraint(user, 5.0)], Linear(10.0))]
    c = SlidingModeController(model, levels, period=1e-3, velocity_signal="v")
    assert "ConstraintFunction" in unsupported_reason(c)
    run = CompiledController(c)
    run.reset(m0)
    assert run.fast is None  # "auto" stays on the reference
    assert run.step(m0).channels["fault"] == 0.0
    with pytest.raises(ParameterError, match="ConstraintFunction"):
        CompiledController(SlidingModeController(model, levels, period=1e-3, velocity_signal="v",
                                                 engine="compiled")).reset(m0)
    with pytest.raises(ParameterError, match="engine"):
        SlidingModeController(model, levels, period=1e-3, velocity_signal="v", engine="fast")
    one = SlidingModeController(ConstantInertiaModel(1.0), [Level("x", [TrackingManifold(
        JointTask([0], 1), Constant([0.0]), 1.0)], Linear(1.0))], period=1e-3)
    assert "ConstantInertiaModel" in unsupported_reason(one)
    auto = SlidingModeController(model, panda_plane_levels(model, panda), period=1e-3,
                                 velocity_signal="v")
    run = CompiledController(auto)
    run.reset(m0)
    assert run.fast is not None  # "auto" compiles what it supports
    with pytest.raises(ParameterError, match="tau_init"):
        CompiledController(SlidingModeController(model, panda_plane_levels(model, panda),
                                                 period=1e-3, velocity_signal="v",
                                                 engine="compiled")).reset(m0, 0.0)


# ------------------------------------------------------------------------------------------------
# short closed loops of the two Panda scenarios: the same trajectories on both engines
def _closed_loop(name: str, params: dict[str, Any]) -> Any:
    from slidingmodes.engine import simulate
    from slidingmodes.experiment.files import load_builtin

    sc = load_builtin(name)
    trajs = []
    for engine in ("reference", "auto"):
        parts = sc.build(params)
        parts.controller.engine = engine
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RankLossWarning)
            trajs.append(simulate(parts.world, parts.controller, parts.sensors,
                                  parts.timing, tau_init=parts.tau_init))
        assert compile_step(parts.controller) is not None  # "auto" runs the compiled step
    a, b = trajs
    assert list(a) == list(b)
    for key in a:
        x, y = a[key], b[key]
        # closed loop: rounding differences of one step feed back through the plant (measured
        # about 1e-11 of the channel's scale over these runs)
        assert_allclose(y, x, rtol=1e-9, atol=1e-9 * float(np.max(np.abs(x))) + 1e-13,
                        err_msg=key)
    return a


def test_panda_plane_closed_loop_same_trajectory() -> None:
    tr = _closed_loop("panda-plane", {"duration": 0.35, "push_start": 0.1, "push_duration": 0.1,
                                      "compare_without_observer": False})
    assert np.max(np.abs(tr["e_plane_0"])) > 1e-6  # the push moved the hand off the plane


def test_panda_contact_closed_loop_same_trajectory() -> None:
    tr = _closed_loop("panda-contact", {"duration": 0.35, "table_gap": 0.004,
                                        "approach_time": 0.1, "settle_time": 0.0})
    assert np.max(tr["contact_contact"]) == 1.0  # the hand reached the table
