"""The pylibfranka and ur_rtde adapters against fakes of the libraries' documented Python APIs.

The fakes keep the rules that matter to a control loop (not the robots' physics, which is a
unit-inertia double integrator per joint here):

* pylibfranka: ``Robot(address).start_torque_control()`` returns a control whose ``readOnce()``
  blocks until the next 1 ms tick and returns ``(RobotState, Duration)``, and whose
  ``writeOnce(Torques)`` must come before the next tick (else the command is lost; 20
  consecutive losses raise ``communication_constraints_violation``); a torque rate above
  1000 N m/s raises; torques are without gravity (the robot compensates it); writing after
  ``motion_finished`` raises.
* ur_rtde: ``RTDEControlInterface(host, frequency)`` with ``initPeriod()`` / ``waitPeriod(t)``
  pacing at the frequency and ``directTorque(torques, friction_comp)``; ``RTDEReceiveInterface``
  with ``getActualQ()``, ``getActualQd()``, ``getTimestamp()``.

These adapters were tested against these fakes only, not against hardware.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest

from slidingmodes.control.controller import ControlOutput
from slidingmodes.runtime import RobotError, Runtime, RuntimeConfig
from slidingmodes.runtime.franka import FrankaRobot
from slidingmodes.runtime.safety import COMPLETED
from slidingmodes.runtime.ur import URRobot

GRAVITY = np.array([0.0, -12.0, 0.5, 8.0, 0.3, 1.0, 0.0])


class ControlException(RuntimeError):
    pass


class _Duration:
    def __init__(self, s: float) -> None:
        self._s = s

    def to_sec(self) -> float:
        return self._s


class _Torques:
    def __init__(self, tau):
        if len(tau) != 7:
            raise ValueError("Torques needs 7 values")
        self.tau_J = list(tau)
        self.motion_finished = False


class _FrankaControl:
    def __init__(self, robot):
        self.r = robot
        self.t0 = time.perf_counter()
        self.k = 0  # ticks since start
        self.read_k = -1
        self.answered = True
        self.lost = 0
        self.finished = False

    def readOnce(self):
        if self.finished:
            raise ControlException("motion finished")
        now = time.perf_counter()
        k = max(self.k + 1, int((now - self.t0) / 1e-3) + 1) if self.read_k >= 0 else 0
        time.sleep(max(0.0, self.t0 + k * 1e-3 - now))  # block until the tick
        for _ in range(self.k, k):  # every tick since the last: apply or count a loss
            self.r.tick()
        if not self.answered and self.read_k >= 0:
            self.lost += k - self.read_k
            if self.lost >= 20:
                raise ControlException("communication_constraints_violation")
        elif self.answered:
            self.lost = 0
        dt = (k - self.read_k) * 1e-3 if self.read_k >= 0 else 0.0
        self.k = self.read_k = k
        self.answered = False
        return self.r.state(), _Duration(dt)

    def writeOnce(self, torques):
        if self.finished:
            raise ControlException("writeOnce after motion_finished")
        tau = np.asarray(torques.tau_J, dtype=float)
        if np.max(np.abs(tau - self.r.tau_d)) > 1000.0 * 1e-3 + 1e-9:
            raise ControlException("torque rate limit violated (> 1000 N m/s)")
        if time.perf_counter() > self.t0 + (self.read_k + 1) * 1e-3 + 2e-3:
            return  # too late for this cycle: lost (counted at the next read)
        self.r.tau_d = tau
        self.answered = True
        self.r.writes += 1
        if torques.motion_finished:
            self.finished = True


class FakeFrankaRobot:
    def __init__(self, address):
        self.address = address
        self.q = np.zeros(7)
        self.dq = np.zeros(7)
        self.tau_d = np.zeros(7)  # without gravity
        self.writes = 0
        self.stopped = False

    def tick(self):
        self.dq += 1e-3 * self.tau_d  # gravity compensated by the robot, unit inertia
        self.q += 1e-3 * self.dq

    def state(self):
        return SimpleNamespace(q=list(self.q), dq=list(self.dq), tau_J=list(self.tau_d),
                               tau_J_d=list(self.tau_d), O_F_ext_hat_K=[0.0] * 6)

    def start_torque_control(self):
        return _FrankaControl(self)

    def stop(self):
        self.stopped = True


fake_pylibfranka = SimpleNamespace(Robot=FakeFrankaRobot, Torques=_Torques)


class JointPD:
    """A joint PD toward q_goal with the gravity torque (a test double of the controller): its
    first command jumps, which the robot would refuse without the rate limiter."""

    def __init__(self, n, period, q_goal, gravity):
        self.period = period
        self.n = n
        self.q_goal = np.asarray(q_goal, dtype=float)
        self.gravity = gravity

    def reset(self, measurement, tau_init=None):
        pass

    def step(self, measurement):
        q, v = measurement.signals["q"], measurement.signals["v"]
        u = self.gravity + 400.0 * (self.q_goal - q) - 40.0 * v
        return ControlOutput(u, {"fault": 0.0})


class _Safe:
    def __init__(self, gravity):
        self.gravity = gravity

    def hold(self, signals):
        return self

    def command(self, signals):
        return self.gravity.copy()


@pytest.fixture
def realtime():
    """SCHED_FIFO for the test's loop (as deploy runs it), normal scheduling again after."""
    import os

    from slidingmodes.runtime.realtime import set_realtime

    set_realtime()
    yield
    if hasattr(os, "sched_setscheduler"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def test_franka_adapter_keeps_libfranka_rules(realtime):
    rob = FrankaRobot(gravity=lambda q: GRAVITY, robot=FakeFrankaRobot("fake"),
                      module=fake_pylibfranka)
    ctrl = JointPD(7, 1e-3, np.full(7, 0.2), GRAVITY)
    rt = Runtime(ctrl, rob, RuntimeConfig(1e-3, 0.3, watchdog=0.5), _Safe(GRAVITY),
                 measurements=[("q", 7), ("v", 7)], n_state=14)
    res = rt.run(u_init=GRAVITY)
    fake = rob._robot
    assert res.stop_reason == COMPLETED, res.message
    assert res.safe_reached and fake.stopped
    assert fake.writes > 100  # (a loaded machine loses some cycles; 20 in a row would raise)
    assert res.counters["limited"] > 0  # the PD's first commands were rate limited
    # torques without gravity reached the robot: the final command is the gravity torque
    np.testing.assert_allclose(fake.tau_d, 0.0, rtol=0, atol=1e-9)


def test_franka_adapter_reports_the_libraries_errors():
    rob = FrankaRobot(robot=FakeFrankaRobot("fake"), module=fake_pylibfranka)
    rob.read(0.0)
    with pytest.raises(RobotError, match="torque rate"):
        rob.write(np.full(7, 5.0), 0)  # a 5 N m jump in one cycle


class FakeRTDEControl:
    def __init__(self, host, frequency=500.0):
        self.dt = 1.0 / frequency
        self.sent = []
        self.robot = None
        self.stopped = False

    def initPeriod(self):
        return time.perf_counter()

    def waitPeriod(self, t_start):
        time.sleep(max(0.0, t_start + self.dt - time.perf_counter()))
        self.robot.tick(self.dt)

    def directTorque(self, torques, friction_comp=True):
        if len(torques) != 6:
            return False
        self.sent.append(np.asarray(torques, dtype=float))
        self.robot.tau = np.asarray(torques, dtype=float)
        return True

    def servoStop(self, a=10.0):
        pass

    def stopScript(self):
        self.stopped = True


class FakeRTDEReceive:
    def __init__(self, host, frequency=500.0):
        self.q = np.zeros(6)
        self.dq = np.zeros(6)
        self.tau = np.zeros(6)
        self.t = 100.0

    def tick(self, dt):
        self.dq += dt * self.tau
        self.q += dt * self.dq
        self.t += dt

    def getActualQ(self):
        return list(self.q)

    def getActualQd(self):
        return list(self.dq)

    def getTimestamp(self):
        return self.t


def test_ur_adapter_drives_direct_torque(realtime):
    c, r = FakeRTDEControl("fake"), FakeRTDEReceive("fake")
    c.robot = r
    rob = URRobot(control=c, receive=r, frequency=500.0)
    g = np.zeros(6)
    ctrl = JointPD(6, 2e-3, np.full(6, 0.1), g)
    rt = Runtime(ctrl, rob, RuntimeConfig(2e-3, 0.2, watchdog=0.5), _Safe(g),
                 measurements=[("q", 6), ("v", 6)], n_state=12)
    res = rt.run(u_init=g)
    assert res.stop_reason == COMPLETED, res.message
    assert c.stopped and len(c.sent) >= 95
    steps = np.abs(np.diff(np.array(c.sent), axis=0))
    assert steps.max() <= 1000.0 * 2e-3 * (1 + 1e-9)  # the limiter held on the robot's side
    assert r.q[0] > 0.0
