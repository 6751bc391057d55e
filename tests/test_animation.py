"""Offscreen animation of multibody runs: frames show the robot, the file plays back."""

from __future__ import annotations

import imageio.v2 as iio2
import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.analysis import animation
from slidingmodes.analysis.animation import (
    AnimationWarning,
    frame_times,
    render_frames,
    write_animation,
)
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.environment.frame_contact import Table
from slidingmodes.errors import ParameterError, UnknownNameError

HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
TABLE = Table(point=[0.45, 0.0, 0.3], stiffness=1e4)
SIZE = (256, 192)


def _trajectory(duration: float, *, swing: float = 1.2, contact: bool = True) -> Trajectory:
    """Joint 1 swings by ``swing`` rad over the run; optional contact channels."""
    t = np.linspace(0.0, duration, 201)
    ch = {"t": t}
    for i in range(7):
        ch[f"q_{i}"] = HOME[i] + (swing * t / duration if i == 0 else 0.0 * t)
    if contact:
        ch.update({"p_ee_0": 0.45 + 0 * t, "p_ee_1": 0.05 * np.sin(t), "p_ee_2": 0.3 + 0 * t,
                   "F_e_0": 0 * t, "F_e_1": 0 * t, "F_e_2": -10.0 + 0 * t})
    return Trajectory(ch)


def test_frame_times_real_time_and_speed_up():
    t, speed = frame_times(np.array([0.0, 2.0]), 20.0, 10.0)
    assert speed == 1.0 and len(t) == 41
    assert_allclose(np.diff(t), 0.05, rtol=1e-12, atol=0)
    t, speed = frame_times(np.array([0.0, 30.0]), 20.0, 10.0)  # 30 s shown in 10 s
    assert speed == 3.0 and len(t) == 201
    assert_allclose(t[[0, -1]], [0.0, 30.0], rtol=0, atol=1e-12)


def test_frames_show_the_moving_robot():
    frames = render_frames(_trajectory(1.0), table=TABLE, fps=2.0, size=SIZE)
    assert len(frames) == 3
    first, last = frames[0].astype(float), frames[-1].astype(float)
    assert first.shape == (SIZE[1], SIZE[0], 3)
    assert first.std() > 20.0  # not blank
    # joint 1 turned by 1.2 rad: the robot's pixels moved, the rest of the scene did not
    moved = np.abs(first - last).max(axis=2) > 40
    assert 0.02 < moved.mean() < 0.5


def test_write_animation_writes_a_playable_mp4(tmp_path):
    traj = _trajectory(2.0)
    path = write_animation(traj, tmp_path, table=TABLE, fps=10.0, size=SIZE)
    assert path is not None and path.suffix == ".mp4" and path.parent == tmp_path
    assert path.stat().st_size < 2_000_000
    with iio2.get_reader(path) as reader:
        meta = reader.get_meta_data()
        frames = [np.asarray(f) for f in reader]
    assert_allclose(meta["fps"], 10.0, rtol=1e-6, atol=0)
    assert len(frames) == len(frame_times(traj.t, 10.0, 10.0)[0]) == 21
    assert frames[0].shape == (SIZE[1], SIZE[0], 3)
    assert frames[0].astype(float).std() > 20.0
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).max(axis=2).mean() > 2.0


def test_gif_fallback_without_mp4_encoder(tmp_path, monkeypatch):
    def no_encoder(path, fps):
        return None

    monkeypatch.setattr(animation, "_mp4_writer", no_encoder)
    path = write_animation(_trajectory(1.0, contact=False), tmp_path, fps=8.0, size=SIZE)
    assert path is not None and path.suffix == ".gif"
    frames = iio2.mimread(path)
    assert len(frames) == 5  # 9 frames at half rate
    assert np.asarray(frames[0]).shape[:2] == (SIZE[1] // 2, SIZE[0] // 2)


def test_rendering_unavailable_returns_none_with_warning(tmp_path, monkeypatch):
    class NoContext:
        def __init__(self, **kw):
            raise RuntimeError("gladLoadGL error")

    monkeypatch.setattr(animation, "SceneRenderer", NoContext)
    with pytest.warns(AnimationWarning, match="rendering unavailable"):
        assert write_animation(_trajectory(1.0), tmp_path) is None
    assert not any(tmp_path.iterdir())


def test_bad_input_is_refused(tmp_path):
    traj = _trajectory(1.0)
    with pytest.raises(UnknownNameError, match="robot"):
        write_animation(traj, tmp_path, robot="ur5")
    with pytest.raises(ParameterError, match="fps"):
        write_animation(traj, tmp_path, fps=0.0)
    with pytest.raises(UnknownNameError, match="q"):
        write_animation(Trajectory({"t": traj.t, "x": traj.t}), tmp_path)
    with pytest.raises(UnknownNameError, match="camera"):
        write_animation(traj, tmp_path, camera={"zoom": 2.0})
