"""Rigid-body plants and models through Pinocchio (URDF files and ``example-robot-data`` robots).

Everything dynamic or kinematic comes from Pinocchio: M(q) (``crba``), b + g
(``nonLinearEffects``), frame placements, frame Jacobians and their J' v terms.

* :func:`load_robot` -- a robot shipped by ``example-robot-data`` by name (``panda`` with its
  fingers locked: the 7-DOF arm; ``ur5``; ``double_pendulum``), or :func:`load_urdf` for a file.
* :class:`RigidBodyPlant` -- the true dynamics (a :class:`Plant`), with optional viscous joint
  friction, integrated with Pinocchio's ABA.
* :class:`RigidBodyModel` -- the controller's model (a :class:`ControlModel`); its
  :class:`ModelState` carries the Pinocchio ``Data`` evaluated at the sample, so task maps can read
  frame placements, Jacobians and J' v without recomputing kinematics.

Pinocchio pitfall handled here: ``crba``/``nonLinearEffects`` do not update frame placements; the
model calls ``computeAllTerms`` and ``updateFramePlacements`` at every sample (then
``getFrameClassicalAcceleration`` in LOCAL_WORLD_ALIGNED is J' v, since ``computeAllTerms`` runs the
kinematics with q'' = 0), and ``computeMinverse`` for M^-1. The plant's :meth:`RigidBodyPlant.frame_state`
gives the true frame position, velocity and Jacobian the simulated worlds need for contacts and pushes.
"""

from __future__ import annotations

import os
import sysconfig
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.model import ControlModel, ModelState
from ..core.types import ChannelSpec, FloatArray
from ..errors import ModelError, ParameterError, UnknownNameError
from .base import Plant


def load_pinocchio() -> ModuleType:
    """The ``pinocchio`` module (:class:`ModelError` with the install command if it is missing)."""
    try:
        import pinocchio as pin
    except ImportError as exc:  # pragma: no cover - pin is a dependency
        raise ModelError("Pinocchio is needed for rigid-body plants: pip install pin") from exc
    return pin


def share_dir() -> Path:
    """``<site-packages>/cmeel.prefix/share`` (where example-robot-data installs its robots)."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"


def robots_dir() -> Path:
    """The folder of example-robot-data's robot descriptions."""
    d = share_dir() / "example-robot-data" / "robots"
    if not d.is_dir():
        raise ModelError(
            f"example-robot-data not found under {share_dir()}: pip install example-robot-data"
        )
    return d


@dataclass(frozen=True)
class RobotSpec:
    """A robot of example-robot-data: its URDF, joints to lock and a home configuration."""

    urdf: str
    lock: tuple[str, ...] = ()
    home: tuple[float, ...] | None = None


ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        "panda_description/urdf/panda.urdf",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        home=(0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
    ),
    "ur5": RobotSpec(
        "ur_description/urdf/ur5_robot.urdf",
        home=(0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
    ),
    "double_pendulum": RobotSpec("double_pendulum_description/urdf/double_pendulum.urdf"),
}


def load_urdf(
    path: str | os.PathLike[str],
    *,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
    lock_joints: Sequence[str] = (),
    lock_positions: ArrayLike | None = None,
) -> Any:
    """A Pinocchio model from a URDF file, with ``lock_joints`` removed (fixed at
    ``lock_positions`` or the neutral configuration).

    ``package_dirs`` is accepted for symmetry with Pinocchio's ``buildModelsFromUrdf``; it is not
    used, since the dynamics need no meshes. Errors: :class:`ModelError` for a missing or
    unparsable file, :class:`UnknownNameError` (listing the joints) for an unknown joint to lock.
    """
    pin = load_pinocchio()
    del package_dirs  # meshes are not needed for dynamics
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"URDF file not found: {p}")
    try:
        model = pin.buildModelFromUrdf(str(p))
    except Exception as exc:  # Pinocchio raises a plain RuntimeError/ValueError
        raise ModelError(f"cannot parse URDF {p}: {exc}") from exc
    if lock_joints:
        names = list(model.names)
        ids = []
        for j in lock_joints:
            if j not in names:
                raise UnknownNameError("joint", j, names[1:])
            ids.append(model.getJointId(j))
        q_lock = pin.neutral(model) if lock_positions is None else np.asarray(lock_positions)
        model = pin.buildReducedModel(model, ids, q_lock)
    return model


def load_robot(name: str) -> Any:
    """The Pinocchio model of an example-robot-data robot by name (see :data:`ROBOTS`)."""
    if name not in ROBOTS:
        raise UnknownNameError("robot", name, ROBOTS)
    spec = ROBOTS[name]
    return load_urdf(robots_dir() / spec.urdf, lock_joints=spec.lock)


def home_configuration(name: str, model: Any) -> FloatArray:
    spec = ROBOTS.get(name)
    if spec is not None and spec.home is not None:
        return np.array(spec.home, dtype=float)
    return np.asarray(load_pinocchio().neutral(model), dtype=float)


