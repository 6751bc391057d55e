"""A :class:`~.robot.Robot` over ur_rtde's direct torque interface (optional extra ``ur``).

ur_rtde (SDU Robotics) drives a UR e-Series arm: ``rtde_control.RTDEControlInterface(host,
frequency)`` paces a loop with ``t = initPeriod()`` ... ``waitPeriod(t)`` and sends joint torques
with ``directTorque(torques, friction_comp)`` (returns False when refused);
``rtde_receive.RTDEReceiveInterface(host, frequency)`` reads ``getActualQ()``,
``getActualQd()`` and ``getTimestamp()`` [s]. ``servoStop()`` ends the torque mode and
``stopScript()`` the control script. The adapter's ``read`` waits for the period (the robot's
500 Hz clock by default) and reads the state; ``gravity(q)``, when given, is subtracted from each
command (for a robot that adds its own gravity compensation) and the last command written is
reported as applied.

Tested against a fake implementing ur_rtde's documented Python API with the same timing rules
(tests/test_runtime_adapters.py), not against a robot.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..errors import MissingExtraError
from .robot import RobotError, RobotState


def _modules() -> tuple[Any, Any]:
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        raise MissingExtraError("the UR adapter", "ur_rtde", "ur") from None
    return rtde_control, rtde_receive


class URRobot:
    """ur_rtde's direct torque control as a robot (module docstring).

    Args:
        host: the robot's address (ignored when ``control`` and ``receive`` are given).
        frequency: the RTDE frequency [Hz] (the control period is 1 / frequency).
        gravity: ``gravity(q)`` [N m], (6,), subtracted from each command (None: none).
        friction_comp: ur_rtde's friction compensation flag of ``directTorque``.
        control, receive: already-made interfaces (or fakes of them).
    """

    n_command = 6
    delay_periods = 0  # directTorque acts as soon as it arrives

    def __init__(self, host: str | None = None, *, frequency: float = 500.0,
                 gravity: Callable[[FloatArray], FloatArray] | None = None,
                 friction_comp: bool = True, control: Any = None, receive: Any = None) -> None:
        if control is None or receive is None:
            rc, rr = _modules()
            try:
                control = control or rc.RTDEControlInterface(host, frequency)
                receive = receive or rr.RTDEReceiveInterface(host, frequency)
            except Exception as e:
                raise RobotError(f"ur_rtde could not connect to {host}: {e}") from None
        self._c = control
        self._r = receive
        self.period = 1.0 / frequency
        self._gravity = gravity
        self._friction = friction_comp
        self._t_start: Any = None
        self._seq = -1
        self._t_first: float | None = None
        self._g = np.zeros(6)
        self._last = np.zeros(6)

    def read(self, timeout: float) -> RobotState | None:
        try:
            if self._t_start is not None:
                self._c.waitPeriod(self._t_start)
            self._t_start = self._c.initPeriod()
            q = np.asarray(self._r.getActualQ(), dtype=float)
            v = np.asarray(self._r.getActualQd(), dtype=float)
            stamp = float(self._r.getTimestamp())
        except Exception as e:
            raise RobotError(f"ur_rtde: {e}") from None
        if self._t_first is None:
            self._t_first = stamp
        t = stamp - self._t_first
        seq = round(t / self.period)
        if seq <= self._seq:
            seq = self._seq + 1
        self._seq = seq
        self._g = (np.zeros(6) if self._gravity is None
                   else np.asarray(self._gravity(q), dtype=float))
        return RobotState(seq, t, {"q": q, "v": v}, np.concatenate([q, v]), self._last.copy())

    def write(self, command: FloatArray, seq: int, *, final: bool = False) -> None:
        tau = np.asarray(command, dtype=float)
        try:
            ok = self._c.directTorque([float(x) for x in tau - self._g], self._friction)
            if final:
                self._c.servoStop()
        except Exception as e:
            raise RobotError(f"ur_rtde: {e}") from None
        if ok is False:
            raise RobotError("ur_rtde refused the torque command (directTorque returned False)")
        self._last[:] = tau

    def close(self) -> None:
        try:
            self._c.stopScript()
        except Exception:
            pass  # already stopped
