"""The MuJoCo model of the Panda on a table (how it is built: :mod:`.mujoco_backend`'s docstring):
:func:`panda_spec`, the Pinocchio frames as MuJoCo sites and the contact probe."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.types import FloatArray
from ..environment.frame_contact import Table
from ..errors import MissingExtraError, ModelError, ParameterError
from ..plants.rigid_body import RigidBodyPlant, robots_dir

#: the 7 arm joints, in the order of Pinocchio's reduced model (and of q, v)
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_URDF = "panda_description/urdf/panda.urdf"
_ROBOT_RGBA = (0.92, 0.92, 0.94, 1.0)
_DARK_RGBA = (0.25, 0.25, 0.28, 1.0)


def import_mujoco() -> Any:
    """Import MuJoCo, choosing EGL offscreen rendering on Linux unless ``MUJOCO_GL`` is set
    (MuJoCo reads the variable at import time)."""
    if sys.platform.startswith("linux"):
        os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError("the MuJoCo backend", "mujoco", "mujoco") from None
    return mujoco


def _quat_z_to(n: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) rotating the z axis onto the unit vector ``n``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ n)
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, n)
    q = np.array([1.0 + c, axis[0], axis[1], axis[2]])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class FrameSite:
    """A Pinocchio frame as a MuJoCo site: the body of the frame's parent joint and the frame's
    placement in it (``pos`` [m], ``quat`` (w, x, y, z))."""

    body: str
    pos: FloatArray
    quat: FloatArray


def frame_site(plant: RigidBodyPlant, frame: str, field: str = "frame") -> FrameSite:
    """The MuJoCo placement of Pinocchio frame ``frame`` of the Panda ``plant``."""
    import pinocchio as pin

    model = plant.pin_model
    f = model.frames[plant.frame_id(frame)]
    joint = model.names[f.parentJoint]
    if joint not in PANDA_JOINTS:
        raise ParameterError(field, frame, "a frame on the Panda's arm (after joint 1)")
    P = f.placement
    quat = pin.Quaternion(P.rotation)
    return FrameSite(f"panda_link{PANDA_JOINTS.index(joint) + 1}", P.translation.copy(),
                     np.array([quat.w, quat.x, quat.y, quat.z]))


@dataclass(frozen=True)
class Probe:
    """The contact probe: a sphere on the MuJoCo body ``body`` (the body of the contact frame's
    parent joint). ``site_pos``/``site_quat``: the contact frame in that body [m], (w, x, y, z);
    ``center``: the sphere's center in that body [m]; ``radius`` [m]."""

    body: str
    site_pos: FloatArray
    site_quat: FloatArray
    center: FloatArray
    radius: float