def frame_names(model: Any) -> list[str]:
    return [f.name for f in model.frames]


def frame_id(model: Any, name: str) -> int:
    """Index of frame ``name``; :class:`UnknownNameError` listing the frames if none."""
    if not model.existFrame(name):
        raise UnknownNameError("frame", name, frame_names(model))
    return int(model.getFrameId(name))


class RigidBodyModel(ControlModel):
    """The controller's rigid-body model (module docstring).

    Args:
        model: a Pinocchio ``Model`` (copied; it is never modified).
        feedforward: ``"full"`` uses b + g from the model as known forces, ``"gravity"`` only g,
            ``"none"`` nothing (all of it left to the estimator).
    """

    def __init__(self, model: Any, *, feedforward: str = "full") -> None:
        pin = load_pinocchio()
        if feedforward not in ("full", "gravity", "none"):
            raise ParameterError("feedforward", feedforward, "'full', 'gravity' or 'none'")
        self.pin_model = model.copy()
        self.data = self.pin_model.createData()
        self.nq = self.pin_model.nq
        self.nv = self.pin_model.nv
        self.feedforward = feedforward
        self._pin = pin
        self._zero = np.zeros(self.nv)

    def frame_id(self, name: str) -> int:
        return frame_id(self.pin_model, name)

    def evaluate(self, q: FloatArray, v: FloatArray) -> ModelState:
        pin = self._pin
        m, d = self.pin_model, self.data
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacements(m, d)
        M = np.triu(d.M) + np.triu(d.M, 1).T
        pin.computeMinverse(m, d, q)
        Minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
        if self.feedforward == "full":
            n = d.nle.copy()
        elif self.feedforward == "gravity":
            n = pin.computeGeneralizedGravity(m, d, q).copy()
        else:
            n = self._zero
        return ModelState(M, Minv, n, self._zero, q, v, data=d)

    def difference(self, q1: FloatArray, q0: FloatArray) -> FloatArray:
        return np.asarray(self._pin.difference(self.pin_model, q0, q1), dtype=float)

    # -- kinematics at the evaluated sample (valid until the next evaluate) ---------------
    def frame_position(self, ms: ModelState, fid: int) -> FloatArray:
        return np.array(ms.data.oMf[fid].translation)

    def frame_rotation(self, ms: ModelState, fid: int) -> FloatArray:
        return np.array(ms.data.oMf[fid].rotation)

    def frame_jacobian(self, ms: ModelState, fid: int) -> FloatArray:
        """6 x nv Jacobian [linear; angular] in LOCAL_WORLD_ALIGNED (world axes at the frame)."""
        key = ("J", fid)
        J = ms.cache.get(key)
        if J is None:
            pin = self._pin
            J = pin.getFrameJacobian(
                self.pin_model, ms.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            ms.cache[key] = J
        return J

    def frame_bias_acceleration(self, ms: ModelState, fid: int) -> FloatArray:
        """J' v of the frame (classical acceleration at q'' = 0), [linear; angular], (6,)."""
        key = ("Jdv", fid)
        a = ms.cache.get(key)
        if a is None:
            pin = self._pin
            acc = pin.getFrameClassicalAcceleration(
                self.pin_model, ms.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            a = np.concatenate([acc.linear, acc.angular])
            ms.cache[key] = a
        return a


class RigidBodyPlant(Plant):
    """True rigid-body dynamics from Pinocchio (module docstring).

    Args:
        model: a Pinocchio ``Model`` (copied).
        q0, v0: initial configuration and velocity (default: neutral, zero).
        viscous_friction: joint viscous friction [N m s/rad], scalar or (nv,), unknown to the
            controller's model.
        name: robot name, for messages.
        urdf_path: the URDF the model came from (other backends, e.g. MuJoCo, load it again).
        locked_joints: joints removed from the URDF's model (fixed at their neutral position).
    """

    def __init__(
        self,
        model: Any,
        *,
        q0: ArrayLike | None = None,
        v0: ArrayLike | None = None,
        viscous_friction: ArrayLike = 0.0,
        name: str = "robot",
        urdf_path: str | os.PathLike[str] | None = None,
        locked_joints: Sequence[str] = (),
    ) -> None:
        pin = load_pinocchio()
        self._pin = pin
        self.pin_model = model.copy()
        self.data = self.pin_model.createData()
        self._kin = self.pin_model.createData()  # kinematics for frame_state (worlds)
        self.name = name
        self.urdf_path = None if urdf_path is None else Path(urdf_path)
        self.locked_joints = tuple(locked_joints)
        self.nq = self.pin_model.nq
        self.nv = self.pin_model.nv
        self.n_u = self.nv
        self.command_unit = "N m"
        q0a = pin.neutral(self.pin_model) if q0 is None else np.asarray(q0, dtype=float)
        v0a = np.zeros(self.nv) if v0 is None else np.asarray(v0, dtype=float)
        if q0a.shape != (self.nq,):
            raise ParameterError("q0", q0a.tolist(), f"a configuration of size nq = {self.nq}")
        if v0a.shape != (self.nv,):
            raise ParameterError("v0", v0a.tolist(), f"a velocity of size nv = {self.nv}")
        self.q0 = q0a
        self.v0 = v0a
        fr = np.broadcast_to(np.asarray(viscous_friction, dtype=float), (self.nv,)).copy()
        if np.any(fr < 0):
            raise ParameterError("viscous_friction", fr.tolist(), "friction >= 0 [N m s/rad]")
        self.viscous_friction = fr

    @classmethod
    def from_robot(cls, name: str, **kw: Any) -> RigidBodyPlant:
        """An example-robot-data robot by name, starting at its home configuration."""
        model = load_robot(name)
        kw.setdefault("q0", home_configuration(name, model))
        spec = ROBOTS[name]
        return cls(
            model, name=name, urdf_path=robots_dir() / spec.urdf, locked_joints=spec.lock, **kw
        )

    @classmethod
    def from_urdf(cls, path: str | os.PathLike[str], **kw: Any) -> RigidBodyPlant:
        lock = tuple(kw.pop("lock_joints", ()))
        return cls(
            load_urdf(path, lock_joints=lock),
            name=Path(path).stem,
            urdf_path=path,
            locked_joints=lock,
            **kw,
        )

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``; :class:`UnknownNameError` listing the frames if none."""
        return frame_id(self.pin_model, name)

    @property
    def joint_names(self) -> list[str]:
        """Names of the (unlocked) joints, in the order of q."""
        return list(self.pin_model.names)[1:]

    @property
    def effort_limit(self) -> FloatArray:
        """Joint effort limits from the URDF [N m or N], shape (nv,)."""
        return np.array(self.pin_model.effortLimit, dtype=float)

    def frame_state(
        self, q: FloatArray, v: FloatArray, fid: int
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """True position [m] (3,), linear velocity [m/s] (3,) and linear Jacobian (3, nv) of the
        origin of frame ``fid``, all in world axes (LOCAL_WORLD_ALIGNED)."""
        pin = self._pin
        m, d = self.pin_model, self._kin
        J = pin.computeFrameJacobian(m, d, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        pin.updateFramePlacement(m, d, fid)
        p = np.array(d.oMf[fid].translation)
        return p, J @ v, J

    def frame_position(self, q: FloatArray, fid: int) -> FloatArray:
        """True position of frame ``fid`` [m], world axes, shape (3,)."""
        pin = self._pin
        pin.framesForwardKinematics(self.pin_model, self._kin, q)
        return np.array(self._kin.oMf[fid].translation)

    def frame_rotation(self, q: FloatArray, fid: int) -> FloatArray:
        """True orientation of frame ``fid`` (rotation matrix world <- frame), shape (3, 3)."""
        pin = self._pin
        pin.framesForwardKinematics(self.pin_model, self._kin, q)
        return np.array(self._kin.oMf[fid].rotation)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        M = self._pin.crba(self.pin_model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q: FloatArray, v: FloatArray, z: FloatArray, t: float) -> FloatArray:
        nle = self._pin.nonLinearEffects(self.pin_model, self.data, q, v)
        return np.asarray(nle + self.viscous_friction * v, dtype=float)

    def acceleration(
        self, q: FloatArray, v: FloatArray, z: FloatArray, tau: FloatArray, t: float
    ) -> FloatArray:
        return np.asarray(
            self._pin.aba(self.pin_model, self.data, q, v, tau - self.viscous_friction * v),
            dtype=float,
        )

    def initial_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.q0.copy(), self.v0.copy(), np.zeros(0)

    def nominal_model(self, *, mass_scale: float = 1.0, feedforward: str = "full",
                      **errors: Any) -> RigidBodyModel:
        """The controller's model; ``mass_scale`` scales every link's inertia (model error)."""
        if errors:
            raise ParameterError("errors", sorted(errors), "mass_scale, feedforward")
        if not (mass_scale > 0):
            raise ParameterError("mass_scale", mass_scale, "mass_scale > 0")
        m = self.pin_model.copy()
        if mass_scale != 1.0:
            pin = self._pin
            for i in range(1, m.njoints):
                Y = m.inertias[i]
                m.inertias[i] = pin.Inertia(Y.mass * mass_scale, Y.lever, Y.inertia * mass_scale)
        return RigidBodyModel(m, feedforward=feedforward)

    def signal_specs(self) -> dict[str, ChannelSpec]:
        specs = {}
        for i in range(self.nq):
            specs[f"q_{i}"] = ChannelSpec("rad", f"joint position {i} (true)")
        for i in range(self.nv):
            specs[f"v_{i}"] = ChannelSpec("rad/s", f"joint velocity {i} (true)")
        return specs
