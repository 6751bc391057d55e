"""Animations of multibody runs: the robot replayed from a trajectory, rendered offscreen by MuJoCo.

:func:`write_animation` replays the joint positions ``q_0 ... q_{n-1}`` of a
:class:`~slidingmodes.core.trajectory.Trajectory` on the MuJoCo model of the robot (the Panda of
:func:`~slidingmodes.sim.mujoco_model.panda_spec`, drawn with its collision meshes since MuJoCo
cannot read the URDF's Collada visuals), with the table if one is given, and writes a short MP4
(H.264 through imageio-ffmpeg) or, when no MP4 encoder is available, a GIF. When the trajectory has
the contact-frame position ``p_ee_*`` and the contact force ``F_e_*`` (the force on the table), an
arrow ending at the contact height, 7 cm beside the contact point on the camera's side, shows the
force (``arrow_scale`` m per N) and a trace shows the path of the contact frame.

Rendering uses MuJoCo's offscreen context; on Linux ``MUJOCO_GL=egl`` is chosen before MuJoCo is
imported (unless the variable is already set). If no context can be made, the function warns
(:class:`AnimationWarning`) and returns None: a run never fails for want of a picture.

Playback: real time for runs up to ``max_seconds``; longer runs are sped up so the clip lasts
``max_seconds`` (the speed-up is returned by :func:`frame_times`).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.trajectory import Trajectory
from ..core.types import FloatArray
from ..environment.frame_contact import Table
from ..errors import ParameterError, SlidingModesWarning, UnknownNameError

ROBOTS = ("panda",)
#: default camera: point looked at [m], distance [m], azimuth and elevation [deg]
DEFAULT_CAMERA: dict[str, Any] = {
    "lookat": (0.3, 0.0, 0.35), "distance": 1.45, "azimuth": 125.0, "elevation": -20.0,
}


class AnimationWarning(SlidingModesWarning):
    """An animation could not be rendered or encoded (the run itself is unaffected)."""


def frame_times(t: FloatArray, fps: float, max_seconds: float) -> tuple[FloatArray, float]:
    """Instants [s] of the trajectory shown by each frame, and the playback speed-up (>= 1)."""
    t0, t1 = float(t[0]), float(t[-1])
    span = max(t1 - t0, 0.0)
    speed = max(1.0, span / max_seconds)
    n = max(2, math.floor(span / speed * fps) + 1)
    return np.linspace(t0, t1, n), speed


def _interp(traj: Trajectory, prefix: str, times: FloatArray) -> FloatArray | None:
    try:
        X = traj.stack(prefix)
    except UnknownNameError:
        return None
    return np.column_stack([np.interp(times, traj.t, X[:, i]) for i in range(X.shape[1])])


class SceneRenderer:
    """Offscreen renderer of the Panda (and table) at given joint positions.

    Args:
        table: the table to draw, or None.
        size: (width, height) of the frames [px].
        camera: overrides of :data:`DEFAULT_CAMERA` (``lookat``, ``distance``, ``azimuth``,
            ``elevation``).
    """

    def __init__(
        self,
        *,
        table: Table | None = None,
        size: tuple[int, int] = (512, 384),
        camera: dict[str, Any] | None = None,
    ) -> None:
        from ..sim.mujoco_model import import_mujoco, panda_spec

        w, h = int(size[0]), int(size[1])
        if w < 16 or h < 16 or w > 4096 or h > 4096:
            raise ParameterError("size", size, "(width, height) in [16, 4096] pixels")
        cam: dict[str, Any] = dict(DEFAULT_CAMERA)
        for key, val in (camera or {}).items():
            if key not in DEFAULT_CAMERA:
                raise UnknownNameError("camera setting", key, DEFAULT_CAMERA)
            cam[key] = val
        mujoco = import_mujoco()
        self._mj = mujoco
        spec = panda_spec(table=table, offscreen=(w, h))
        spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                         rgb1=[0.85, 0.9, 0.95], rgb2=[0.35, 0.45, 0.55], width=256, height=256)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, h, w)  # raises if no GL context
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = np.asarray(cam["lookat"], dtype=float)
        self.camera.distance = float(cam["distance"])
        self.camera.azimuth = float(cam["azimuth"])
        self.camera.elevation = float(cam["elevation"])
        self.size = (w, h)
        az = math.radians(self.camera.azimuth)
        self._aside = -0.07 * np.array([math.cos(az), math.sin(az), 0.0])  # toward the camera

    def close(self) -> None:
        self.renderer.close()

    def _add_geom(self, kind: Any, size: FloatArray, rgba: FloatArray) -> Any:
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        self._mj.mjv_initGeom(g, kind, size, np.zeros(3), np.eye(3).ravel(), rgba)
        scn.ngeom += 1
        return g

    def render(
        self,
        q: FloatArray,
        *,
        force: tuple[FloatArray, FloatArray] | None = None,
        trace: FloatArray | None = None,
        arrow_scale: float = 0.01,
    ) -> NDArray[np.uint8]:
        """One RGB frame (height, width, 3) at joint positions q (7,). ``force``: (point [m],
        force on the table [N]) drawn as an arrow ending at the point; ``trace``: (k, 3) path."""
        mj = self._mj
        self.data.qpos[:] = q
        mj.mj_forward(self.model, self.data)  # kinematics and the lights' placement
        r = self.renderer
        r.update_scene(self.data, camera=self.camera)
        r.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = False  # shadows cost 8x on software GL
        if trace is not None and len(trace) > 1:
            for a, b in itertools.pairwise(trace):
                g = self._add_geom(mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3),
                                   np.array([0.1, 0.3, 0.9, 1.0], dtype=np.float32))
                if g is None:
                    break
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, 0.003, a, b)
        if force is not None:
            p, f = force
            if float(np.linalg.norm(f)) * arrow_scale > 1e-3:
                g = self._add_geom(mj.mjtGeom.mjGEOM_ARROW, np.zeros(3),
                                   np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32))
                if g is not None:  # beside the hand, on the camera's side, so it is not hidden
                    end = p + self._aside
                    mj.mjv_connector(g, mj.mjtGeom.mjGEOM_ARROW, 0.008, end - arrow_scale * f, end)
        return np.asarray(r.render(), dtype=np.uint8)


def _prepared(traj: Trajectory, fps: float, max_seconds: float):
    if not (fps > 0) or not math.isfinite(fps):
        raise ParameterError("fps", fps, "frames per second > 0")
    if not (max_seconds > 0) or not math.isfinite(max_seconds):
        raise ParameterError("max_seconds", max_seconds, "a clip length > 0 [s]")
    times, _ = frame_times(traj.t, fps, max_seconds)
    Q = _interp(traj, "q", times)
    if Q is None:
        raise UnknownNameError("channel prefix", "q", traj)
    if Q.shape[1] != 7:
        raise ParameterError("trajectory", f"{Q.shape[1]} joint channels", "q_0 ... q_6 (Panda)")
    return Q, _interp(traj, "p_ee", times), _interp(traj, "F_e", times)


def _frames(
    sc: SceneRenderer, Q: FloatArray, P: FloatArray | None, F: FloatArray | None,
    arrow_scale: float,
) -> Iterator[NDArray[np.uint8]]:
    for i in range(len(Q)):
        force = (P[i], F[i]) if P is not None and F is not None else None
        trace = P[max(0, i - 200) : i + 1 : 2] if P is not None else None
        yield sc.render(Q[i], force=force, trace=trace, arrow_scale=arrow_scale)


def render_frames(
    traj: Trajectory,
    *,
    table: Table | None = None,
    fps: float = 25.0,
    size: tuple[int, int] = (512, 384),
    max_seconds: float = 10.0,
    camera: dict[str, Any] | None = None,
    arrow_scale: float = 0.01,
) -> list[NDArray[np.uint8]]:
    """All frames of the animation of ``traj`` (see module docstring); for short clips and tests
    (:func:`write_animation` streams them to the encoder instead)."""
    Q, P, F = _prepared(traj, fps, max_seconds)
    sc = SceneRenderer(table=table, size=size, camera=camera)
    try:
        return list(_frames(sc, Q, P, F, arrow_scale))
    finally:
        sc.close()


def _mp4_writer(path: Path, fps: float) -> Any:
    """An imageio-ffmpeg H.264 writer, or None when no encoder is available."""
    try:
        import imageio.v2 as iio2

        return iio2.get_writer(path, fps=fps, codec="libx264", quality=6, pixelformat="yuv420p",
                               macro_block_size=16, ffmpeg_log_level="error")
    except Exception as exc:  # imageio-ffmpeg missing, no ffmpeg binary ...
        warnings.warn(f"no MP4 encoder ({exc}); writing a GIF instead", AnimationWarning,
                      stacklevel=3)
        return None


def write_animation(
    trajectory: Trajectory,
    outdir: str | Path,
    *,
    robot: str = "panda",
    table: Table | None = None,
    fps: float = 25.0,
    size: tuple[int, int] = (512, 384),
    max_seconds: float = 10.0,
    camera: dict[str, Any] | None = None,
    arrow_scale: float = 0.01,
    name: str = "animation",
) -> Path | None:
    """Write ``outdir/<name>.mp4`` (or ``.gif``) replaying ``trajectory`` (module docstring).

    Args:
        trajectory: a run with joint channels ``q_0 ... q_6`` (and optionally ``p_ee_*``,
            ``F_e_*``).
        outdir: folder to write into (created if missing).
        robot: the robot to draw (``"panda"``).
        table: the table to draw, or None.
        fps: frame rate [1/s]. size: (width, height) [px]. max_seconds: longest clip [s].
        camera: overrides of :data:`DEFAULT_CAMERA`. arrow_scale: force arrow length [m/N].

    Returns the written file, or None (with an :class:`AnimationWarning`) when offscreen rendering
    is unavailable. Bad arguments raise before anything is rendered. The GIF fallback (no MP4
    encoder) has half the size and half the frame rate.
    """
    if robot not in ROBOTS:
        raise UnknownNameError("robot", robot, ROBOTS)
    Q, P, F = _prepared(trajectory, fps, max_seconds)
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    try:
        sc = SceneRenderer(table=table, size=size, camera=camera)
    except (ParameterError, UnknownNameError):
        raise
    except Exception as exc:  # no OpenGL context (EGL/OSMesa missing, no display ...)
        warnings.warn(f"offscreen rendering unavailable, no animation written: {exc}",
                      AnimationWarning, stacklevel=2)
        return None
    mp4 = out / f"{name}.mp4"
    writer = _mp4_writer(mp4, fps)
    small: list[NDArray[np.uint8]] = []
    try:
        for i, frame in enumerate(_frames(sc, Q, P, F, arrow_scale)):
            if writer is not None:
                writer.append_data(frame)
            else:
                if i % 2 == 0:
                    small.append(frame[::2, ::2].copy())
    finally:
        sc.close()
        if writer is not None:
            writer.close()
    if writer is not None:
        return mp4
    import imageio.v3 as iio3

    gif = out / f"{name}.gif"
    iio3.imwrite(gif, np.stack(small), duration=2000.0 / fps, loop=0)
    return gif
