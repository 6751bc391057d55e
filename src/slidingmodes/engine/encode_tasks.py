"""Encoders of the task maps: one task row each (kind, frame rows, parameters; the kernel is
:func:`~.kinematics.eval_task`). Frame tasks must be built on the controller's model (their
frames are read from the same Pinocchio Data)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..manifolds.frame import FrameOrientation, FramePose, FramePosition
from ..manifolds.tracking import JointTask
from ..manifolds.virtual_constraint import AxisAlignment, FrameDistance, PointOnPlane
from ..plants.compound import HandleTask
from ..plants.five_bar import PlanarFramePosition
from . import layout as K
from .registry import TASKS, Encoding

TaskRow = tuple[list[int], tuple[str, ...]]


def _row(task: Any, kind: int, enc: Encoding, fid: int | None = None) -> list[int]:
    row = [0] * K.TK_W
    row[K.TK_TYPE] = kind
    row[K.TK_DIM] = task.dim
    row[K.TK_FA] = -1 if fid is None else enc.frame_row(fid)
    row[K.TK_FB] = -1
    return row


def _joint_check(task: JointTask, path: str, controller: Any) -> str | None:
    if task.jacobian.shape != (task.dim, controller.nv):
        return (f"{path}: a JointTask built for nv = {task.jacobian.shape[1]} "
                f"(model nv = {controller.nv})")
    return None


@TASKS.encodes(JointTask, check=_joint_check)
def _joint(task: JointTask, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_JOINT, enc)
    row[K.TK_PI] = enc.ints(task.indices)
    return row, ()


def _same_model(task: Any, path: str, controller: Any) -> str | None:
    parts = (task.position, task.orientation) if type(task) is FramePose else (task,)
    if any(p.model is not controller.model for p in parts):
        return f"{path}: a task map built on another model than the controller's"
    return None


@TASKS.encodes(FramePosition, check=_same_model)
def _position(task: FramePosition, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_POSITION, enc, task.fid)
    row[K.TK_PF] = enc.floats(np.eye(3) if task.directions is None else task.directions)
    return row, (task.frame,)


@TASKS.encodes(FrameOrientation, check=_same_model)
def _orientation(task: FrameOrientation, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_ORIENTATION, enc, task.fid)
    row[K.TK_PF] = enc.floats(task.base_rotation)
    return row, (task.frame,)


@TASKS.encodes(FramePose, check=_same_model)
def _pose(task: FramePose, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_POSE, enc, task.position.fid)
    row[K.TK_PF] = enc.floats(task.orientation.base_rotation)
    return row, (task.frame,)


@TASKS.encodes(PointOnPlane, check=_same_model)
def _plane(task: PointOnPlane, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_PLANE, enc, task.fid)
    row[K.TK_PF] = enc.floats(np.concatenate([task.normal, task.point]))
    return row, (task.frame,)


@TASKS.encodes(FrameDistance, check=_same_model)
def _distance(task: FrameDistance, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_DISTANCE, enc, task.fids[0])
    row[K.TK_FB] = enc.frame_row(task.fids[1])
    row[K.TK_PF] = enc.floats([task.distance])
    return row, tuple(task.frames)


@TASKS.encodes(AxisAlignment, check=_same_model)
def _axis(task: AxisAlignment, enc: Encoding) -> TaskRow:
    row = _row(task, K.T_AXIS, enc, task.fid)
    row[K.TK_PF] = enc.floats(np.concatenate([task.axis, task.B.ravel()]))
    return row, (task.frame,)


@TASKS.encodes(PlanarFramePosition, check=_same_model)
def _planar(task: PlanarFramePosition, enc: Encoding) -> TaskRow:
    """The x, y rows of a frame position: a FramePosition along the world's x and y axes (the
    same values: each row is 1 x p_i + 0 x the others)."""
    row = _row(task, K.T_POSITION, enc, task.fid)
    row[K.TK_PF] = enc.floats(np.eye(3)[:2])
    return row, (task.frame,)


def _handle_check(task: HandleTask, path: str, controller: Any) -> str | None:
    model = controller.model
    if getattr(model, "master", None) is not task.inner.model or task.nv != controller.nv:
        return f"{path}: a HandleTask built on another model than the controller's"
    return None


@TASKS.encodes(HandleTask, check=_handle_check)
def _handle(task: HandleTask, enc: Encoding) -> TaskRow:
    """The five-bar's planar frame position inside the compound plant: its frame row's
    Jacobian is padded with zeros on the other velocities (:mod:`.constrained_model`)."""
    return _planar(task.inner, enc)
