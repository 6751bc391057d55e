"""Off the simulator: the same controller on a real-time loop against a robot.

* :mod:`.robot` -- the robot interface (``read`` / ``write``) and :class:`RobotState`;
* :mod:`.loop` -- :class:`Runtime`, the loop (measured elapsed time, rate limiter, missed and
  late cycles, stop reasons, the stop ramp to a safe command); :mod:`.safety`,
  :mod:`.telemetry` its parts;
* :mod:`.protocol`, :mod:`.udp`, :mod:`.plant`, :mod:`.emulator` -- the emulated robot
  (``slidingmodes robot-sim``) and its client;
* :mod:`.deploy` -- building a deployment from a scenario and the deployed run's outputs
  (``slidingmodes deploy``);
* :mod:`.franka`, :mod:`.ur` -- adapters for pylibfranka and ur_rtde (optional extras, tested
  against fakes of their documented Python APIs, not against hardware).

docs/runtime.md describes the semantics and the measurements.
"""

from __future__ import annotations

from .loop import Runtime, RuntimeConfig, RuntimeResult
from .robot import Robot, RobotError, RobotState
from .safety import STOP_REASONS, RateLimiter, SafeCommand

__all__ = [
    "STOP_REASONS",
    "RateLimiter",
    "Robot",
    "RobotError",
    "RobotState",
    "Runtime",
    "RuntimeConfig",
    "RuntimeResult",
    "SafeCommand",
]