def panda_spec(
    *,
    table: Table | None = None,
    probe: Probe | None = None,
    viscous_friction: ArrayLike = 0.0,
    floor: bool = True,
    offscreen: tuple[int, int] = (640, 480),
    sites: dict[str, FrameSite] | None = None,
) -> Any:
    """An :class:`mujoco.MjSpec` of the 7-DOF Panda (module docstring), optionally with a table
    (plane geom ``table``, a visual slab below it), a probe sphere ``probe`` with a site
    ``contact``, extra ``sites`` by name and a visual floor at z = 0. ``offscreen``: (width,
    height) of the offscreen framebuffer [px]."""
    mujoco = import_mujoco()
    rdir = robots_dir()
    urdf = rdir / PANDA_URDF
    if not urdf.is_file():
        raise ModelError(f"Panda URDF not found: {urdf} (pip install example-robot-data)")
    text = urdf.read_text().replace("package://example-robot-data/robots", str(rdir))
    try:
        spec = mujoco.MjSpec.from_string(text)
    except Exception as exc:  # MuJoCo raises a plain ValueError naming the bad mesh
        raise ModelError(f"MuJoCo cannot load {urdf}: {exc}") from exc
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = False  # keep our visual-only (contype 0) geoms
    for eq in list(spec.equalities):
        spec.delete(eq)
    fr = np.broadcast_to(np.asarray(viscous_friction, dtype=float), (7,))
    for j in list(spec.joints):
        if j.name not in PANDA_JOINTS:
            spec.delete(j)
            continue
        j.damping = np.array([fr[PANDA_JOINTS.index(j.name)], 0.0, 0.0])
        j.armature = 0.0
        j.frictionloss = 0.0
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
        dark = g.meshname in ("link7", "hand") or g.type == mujoco.mjtGeom.mjGEOM_BOX
        g.rgba = _DARK_RGBA if dark else _ROBOT_RGBA
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth = int(offscreen[0])
    spec.visual.global_.offheight = int(offscreen[1])
    wb = spec.worldbody
    wb.add_light(pos=[0.5, -0.5, 2.5], dir=[-0.2, 0.2, -1.0], diffuse=[0.8, 0.8, 0.8])
    if floor:
        spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.72, 0.74, 0.76],
                         rgb2=[0.6, 0.62, 0.65], width=256, height=256)
        mat = spec.add_material(name="grid", texrepeat=[6.0, 6.0])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.5, 1.5, 0.05],
                    material="grid", contype=0, conaffinity=0)
    if table is not None:
        quat = _quat_z_to(table.normal)
        # the plane is infinite for contacts; its drawn patch is shifted away from the base
        away = table.point - (table.normal @ table.point) * table.normal
        na = float(np.linalg.norm(away))
        center = table.point + (0.12 * away / na if na > 1e-9 else 0.0)
        wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=center.tolist(),
                    quat=quat.tolist(), size=[0.18, 0.18, 0.02], rgba=[0.62, 0.45, 0.3, 1.0],
                    contype=0, conaffinity=0)
        slab = center - 0.021 * table.normal
        wb.add_geom(name="table_slab", type=mujoco.mjtGeom.mjGEOM_BOX, pos=slab.tolist(),
                    quat=quat.tolist(), size=[0.18, 0.18, 0.02], rgba=[0.5, 0.36, 0.24, 1.0],
                    contype=0, conaffinity=0)
    for name, fs in (sites or {}).items():
        body = spec.body(fs.body)
        if body is None:
            raise ModelError(f"MuJoCo Panda has no body '{fs.body}' for site '{name}'")
        body.add_site(name=name, pos=fs.pos.tolist(), quat=fs.quat.tolist(),
                      size=[0.004, 0.004, 0.004])
    if probe is not None:
        body = spec.body(probe.body)
        if body is None:
            raise ModelError(f"MuJoCo Panda has no body '{probe.body}' for the contact probe")
        body.add_site(name="contact", pos=probe.site_pos.tolist(), quat=probe.site_quat.tolist(),
                      size=[0.004, 0.004, 0.004])
        body.add_geom(name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[probe.radius, 0.0, 0.0], pos=probe.center.tolist(),
                      rgba=[0.85, 0.15, 0.1, 1.0], contype=0, conaffinity=0, mass=0.0)
    return spec


def probe_for_frame(plant: RigidBodyPlant, frame: str, table: Table | None, radius: float) -> Probe:
    """The probe sphere for Pinocchio frame ``frame``: in the body of the frame's parent joint,
    tangent (at the plant's initial configuration) to the frame origin on the table side."""
    fs = frame_site(plant, frame, "contact_frame")
    fid = plant.frame_id(frame)
    R_w = plant.frame_rotation(plant.q0, fid)
    n = table.normal if table is not None else np.array([0.0, 0.0, 1.0])
    o_frame = R_w.T @ (radius * n)
    P = plant.pin_model.frames[fid].placement
    center = P.translation + P.rotation @ o_frame
    return Probe(fs.body, fs.pos, fs.quat, np.asarray(center, dtype=float), float(radius))
