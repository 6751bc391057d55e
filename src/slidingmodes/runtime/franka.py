"""A :class:`~.robot.Robot` over pylibfranka's torque interface (optional extra ``franka``).

pylibfranka (Franka Robotics' Python binding of libfranka) gives an active torque control:
``robot.start_torque_control()`` returns a control whose ``readOnce()`` blocks until the next
1 kHz robot state and returns ``(RobotState, Duration)`` (the time since the previous read) and
whose ``writeOnce(Torques(tau))`` sends the joint torques *without gravity* (the robot adds its
own gravity compensation); ``Torques.motion_finished = True`` ends the motion. libfranka's rules:
a command must answer each state within the 1 ms cycle, 20 consecutive lost commands abort with
``communication_constraints_violation``, and torque rates above 1000 N m/s are rejected -- the
runtime's defaults (``max_missed = 20``, ``rate_limit = 1000``) are those numbers.

The controllers of this library command the full joint torque (their model includes gravity),
so the adapter subtracts ``gravity(q)`` (the deploying model's gravity torque at the measured q)
before writing and adds it back to the reported ``tau_J_d``. Signals: ``q`` [rad], ``v``
[rad/s] (``dq``), ``tau_J`` [N m] (measured link-side torques) and ``F_ext`` [N, N m]
(``O_F_ext_hat_K``, the estimated external wrench).

Tested against a fake implementing pylibfranka's documented Python API with libfranka's timing
rules (tests/test_runtime_adapters.py), not against a robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..errors import MissingExtraError
from .robot import RobotError, RobotState

CYCLE = 1e-3  # libfranka's control cycle [s]


def _module() -> Any:
    try:
        import pylibfranka
    except ImportError:
        raise MissingExtraError("the Franka adapter", "pylibfranka", "franka") from None
    return pylibfranka


class FrankaRobot:
    """pylibfranka's torque control as a robot (module docstring).

    Args:
        address: the robot's address (ignored when ``robot`` is given).
        gravity: ``gravity(q)`` [N m], (7,): subtracted from each command (None: commands are
            written as they are, for a model without gravity).
        robot: an already-connected ``pylibfranka.Robot`` (or a fake of it).
        module: the pylibfranka module (or a fake) providing ``Robot`` and ``Torques``.
    """

    n_command = 7
    delay_periods = 1  # libfranka applies a command at the next 1 kHz cycle

    def __init__(self, address: str | None = None, *,
                 gravity: Callable[[FloatArray], FloatArray] | None = None,
                 robot: Any = None, module: Any = None) -> None:
        self._lib = module if module is not None else _module()
        try:
            self._robot = robot if robot is not None else self._lib.Robot(address)
        except Exception as e:
            raise RobotError(f"pylibfranka could not connect to {address}: {e}") from None
        self._gravity = gravity
        self._control: Any = None
        self._seq = -1
        self._t = 0.0
        self._g = np.zeros(7)

    def _gravity_at(self, q: FloatArray) -> FloatArray:
        if self._gravity is None:
            return np.zeros(7)
        return np.asarray(self._gravity(q), dtype=float)

    def read(self, timeout: float) -> RobotState | None:
        """The next state (``readOnce`` blocks for up to libfranka's own network timeout, which
        raises; ``timeout`` is not used: the robot's 1 kHz clock paces the loop)."""
        try:
            if self._control is None:
                self._control = self._robot.start_torque_control()
            state, duration = self._control.readOnce()
        except Exception as e:  # libfranka's ControlException, NetworkException ...
            raise RobotError(f"pylibfranka: {e}") from None
        dt = float(duration.to_sec())
        self._seq += 1 if self._seq < 0 else max(1, round(dt / CYCLE))
        self._t += dt
        q = np.asarray(state.q, dtype=float)
        self._g = self._gravity_at(q)
        signals = {"q": q, "v": np.asarray(state.dq, dtype=float),
                   "tau_J": np.asarray(state.tau_J, dtype=float),
                   "F_ext": np.asarray(state.O_F_ext_hat_K, dtype=float)}
        applied = np.asarray(state.tau_J_d, dtype=float) + self._g
        y = np.concatenate([signals["q"], signals["v"]])
        return RobotState(self._seq, self._t if math.isfinite(self._t) else math.nan, signals, y,
                          applied)

    def write(self, command: FloatArray, seq: int, *, final: bool = False) -> None:
        if self._control is None:
            return
        tau = self._lib.Torques([float(x) for x in np.asarray(command, dtype=float) - self._g])
        if final:
            tau.motion_finished = True
        try:
            self._control.writeOnce(tau)
        except Exception as e:
            raise RobotError(f"pylibfranka: {e}") from None
        if final:
            self._control = None

    def close(self) -> None:
        try:
            self._robot.stop()
        except Exception:
            pass  # already stopped (the motion finished or the robot is in an error state)
