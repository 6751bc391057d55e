"""The real-time loop: a discrete controller driven by a robot's clock.

:class:`Runtime` runs the same controller object the simulator steps (``reset`` /
``step(Measurement)`` / ``ControlOutput``) against a :class:`~.robot.Robot`:

1. ``read`` blocks until the robot's next state (the robot owns the clock, as libfranka's
   ``readOnce``). The elapsed time since the previous state is measured -- from the robot's time
   stamps, else from the arrival times -- clamped to ``[0.5 T, max_elapsed]`` (each clamp
   counted) and added to the controller's time, which the controller's ``Measurement.t``
   carries (its ``dt`` follows from it). The controller never assumes ``dt = T``.
2. The command passes the :class:`~.safety.RateLimiter` (from the command the robot reports it
   applies, libfranka's ``tau_J_d``, else from the last command written) and is written answering
   the state's sequence number. Before each step the controller is told (``applied``) the
   command that acted over the period that just ended (the robot's ``applied`` of this state,
   or of the previous one for a robot whose commands act one period after their state:
   ``delay_periods = 1``), so that its estimate (eq. (7)) uses the force that acted, not the
   one it asked for (the limiter and the robot's delay change it).
3. **Missed cycle** (no state within a period and a half of the last one, or a sequence gap):
   the robot holds the last command -- the runtime writes it again, it never extrapolates; after
   ``max_missed`` consecutive missed cycles (default 20, libfranka's) the runtime stops with
   ``communication_constraints_violation``. **Late cycle** (the command written more than one
   period after its state arrived): counted; the robot holds its previous command for that
   period (the emulator drops a command that answers an old state). ``dropped`` counts the
   commands the robot reports it did not take (its next state's ``applied`` is another one).
4. **Stop** (a controller fault, the watchdog -- one step longer than ``watchdog`` --, a robot
   error, Ctrl-C or the end): the command ramps through the rate limiter to the
   :class:`~.safety.SafeCommand` while states keep arriving, then the last command is written
   with ``final=True``. A stop is never a jump.

The garbage collector is collected, frozen and disabled for the loop and restored after it; the
loop allocates only what the controller's step and the robot's ``read`` allocate; every cycle
is one row of the preallocated :class:`~.telemetry.Telemetry`.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.controller import SlidingModeController
from ..core.types import FloatArray, Measurement
from ..errors import ParameterError
from .robot import Robot, RobotError, RobotState
from .safety import (
    COMMUNICATION,
    COMPLETED,
    CONTROLLER_FAULT,
    INTERRUPTED,
    ROBOT_ERROR,
    WATCHDOG,
    RateLimiter,
    SafeCommand,
)
from .telemetry import Telemetry


@dataclass(frozen=True)
class RuntimeConfig:
    """Settings of a :class:`Runtime`.

    Args:
        period: the controller's period T [s]. duration: run time on the robot's clock [s].
        rate_limit: largest command rate [command unit/s] (default 1000: N m/s for torques).
        max_missed: consecutive missed cycles that stop the run (default 20).
        max_elapsed: the measured elapsed time is clamped to at most this [s] (None: 5 T).
        watchdog: the longest one controller step may take [s] (None: 20 T).
        startup_timeout: how long to wait for the robot's first state [s].
        stop_timeout: how long the stop ramp may last [s].
        capacity: telemetry rows kept (None: the whole run and its stop ramp).
    """

    period: float
    duration: float
    rate_limit: float = 1000.0
    max_missed: int = 20
    max_elapsed: float | None = None
    watchdog: float | None = None
    startup_timeout: float = 5.0
    stop_timeout: float = 2.0
    capacity: int | None = None

    def __post_init__(self) -> None:
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ParameterError("period", self.period, "a period > 0 [s]")
        if not (self.duration > 0):
            raise ParameterError("duration", self.duration, "a duration > 0 [s]")
        if self.max_missed < 1:
            raise ParameterError("max_missed", self.max_missed, "an integer >= 1")


@dataclass
class RuntimeResult:
    """What a run leaves: the stop reason, counters, the telemetry and the channel names."""

    stop_reason: str
    message: str
    counters: dict[str, Any]
    telemetry: Telemetry
    channel_keys: list[str]
    safe_reached: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


class _Stop(Exception):
    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason
        self.message = message


class Runtime:
    """The loop (module docstring).

    Args:
        controller: the discrete controller (the simulator's object, or its compiled step).
        robot: the robot. config: :class:`RuntimeConfig`. safe: the stop's target command.
        measurements: (label, size) of the measured signals, for the telemetry.
        n_state: size of the robot's state vector (0: not recorded).
        adapt: turns the robot's signals into the controller's (e.g. adds an assembled ``q``);
            None: as read.
    """

    def __init__(self, controller: SlidingModeController, robot: Robot, config: RuntimeConfig,
                 safe: SafeCommand, *, measurements: list[tuple[str, int]], n_state: int = 0,
                 adapt: Any = None) -> None:
        if controller.period is not None and abs(controller.period - config.period) > 1e-12:
            raise ParameterError("period", config.period,
                                 f"the controller's period ({controller.period:g} s)")
        self.controller = controller
        self.robot = robot
        self.cfg = config
        self.safe = safe
        self.measurements = measurements
        self.n_state = n_state
        self.adapt = adapt
        T = config.period
        self.max_elapsed = config.max_elapsed if config.max_elapsed is not None else 5 * T
        self.watchdog = config.watchdog if config.watchdog is not None else 20 * T
        self.n = robot.n_command
        self.limiter = RateLimiter(config.rate_limit, T, self.n)
        self.u_prev = np.zeros(self.n)
        self.cmd = np.zeros(self.n)
        self._last: RobotState | None = None
        self._good: RobotState | None = None  # the last state the controller stepped on
        self.c: dict[str, Any] = {"cycles": 0, "missed": 0, "late": 0, "clamped": 0,
                                  "limited": 0, "max_consecutive_missed": 0, "timeouts": 0,
                                  "stale": 0, "dropped": 0}

    # ------------------------------------------------------------------------------------
    def _signals(self, st: RobotState) -> dict[str, FloatArray]:
        return st.signals if self.adapt is None else self.adapt(st.signals)

    def run(self, *, tau_init: FloatArray | None = None, u_init: FloatArray | None = None
            ) -> RuntimeResult:
        """Run until the duration on the robot's clock is done or a stop (module docstring).

        ``tau_init``: generalized force applied before the start (seeds the controller's
        estimate); ``u_init``: the command the robot holds before the start."""
        self._good = None
        gc.collect()  # before the robot's clock starts (the first read)
        gc.freeze()
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            first = self.robot.read(self.cfg.startup_timeout)
            if first is None:
                raise RobotError(f"no state from the robot within "
                                 f"{self.cfg.startup_timeout:g} s (is it running and reachable?)")
            if u_init is not None:
                self.u_prev[:] = u_init
            meas = Measurement(0.0, self._signals(first))
            self.controller.reset(meas, tau_init)
            out = self.controller.step(meas)
        except BaseException:
            if was_enabled:
                gc.enable()
            gc.unfreeze()
            raise
        keys = list(out.keys) if out.keys is not None and out.values is not None \
            else list(out.channels)
        T = self.cfg.period
        n_rows = self.cfg.capacity or int(
            (self.cfg.duration + self.cfg.stop_timeout) / T + 16)
        tel = Telemetry(n_rows, self.n, self.n_state, self.measurements, keys)
        state = {"keys": keys, "fault": keys.index("fault") if "fault" in keys else -1,
                 "vals": np.full(len(keys), np.nan)}
        reason, message = COMPLETED, "ran its duration"
        self._last = first
        reached = False
        try:
            try:
                self._loop(first, out, meas, tel, state)
            except _Stop as s:
                reason, message = s.reason, s.message
            except KeyboardInterrupt:
                reason, message = INTERRUPTED, "interrupted (Ctrl-C)"
            except RobotError as e:
                reason, message = ROBOT_ERROR, str(e)
            if reason != ROBOT_ERROR:
                try:
                    reached = self._ramp(self._last, meas, tel)
                except KeyboardInterrupt:  # a second Ctrl-C: the command held, marked final
                    self._write_final()
                except RobotError:
                    pass
        finally:
            if was_enabled:
                gc.enable()
            gc.unfreeze()
        try:
            self.robot.close()
        except RobotError:
            pass
        return RuntimeResult(reason, message, dict(self.c), tel, keys, reached)

    # ------------------------------------------------------------------------------------
    def _step_values(self, out: Any, state: dict[str, Any]) -> FloatArray:
        if out.values is not None and out.keys is not None and len(out.keys) == len(state["keys"]):
            return np.asarray(out.values)
        vals = state["vals"]
        ch = out.channels
        for j, key in enumerate(state["keys"]):
            vals[j] = ch.get(key, math.nan)
        return vals

    def _loop(self, first: RobotState, out: Any, meas: Measurement, tel: Telemetry,
              state: dict[str, Any]) -> None:
        cfg = self.cfg
        T = cfg.period
        c = self.c
        st = first
        t0_robot = first.t
        use_stamps = math.isfinite(first.t)
        t_rx = time.perf_counter()
        t_rx_prev = t_rx
        last_seq = first.seq
        last_rt = first.t
        t_ctrl = 0.0
        timeouts = 0
        period = T  # the first row: the nominal period (nothing to measure yet)
        gap = 0
        clamped = 0.0
        feed = getattr(self.controller, "applied", None)
        delay = int(getattr(self.robot, "delay_periods", 0))
        applied_prev: FloatArray | None = None
        while True:
            # -- the controller's step on the state just read (the first one: already stepped)
            if out is None:
                try:
                    acted = st.applied if delay == 0 else applied_prev
                    if feed is not None and acted is not None:
                        feed(acted)  # what acted over the last period (the robot's word)
                    meas.t = t_ctrl
                    meas.signals = self._signals(st)
                    out = self.controller.step(meas)
                except Exception as e:  # any failure of the step is a controller fault
                    raise self._stop(CONTROLLER_FAULT, f"the controller step raised "
                                     f"{type(e).__name__}: {e}", st) from None
            vals = self._step_values(out, state)
            u = out.u
            fi = state["fault"]
            if (fi >= 0 and vals[fi] != 0.0) or not np.all(np.isfinite(u)):
                raise self._stop(CONTROLLER_FAULT, f"the controller reported a fault at "
                                 f"t = {t_ctrl:.4f} s (fault = {vals[fi] if fi >= 0 else 'nan'})",
                                 st)
            self._good = st
            ref = st.applied if st.applied is not None else self.u_prev
            limited = self.limiter.apply(u, ref, self.cmd)
            self.robot.write(self.cmd, st.seq)
            t_tx = time.perf_counter()
            compute = t_tx - t_rx
            late = compute > T
            c["late"] += int(late)
            c["limited"] += int(limited)
            c["cycles"] += 1
            self.u_prev[:] = self.cmd
            i = tel.next_row()
            tel.record(i, (t_ctrl, st.t, st.seq, period, compute, gap, int(late), clamped,
                           int(limited), 0.0), self.cmd, ref, st.state, meas.signals, vals)
            if compute > self.watchdog:
                raise self._stop(WATCHDOG, f"one step took {compute * 1e3:.2f} ms (watchdog "
                                 f"{self.watchdog * 1e3:.2f} ms)", st)
            out = None
            applied_prev = st.applied
            # the last cycle is the one at duration - T (as the simulator's last sample)
            done = (st.t - t0_robot if use_stamps else t_ctrl) + T >= cfg.duration - 0.5 * T
            if done:
                return
            # -- wait for the next state; a missed cycle holds the last command
            while True:
                wait = t_rx + (1.5 + timeouts) * T - time.perf_counter()
                nxt = self.robot.read(max(wait, 0.0))
                if nxt is None:
                    timeouts += 1
                    c["timeouts"] += 1
                    c["max_consecutive_missed"] = max(c["max_consecutive_missed"], timeouts)
                    self.robot.write(self.u_prev, last_seq + timeouts)
                    if timeouts >= cfg.max_missed:
                        c["missed"] += timeouts
                        raise self._stop(COMMUNICATION, f"{timeouts} consecutive cycles without "
                                         f"a robot state (limit {cfg.max_missed})", st)
                    continue
                if nxt.seq <= last_seq:
                    c["stale"] += 1
                    continue
                break
            st = nxt
            self._last = st
            t_rx_prev, t_rx = t_rx, time.perf_counter()
            period = t_rx - t_rx_prev
            gap = st.seq - last_seq - 1
            if gap == 0 and st.applied is not None and not np.array_equal(st.applied,
                                                                         self.u_prev):
                c["dropped"] += 1  # the robot did not take the last command (it held one)
            timeouts = 0
            c["missed"] += gap
            c["max_consecutive_missed"] = max(c["max_consecutive_missed"], gap)
            if gap >= cfg.max_missed:
                raise self._stop(COMMUNICATION, f"{gap} consecutive robot states lost (limit "
                                 f"{cfg.max_missed})", st)
            elapsed = (st.t - last_rt) if use_stamps else period
            last_seq, last_rt = st.seq, st.t
            lo, hi = 0.5 * T, self.max_elapsed
            clamped = float(elapsed < lo or elapsed > hi)
            c["clamped"] += int(clamped)
            t_ctrl += min(max(elapsed, lo), hi)

    def _stop(self, reason: str, message: str, st: RobotState) -> _Stop:
        self._last = st
        return _Stop(reason, message)

    # ------------------------------------------------------------------------------------
    def _ramp(self, last: RobotState, meas: Measurement, tel: Telemetry) -> bool:
        """Ramp through the rate limiter to the safe command (module docstring); True when the
        safe command was reached and written as the final command."""
        T = self.cfg.period
        t_end = time.perf_counter() + self.cfg.stop_timeout
        st = last
        seq = last.seq
        settled = 0
        good = self._good if self._good is not None else st
        hold = self.safe.hold(self._signals(good))
        while time.perf_counter() < t_end:
            target = hold.command(self._signals(st))
            if not np.all(np.isfinite(target)):  # a faulty measurement: hold the last command
                target = self.u_prev
            ref = st.applied if st.applied is not None else self.u_prev
            self.limiter.apply(target, ref, self.cmd)
            self.robot.write(self.cmd, seq)
            self.u_prev[:] = self.cmd
            i = tel.next_row()
            tel.record(i, (meas.t, st.t, st.seq, math.nan, math.nan, 0, 0, 0, 0, 1.0),
                       self.cmd, ref, st.state, self._signals(st), None)
            settled = settled + 1 if np.allclose(self.cmd, target, rtol=0, atol=1e-12) else 0
            if settled >= 3:
                self._write_final(seq)
                return True
            nxt = self.robot.read(1.5 * T)
            if nxt is None:
                seq += 1
                continue  # no state: the next write repeats the command (ref = u_prev)
            if nxt.seq > st.seq:
                st, seq = nxt, nxt.seq
        self._write_final(seq)
        return False

    def _write_final(self, seq: int = 0) -> None:
        try:
            self.robot.write(self.u_prev, seq, final=True)
        except RobotError:
            pass
