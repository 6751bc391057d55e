"""The runtime's safety parts: the rate limiter, the safe command and the named stop reasons.

* :class:`RateLimiter` -- every command passes it: each component moves at most
  ``rate * period`` from the robot's last applied command (libfranka's ``limitRate`` rule,
  default 1000 [command unit]/s: 1000 N m/s for joint torques, the Franka interface's own limit).
* :class:`SafeCommand` -- what the runtime ramps to when it stops: ``tau = n(q, 0) - K_d v``, the
  controller model's velocity-independent generalized forces (gravity for an arm: *zero torque
  with gravity compensation*) plus joint damping ``K_d`` [N m s/rad] (0: none), turned into a
  command by the controller's own actuation; ``n(q, 0)`` is evaluated once, at the configuration
  where the stop begins. The ramp goes through the rate limiter: a stop is never a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.actuation import Actuation
from ..core.model import ControlModel
from ..core.types import FloatArray
from ..errors import ParameterError

COMPLETED = "completed"
COMMUNICATION = "communication_constraints_violation"  # N consecutive missed cycles (libfranka)
CONTROLLER_FAULT = "controller_fault"  # the step raised, faulted, or gave a non-finite command
WATCHDOG = "watchdog_timeout"  # one step took longer than the watchdog allows
INTERRUPTED = "interrupted"  # Ctrl-C
ROBOT_ERROR = "robot_error"  # the robot raised (connection lost, error state)

#: every stop reason with its meaning (runtime.json ``stop_reason``)
STOP_REASONS = {
    COMPLETED: "ran its duration",
    COMMUNICATION: "max_missed consecutive cycles without a robot state (libfranka's name)",
    CONTROLLER_FAULT: "the controller step raised, reported a fault or gave a non-finite command",
    WATCHDOG: "one controller step took longer than the watchdog",
    INTERRUPTED: "interrupted (Ctrl-C)",
    ROBOT_ERROR: "the robot reported an error or the connection was lost",
}


class RateLimiter:
    """Limits each component's change per period to ``rate * period`` (in place, no allocation).

    Args:
        rate: the largest rate of change [command unit/s] (> 0), a scalar or per component.
        period: the robot's period [s].
        n: command size.
    """

    def __init__(self, rate: float | FloatArray, period: float, n: int) -> None:
        r = np.broadcast_to(np.asarray(rate, dtype=float), (n,)).copy()
        if not np.all(r > 0):
            raise ParameterError("rate_limit", rate, "a rate > 0 [command unit/s]")
        self.step = r * period
        self._lo = np.empty(n)
        self._hi = np.empty(n)

    def apply(self, target: FloatArray, ref: FloatArray, out: FloatArray) -> bool:
        """``out`` = ``target`` clipped to ``ref +- rate * period``; True when it clipped."""
        np.subtract(ref, self.step, out=self._lo)
        np.add(ref, self.step, out=self._hi)
        np.clip(target, self._lo, self._hi, out=out)
        return not np.array_equal(out, target)


@dataclass(frozen=True)
class SafeCommand:
    """The command a stop ramps to (module docstring).

    Args:
        model: the controller's model. actuation: the controller's actuation.
        position_signal, velocity_signal: names of the measured q and v (velocity None: zero).
        damping: joint damping K_d [N m s/rad per joint, or the unit of the generalized force
            per unit velocity] (0: zero torque with gravity compensation).
    """

    model: ControlModel
    actuation: Actuation
    position_signal: str
    velocity_signal: str | None
    damping: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise ParameterError("damping", self.damping, "a finite joint damping K_d >= 0 "
                                 "(0: zero torque with gravity compensation)")

    def hold(self, signals: dict[str, FloatArray]) -> SafeTarget:
        """The safe command's parts at the configuration where the stop begins: the model is
        evaluated once (the stop ramp then costs microseconds a cycle)."""
        q = np.asarray(signals[self.position_signal], dtype=float)
        ms = self.model.evaluate(q, np.zeros(self.model.nv))
        return SafeTarget(self, np.asarray(ms.n, dtype=float).copy(), ms)

    def command(self, signals: dict[str, FloatArray]) -> FloatArray:
        """The safe command at the measured state (the model evaluated at q)."""
        return self.hold(signals).command(signals)


class SafeTarget:
    """:class:`SafeCommand` with n(q_stop, 0) fixed: ``tau = n(q_stop, 0) - K_d v``."""

    def __init__(self, safe: SafeCommand, n0: FloatArray, state: object) -> None:
        self.safe = safe
        self.n0 = n0
        self.state = state
        self._tau = n0.copy()

    def command(self, signals: dict[str, FloatArray]) -> FloatArray:
        s = self.safe
        np.copyto(self._tau, self.n0)
        if s.damping != 0.0 and s.velocity_signal is not None and s.velocity_signal in signals:
            self._tau -= s.damping * np.asarray(signals[s.velocity_signal], dtype=float)
        return np.asarray(s.actuation.command(self._tau, self.state), dtype=float)
