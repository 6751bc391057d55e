"""What the runtime drives: a *robot* with ``read`` and ``write``.

A robot is any object with this interface (:class:`Robot`): the UDP client of the emulator
(:mod:`.udp`), the pylibfranka and ur_rtde adapters (:mod:`.franka`, :mod:`.ur`) or a test fake.

* ``read(timeout)`` blocks until the robot's next state (the robot owns the clock, as libfranka's
  ``readOnce``) and returns a :class:`RobotState`, or ``None`` when none arrived within
  ``timeout`` seconds (a missed cycle);
* ``write(command, seq, final=False)`` sends the command answering the state ``seq``;
  ``final=True`` marks the last command of a session (the robot holds it);
* ``close()`` ends the session;
* an optional ``delay_periods`` (0 or 1, default 0): 1 when a command acts from the state after
  the one it answers (the emulator, a 1 kHz arm), 0 when it acts at once.

A robot raises :class:`RobotError` when it cannot go on (connection refused, an error state).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from ..core.types import FloatArray
from ..errors import SlidingModesError


class RobotError(SlidingModesError, RuntimeError):
    """The robot cannot be reached or reported an error; the message says which and why."""


@dataclass
class RobotState:
    """One state of the robot, as read.

    Attributes:
        seq: the robot's sequence number of this state (consecutive states differ by 1; a gap
            is the number of states lost).
        t: the robot's time stamp [s] (NaN when the robot has none: the runtime then uses its
            own receive time).
        signals: every measured signal the controller reads, by name (``q`` [rad or m], ``v``,
            measured torques ``tau_J`` [N m], forces ``F_e`` [N] ...), each a fresh 1-D array.
        state: the robot's full state vector as the run's world defines it (for a rigid-body arm
            ``[q, v]``); recorded for the trajectory, never given to the controller; may be empty.
        applied: the command in force when the state was taken -- the last one the robot took,
            answering the previous state or held (libfranka's ``tau_J_d``) -- shape
            (n_command,), or None when the robot does not report it. The rate limiter starts
            from it.
    """

    seq: int
    t: float
    signals: dict[str, FloatArray]
    state: FloatArray
    applied: FloatArray | None = None


class Robot(Protocol):
    """The interface the runtime drives (module docstring)."""

    @property
    def n_command(self) -> int: ...

    def read(self, timeout: float) -> RobotState | None: ...

    def write(self, command: FloatArray, seq: int, *, final: bool = False) -> None: ...

    def close(self) -> None: ...
