"""The five-bar closed chain: the x-y master of Section III-E (physics notes §D.5, §E.5).

Geometry (physics notes §D.5): base joints at A_1,2 = (-/+ 0.05, 0) m, proximal rods of 0.15 m
(0.10 kg), distal rods of 0.20 m (0.12 kg), rotor armature 2e-5 kg m^2 on the two actuated base
joints, joint friction 2e-4 N m s + 5e-3 N m Coulomb (smoothed by tanh), |tau_a| <= 2 N m. Home
q_1 = 110 deg, q_2 = 70 deg puts the handle at P = (0, 0.313) m, upper-elbow assembly.

Pinocchio model (built programmatically, no URDF): two 2R chains of ``JointModelRZ`` in the x-y
plane, the distal tips carrying the frames ``tip_1`` and ``tip_2`` (the handle frame ``handle``
coincides with ``tip_1``). Pinocchio needs depth-first joint order, so the generalized coordinates
are

    q = [q_1, e_1, q_2, e_2]   [rad]

with q_1, q_2 the actuated base angles (from the x axis) and e_1, e_2 the passive elbow angles
*relative* to their proximal link. ``ACTUATED = (0, 2)``, ``PASSIVE = (1, 3)``.

The physical constraint is the loop closure phi(q) = p_tip1(q) - p_tip2(q) in R^2 (world x, y),
a :class:`LoopClosure` task map: the same object serves the physical constraint (its multipliers
are the Lagrange multipliers of eqs. (15)-(16)) and, on the open chain, a virtual constraint
(a :class:`~slidingmodes.manifolds.tracking.TrackingManifold` with a zero reference, eq. (23)).

:class:`ConstrainedRigidBodyModel` is the controller's model of the closed chain: its
:class:`~slidingmodes.core.model.ModelState` has P = N_phi M^-1 and a0 = -J~_phi J_phi' v
(eq. (16), physics notes §E.1), so the controller and the hierarchy realize eq. (36) with
J_T = J_xT N_phi without any change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import Context, ModelState, TaskEval, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ModelError, ParameterError
from .rigid_body import RigidBodyModel, RigidBodyPlant, load_pinocchio

#: velocity indices of the actuated base joints q_1, q_2 and of the passive elbows e_1, e_2
ACTUATED = (0, 2)
PASSIVE = (1, 3)
JOINT_NAMES = ("base_1", "elbow_1", "base_2", "elbow_2")
HOME_DEG = (110.0, 70.0)


@dataclass(frozen=True)
class FiveBarGeometry:
    """Geometry and inertia of the five-bar (physics notes §D.5; SI units).

    Args:
        base_half_span: half the distance between the base joints [m]; A_1,2 = (-/+ s, 0).
        proximal_length: proximal rod length l_1 [m]. distal_length: distal rod length l_2 [m].
        proximal_mass, distal_mass: rod masses [kg] (uniform thin rods, I = m l^2 / 12 at the
            centre).
        armature: rotor inertia reflected to each actuated joint [kg m^2].
    """

    base_half_span: float = 0.05
    proximal_length: float = 0.15
    distal_length: float = 0.20
    proximal_mass: float = 0.10
    distal_mass: float = 0.12
    armature: float = 2e-5

    def __post_init__(self) -> None:
        for name in ("base_half_span", "proximal_length", "distal_length", "proximal_mass",
                     "distal_mass"):
            val = getattr(self, name)
            if not (val > 0) or not math.isfinite(val):
                unit = "kg" if name.endswith("mass") else "m"
                raise ParameterError(name, val, f"a finite value > 0 [{unit}]")
        if not (self.armature >= 0) or not math.isfinite(self.armature):
            raise ParameterError("armature", self.armature, "a finite value >= 0 [kg m^2]")

    @property
    def bases(self) -> FloatArray:
        """Base joint positions A_1, A_2 [m], shape (2, 2)."""
        s = self.base_half_span
        return np.array([[-s, 0.0], [s, 0.0]])


def home_actuated() -> FloatArray:
    """Home angles (q_1, q_2) = (110, 70) deg, in [rad]."""
    return np.radians(np.array(HOME_DEG))


def _gravity_vector(gravity: ArrayLike) -> FloatArray:
    g = np.asarray(gravity, dtype=float).ravel()
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ParameterError("gravity", np.asarray(gravity).tolist(),
                             "a finite 3-vector [m/s^2] in world axes (x-y is the plane)")
    return g


def build_five_bar_model(geometry: FiveBarGeometry | None = None, *,
                         gravity: ArrayLike = (0.0, 0.0, -9.81)) -> Any:
    """The Pinocchio model of the five-bar as two open 2R chains (module docstring).

    Args:
        geometry: dimensions and inertias (default: physics notes §D.5).
        gravity: gravity vector [m/s^2] in world axes; the mechanism moves in the x-y plane, so
            the default (0, 0, -9.81) (a horizontal plane, the bilateral master) has no effect;
            (0, -9.81, 0) is the vertical-plane reference example of §E.5.
    """
    pin = load_pinocchio()
    geo = geometry or FiveBarGeometry()
    g = _gravity_vector(gravity)
    l1, l2 = geo.proximal_length, geo.distal_length
    model = pin.Model()
    model.name = "five_bar"

    def rod(m: float, length: float) -> Any:
        c = m * length * length / 12.0
        return pin.Inertia(m, np.array([0.5 * length, 0.0, 0.0]), np.diag([0.0, c, c]))

    def at(x: float, y: float = 0.0) -> Any:
        return pin.SE3(np.eye(3), np.array([x, y, 0.0]))

    tips = []
    for k, (ax, ay) in enumerate(geo.bases):
        jb = model.addJoint(0, pin.JointModelRZ(), at(ax, ay), JOINT_NAMES[2 * k])
        model.appendBodyToJoint(jb, rod(geo.proximal_mass, l1), pin.SE3.Identity())
        je = model.addJoint(jb, pin.JointModelRZ(), at(l1), JOINT_NAMES[2 * k + 1])
        model.appendBodyToJoint(je, rod(geo.distal_mass, l2), pin.SE3.Identity())
        tips.append(je)
    model.addFrame(pin.Frame("tip_1", tips[0], at(l2), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tip_2", tips[1], at(l2), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("handle", tips[0], at(l2), pin.FrameType.OP_FRAME))
    arm = np.zeros(model.nv)
    arm[list(ACTUATED)] = geo.armature
    model.armature = arm
    model.gravity = pin.Motion(g, np.zeros(3))
    return model


# ---- closed-form kinematics ------------------------------------------------------------
def _as_pair(x: ArrayLike, name: str, unit: str) -> FloatArray:
    a = np.asarray(x, dtype=float).ravel()
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ParameterError(name, np.asarray(x).tolist(), f"two finite values [{unit}]")
    return a


def closed_configuration(q_a: ArrayLike, geometry: FiveBarGeometry | None = None) -> FloatArray:
    """The closed configuration q = [q_1, e_1, q_2, e_2] for base angles q_a = (q_1, q_2) [rad].

    Upper-elbow assembly: the handle P is the intersection of the circles of radius l_2 around
    the elbows E_1, E_2 on the left of E_1 -> E_2 (above them near home). Raises
    :class:`ModelError` when the elbows are too far apart (or coincide) to close the loop.
    """
    geo = geometry or FiveBarGeometry()
    qa = _as_pair(q_a, "q_a", "rad")
    return np.array(closed_elbows(float(qa[0]), float(qa[1]), geo))


def closed_elbows(q1: float, q2: float, geo: FiveBarGeometry) -> tuple[float, float, float, float]:
    """:func:`closed_configuration` on two finite floats, unchecked: (q_1, e_1, q_2, e_2), the
    same operations in the same order on scalars (the sites' loop calls it every control step
    through ``TeleoperatorWorld.measured_q``)."""
    l1, l2 = geo.proximal_length, geo.distal_length
    s = geo.base_half_span
    e1x, e1y = -s + l1 * math.cos(q1), 0.0 + l1 * math.sin(q1)
    e2x, e2y = s + l1 * math.cos(q2), 0.0 + l1 * math.sin(q2)
    dx, dy = e2x - e1x, e2y - e1y
    dn = float(np.hypot(dx, dy))  # libm's hypot (math.hypot rounds differently)
    if not (1e-12 < dn < 2.0 * l2):
        raise ModelError(
            f"the five-bar cannot close at q_a = {np.degrees([q1, q2]).round(3).tolist()} deg: "
            f"elbow distance {dn:.6g} m must lie in (0, 2 l_2 = {2 * l2:g} m)"
        )
    h = math.sqrt(l2 * l2 - 0.25 * dn * dn)
    px = (e1x + 0.5 * dx) + (h * -dy) / dn
    py = (e1y + 0.5 * dy) + (h * dx) / dn
    t1 = math.atan2(py - e1y, px - e1x)
    t2 = math.atan2(py - e2y, px - e2x)
    return (q1, math.remainder(t1 - q1, 2.0 * math.pi), q2,
            math.remainder(t2 - q2, 2.0 * math.pi))


def handle_position(q_a: ArrayLike, geometry: FiveBarGeometry | None = None) -> FloatArray:
    """Handle position P(q_a) [m], shape (2,), by the closed-form upper-elbow FK."""
    geo = geometry or FiveBarGeometry()
    q = closed_configuration(q_a, geo)
    a1 = q[0]
    a2 = q[0] + q[1]
    A = geo.bases[0]
    return A + geo.proximal_length * np.array([math.cos(a1), math.sin(a1)]) + \
        geo.distal_length * np.array([math.cos(a2), math.sin(a2)])


def inverse_kinematics(P: ArrayLike, geometry: FiveBarGeometry | None = None) -> FloatArray:
    """Base angles q_a = (q_1, q_2) [rad] that put the handle at P [m] (shape (2,)).

    Working mode of the home posture: the elbow of chain 1 on the left of A_1 -> P, the elbow of
    chain 2 on the right of A_2 -> P. Raises :class:`ModelError` outside the workspace.
    """
    geo = geometry or FiveBarGeometry()
    p = _as_pair(P, "P", "m")
    l1, l2 = geo.proximal_length, geo.distal_length
    out = np.empty(2)
    for k, side in ((0, 1.0), (1, -1.0)):
        A = geo.bases[k]
        d = p - A
        dn = float(np.hypot(d[0], d[1]))
        if not (abs(l1 - l2) < dn < l1 + l2):
            raise ModelError(
                f"handle position {p.tolist()} m is outside the workspace of chain {k + 1} "
                f"(distance {dn:.6g} m to its base must lie in ({abs(l1 - l2):g}, {l1 + l2:g}) m)"
            )
        a = (l1 * l1 - l2 * l2 + dn * dn) / (2.0 * dn)
        h = math.sqrt(max(l1 * l1 - a * a, 0.0))
        u = d / dn
        E = A + a * u + side * h * np.array([-u[1], u[0]])
        out[k] = math.atan2(E[1] - A[1], E[0] - A[0])
    return out


# ---- task maps on a rigid-body model ---------------------------------------------------
class PlanarFramePosition(TaskMap):
    """x = (p_x, p_y) of a frame in world axes [m]; J = the x, y rows of its LOCAL_WORLD_ALIGNED
    Jacobian (2, nv); J' v from Pinocchio's classical acceleration at q'' = 0.

    Args:
        model: the rigid-body model whose evaluated ``ModelState`` the task reads (its
            ``data`` must come from this model's ``evaluate``).
        frame: frame name (an unknown name lists the frames).
    """

    unit = "m"

    def __init__(self, model: RigidBodyModel, frame: str) -> None:
        self.model = model
        self.frame = frame
        self.fid = model.frame_id(frame)
        self.dim = 2

    def at(self, ms: ModelState) -> TaskEval:
        """x, J and J' v at an evaluated model state."""
        m = self.model
        return TaskEval(
            m.frame_position(ms, self.fid)[:2],
            np.ascontiguousarray(m.frame_jacobian(ms, self.fid)[:2]),
            m.frame_bias_acceleration(ms, self.fid)[:2].copy(),
        )

    def compute(self, ctx: Context) -> TaskEval:
        return self.at(ctx.model)


class LoopClosure(TaskMap):
    """The loop-closure constraint phi(q) = p_a(q) - p_b(q) in world x, y [m] (2,).

    J_phi = J_a - J_b (2, nv) and J_phi' v = a_a - a_b, all from Pinocchio. On the closed chain it
    is the physical constraint of eqs. (14)-(16); on the open chain, a virtual constraint (23)
    when wrapped in a ``TrackingManifold`` with a zero reference.

    Args:
        model: the rigid-body model whose evaluated state the map reads.
        frame_a, frame_b: the two chain tips (default ``tip_1``, ``tip_2``).
    """

    unit = "m"

    def __init__(self, model: RigidBodyModel, frame_a: str = "tip_1",
                 frame_b: str = "tip_2") -> None:
        self.model = model
        self.a = PlanarFramePosition(model, frame_a)
        self.b = PlanarFramePosition(model, frame_b)
        self.dim = 2

    def at(self, ms: ModelState) -> TaskEval:
        ea = self.a.at(ms)
        eb = self.b.at(ms)
        return TaskEval(ea.x - eb.x, ea.J - eb.J, ea.Jdot_v - eb.Jdot_v)

    def compute(self, ctx: Context) -> TaskEval:
        return self.at(ctx.model)


@dataclass
class ConstraintTerms:
    """The physical constraint at one sample (physics notes §E definitions).

    phi (m,) [m]; J (m, nv); Jdot_v = J' v (m,); L = (J M^-1 J^T)^-1 (m, m);
    Jt = J~_phi = M^-1 J^T L (nv, m); N = N_phi = I - J~ J (nv, nv).
    """

    phi: FloatArray
    J: FloatArray
    Jdot_v: FloatArray
    L: FloatArray
    Jt: FloatArray
    N: FloatArray


CONSTRAINT_KEY = "constraint"


#: reciprocal condition below which J_phi M^-1 J_phi^T counts as singular
SINGULAR_RCOND = 1e-12


def _inverse(A: FloatArray) -> FloatArray:
    """Inverse of a small symmetric positive definite matrix (closed form for 2 x 2, which
    numpy's inv makes slow); NaN-filled when A is singular (for 2 x 2: det below SINGULAR_RCOND
    times trace^2, about lambda_min / lambda_max) or not finite."""
    if A.shape == (2, 2):
        a, b, c, d = float(A[0, 0]), float(A[0, 1]), float(A[1, 0]), float(A[1, 1])
        det = a * d - b * c
        if not (abs(det) > SINGULAR_RCOND * (a + d) ** 2) or not math.isfinite(det):
            return np.full((2, 2), math.nan)
        return np.array([[d, -b], [-c, a]]) / det
    if not np.all(np.isfinite(A)) or np.linalg.cond(A) * SINGULAR_RCOND > 1.0:
        return np.full(A.shape, math.nan)
    return np.asarray(np.linalg.inv(A), dtype=float)


class ConstrainedRigidBodyModel(RigidBodyModel):
    """The controller's model of a physically constrained rigid-body plant (eq. (16)).

    ``evaluate`` returns a ``ModelState`` with ``P = N_phi M^-1`` and ``a0 = -J~_phi J_phi' v``
    (so that the model's q'' = P (tau - n) + a0 is eq. (16) solved for q''), ``n = b + g`` (or
    less, see ``feedforward``), and the :class:`ConstraintTerms` in ``cache["constraint"]``. The
    latest evaluated state is kept as :attr:`last_state` (read by the constrained actuation).

    At a configuration where the constraint loses rank (J_phi M^-1 J_phi^T singular) L, P and
    a0 are NaN: the controller then holds its last command and reports ``fault = 2`` (its
    defined behaviour for a singular model); the world refuses to integrate through it.

    Args:
        model: the Pinocchio model of the open chain (copied).
        constraint: ``(frame_a, frame_b)`` of the loop closure (default the two tips).
        feedforward: as :class:`RigidBodyModel` (``"full"``, ``"gravity"``, ``"none"``).
    """

    def __init__(self, model: Any, *, constraint: tuple[str, str] = ("tip_1", "tip_2"),
                 feedforward: str = "full") -> None:
        super().__init__(model, feedforward=feedforward)
        self.constraint = LoopClosure(self, *constraint)
        self.m = self.constraint.dim
        self.last_state: ModelState | None = None
        self._lower = np.tril_indices(self.nv, -1)
        self._eye = np.eye(self.nv)

    def evaluate(self, q: FloatArray, v: FloatArray) -> ModelState:
        pin = self._pin
        m, d = self.pin_model, self.data
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacements(m, d)
        M = np.array(d.M)
        il = self._lower
        M[il] = M.T[il]  # crba fills the upper triangle
        Minv = np.linalg.inv(M)
        if self.feedforward == "full":
            n = d.nle.copy()
        elif self.feedforward == "gravity":
            n = pin.computeGeneralizedGravity(m, d, q).copy()
        else:
            n = self._zero
        ms = ModelState(M, Minv, n, self._zero, q, v, data=d)
        ct = self.constraint.at(ms)
        J = ct.J
        MiJt = Minv @ J.T
        L = _inverse(J @ MiJt)
        Jt = MiJt @ L
        terms = ConstraintTerms(ct.x, J, ct.Jdot_v, L, Jt, self._eye - Jt @ J)
        ms.cache[CONSTRAINT_KEY] = terms
        ms.cache["Minv"] = Minv
        ms.P = Minv - Jt @ MiJt.T  # N_phi M^-1 = M^-1 - J~ L^-1 J~^T (symmetric)
        ms.a0 = -(Jt @ ct.Jdot_v)
        self.last_state = ms
        return ms


def constraint_terms(ms: ModelState) -> ConstraintTerms:
    """The :class:`ConstraintTerms` of a state evaluated by a :class:`ConstrainedRigidBodyModel`."""
    ct = ms.cache.get(CONSTRAINT_KEY)
    if ct is None:
        raise ModelError("this model state carries no physical constraint "
                         "(evaluate it with a ConstrainedRigidBodyModel)")
    return ct


def actuated_basis(J_phi: FloatArray, actuated: tuple[int, ...] = ACTUATED,
                   passive: tuple[int, ...] = PASSIVE) -> FloatArray:
    """S (nv, n_a): consistent velocities v = S v_a of the closed chain (J_phi S = 0).

    S = [I; -J_p^-1 J_a] in the actuated/passive split (physics notes §D.5). Raises
    :class:`ModelError` when J_p is singular (a singular configuration of the passive joints).
    """
    Ja = J_phi[:, list(actuated)]
    Jp = J_phi[:, list(passive)]
    try:
        X = -np.linalg.solve(Jp, Ja)
    except np.linalg.LinAlgError as exc:
        raise ModelError("the passive joints are singular (J_p not invertible)") from exc
    S = np.zeros((J_phi.shape[1], len(actuated)))
    S[list(actuated), :] = np.eye(len(actuated))
    S[list(passive), :] = X
    return S


class FiveBarPlant(RigidBodyPlant):
    """The true five-bar: the open 2R + 2R chain of :func:`build_five_bar_model` whose loop the
    world closes with Lagrange multipliers (see :mod:`slidingmodes.sim.constrained_world`).

    ``bias`` is b + g plus joint friction tau_f = b_v v + F_c tanh(v / v_s) on the actuated
    joints (unknown to the controller's model). Only the base joints are actuated: the command is
    tau_a (2,) [N m], ``n_u = 2``.

    Args:
        geometry: dimensions and inertias (default: physics notes §D.5).
        gravity: gravity vector [m/s^2] (default: horizontal plane, no in-plane component).
        viscous_friction: b_v [N m s/rad] on the actuated joints.
        coulomb_friction: F_c [N m] on the actuated joints.
        coulomb_velocity: smoothing velocity v_s of the Coulomb term [rad/s] (> 0).
        passive_friction: viscous friction of the passive elbows [N m s/rad].
        q_a0: initial base angles [rad] (default home, 110 and 70 deg); the elbows close the loop.
        v_a0: initial base velocities [rad/s]; the elbows get the consistent velocities.
        q0, v0: a full initial state (4,) [rad], [rad/s] instead (e.g. an open configuration for
            the open-chain world); given with ``q_a0``/``v_a0`` it is an error.
        tau_max: actuator bound |tau_a,i| [N m] (used by the scenario's actuation).
    """

    def __init__(
        self,
        geometry: FiveBarGeometry | None = None,
        *,
        gravity: ArrayLike = (0.0, 0.0, -9.81),
        viscous_friction: float = 2e-4,
        coulomb_friction: float = 5e-3,
        coulomb_velocity: float = 1e-2,
        passive_friction: float = 0.0,
        q_a0: ArrayLike | None = None,
        v_a0: ArrayLike | None = None,
        q0: ArrayLike | None = None,
        v0: ArrayLike | None = None,
        tau_max: float = 2.0,
    ) -> None:
        self.geometry = geometry or FiveBarGeometry()
        for name, val in (("viscous_friction", viscous_friction),
                          ("coulomb_friction", coulomb_friction),
                          ("passive_friction", passive_friction)):
            if not (val >= 0) or not math.isfinite(val):
                unit = "N m" if name == "coulomb_friction" else "N m s/rad"
                raise ParameterError(name, val, f"a finite value >= 0 [{unit}]")
        if not (coulomb_velocity > 0) or not math.isfinite(coulomb_velocity):
            raise ParameterError("coulomb_velocity", coulomb_velocity, "a finite v_s > 0 [rad/s]")
        if not (tau_max > 0):
            raise ParameterError("tau_max", tau_max, "an actuator bound > 0 [N m]")
        model = build_five_bar_model(self.geometry, gravity=gravity)
        if q0 is not None and q_a0 is not None:
            raise ParameterError("q0", np.asarray(q0).tolist(), "either q0 or q_a0, not both")
        if v0 is not None and v_a0 is not None:
            raise ParameterError("v0", np.asarray(v0).tolist(), "either v0 or v_a0, not both")
        if q0 is None:
            qa0 = home_actuated() if q_a0 is None else _as_pair(q_a0, "q_a0", "rad")
            q0 = closed_configuration(qa0, self.geometry)
        super().__init__(model, q0=q0, v0=v0, name="five_bar")
        self.actuated = ACTUATED
        self.passive = PASSIVE
        self.n_u = len(ACTUATED)
        self.gravity = _gravity_vector(gravity)
        self.viscous_friction = np.zeros(self.nv)
        self.viscous_friction[list(ACTUATED)] = viscous_friction
        self.viscous_friction[list(PASSIVE)] = passive_friction
        self.coulomb = np.zeros(self.nv)
        self.coulomb[list(ACTUATED)] = coulomb_friction
        self.coulomb_velocity = float(coulomb_velocity)
        self.tau_max = float(tau_max)
        self._truth = ConstrainedRigidBodyModel(self.pin_model)
        if v_a0 is not None:
            va = _as_pair(v_a0, "v_a0", "rad/s")
            ms = self._truth.evaluate(self.q0, np.zeros(self.nv))
            self.v0 = actuated_basis(constraint_terms(ms).J) @ va

    # -- physics ----------------------------------------------------------------------------
    def friction(self, v: FloatArray) -> FloatArray:
        """Joint friction torque tau_f(v) [N m], shape (nv,) (opposes the motion)."""
        return np.asarray(
            self.viscous_friction * v + self.coulomb * np.tanh(v / self.coulomb_velocity), float
        )

    def bias(self, q: FloatArray, v: FloatArray, z: FloatArray, t: float) -> FloatArray:
        nle = self._pin.nonLinearEffects(self.pin_model, self.data, q, v)
        return np.asarray(nle + self.friction(v), dtype=float)

    def acceleration(
        self, q: FloatArray, v: FloatArray, z: FloatArray, tau: FloatArray, t: float
    ) -> FloatArray:
        """q'' of the OPEN chain (no loop closure) for the generalized force ``tau``."""
        return np.asarray(
            self._pin.aba(self.pin_model, self.data, q, v, tau - self.friction(v)), dtype=float
        )

    def actuator_force(self, u: FloatArray, z: FloatArray) -> FloatArray:
        """Generalized force S_a^T tau_a of the base motors (zeros on the passive joints)."""
        tau = np.zeros(self.nv)
        tau[list(self.actuated)] = u
        return tau

    def true_model(self) -> ConstrainedRigidBodyModel:
        """The exact constrained model (used by the world, never by the controller)."""
        return self._truth

    # -- kinematics ---------------------------------------------------------------------------
    def closed_configuration(self, q_a: ArrayLike) -> FloatArray:
        return closed_configuration(q_a, self.geometry)

    def inverse_kinematics(self, P: ArrayLike) -> FloatArray:
        return inverse_kinematics(P, self.geometry)

    def handle_position(self, q_a: ArrayLike) -> FloatArray:
        return handle_position(q_a, self.geometry)

    def handle_jacobian(self, q: ArrayLike) -> FloatArray:
        """J_r = dP/dq_a = J_P S (2, 2) [m/rad] at a closed configuration q (physics notes §D.5)."""
        qq = np.asarray(q, dtype=float)
        ms = self._truth.evaluate(qq, np.zeros(self.nv))
        S = actuated_basis(constraint_terms(ms).J, self.actuated, self.passive)
        return np.asarray(self._truth.frame_jacobian(ms, self._truth.frame_id("handle"))[:2] @ S)

    # -- models ---------------------------------------------------------------------------------
    def nominal_model(self, *, mass_scale: float = 1.0, feedforward: str = "full",
                      constrained: bool = True, **errors: Any) -> RigidBodyModel:
        """The controller's model: a :class:`ConstrainedRigidBodyModel` (default) or, with
        ``constrained=False``, the open chain's :class:`RigidBodyModel`. ``mass_scale`` scales
        every link inertia and the armature (model error)."""
        if errors:
            raise ParameterError("errors", sorted(errors), "mass_scale, feedforward, constrained")
        base = super().nominal_model(mass_scale=mass_scale, feedforward=feedforward)
        m = base.pin_model
        m.armature = np.asarray(self.pin_model.armature, dtype=float) * mass_scale
        if constrained:
            return ConstrainedRigidBodyModel(m, feedforward=feedforward)
        return RigidBodyModel(m, feedforward=feedforward)

    def signal_specs(self) -> dict[str, ChannelSpec]:
        names = ("q_1 (actuated base, chain 1)", "e_1 (passive elbow, chain 1, relative)",
                 "q_2 (actuated base, chain 2)", "e_2 (passive elbow, chain 2, relative)")
        specs = {}
        for i, nm in enumerate(names):
            specs[f"q_{i}"] = ChannelSpec("rad", f"joint angle {nm} (true)")
            specs[f"v_{i}"] = ChannelSpec("rad/s", f"joint velocity of {nm.split(' ')[0]} (true)")
        return specs
