"""The runtime loop against in-process robots (no sockets, no wall-clock pacing).

The independent check: with an ideal robot (each command applied at once over the next period,
no loss) the runtime's closed loop is the simulator's sampled-data loop, so its samples must
equal the reference simulator's (:func:`slidingmodes.sim.simulate.simulate`) on the same
scenario. The safety semantics (missed cycles, the stop reasons, the rate limit, the stop ramp)
are checked on the commands the robot received.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.experiment.files import resolve_scenario
from slidingmodes.runtime import RateLimiter, RobotState, Runtime, RuntimeConfig
from slidingmodes.runtime.deploy import plan
from slidingmodes.runtime.safety import COMMUNICATION, COMPLETED, CONTROLLER_FAULT, INTERRUPTED
from slidingmodes.sim.simulate import simulate

PZT = {"duration": 0.02}
RTOL, ATOL = 1e-9, 1e-15


class PlantRobot:
    """An ideal robot around an emulated plant: ``read`` applies the last command over one
    period (or holds the previous one) and returns the next state at once."""

    def __init__(self, plant, *, drop=(), interrupt_at=None, wait=False):
        self.plant = plant
        self.seq = 0
        self.cmd = None
        self.written: list[tuple[int, np.ndarray, bool]] = []
        self.applied = plant.u.copy()
        self.drop = set(drop)
        self.interrupt_at = interrupt_at
        self.started = False

    @property
    def n_command(self):
        return self.plant.layout.n_command

    def _state(self):
        p = self.plant
        return RobotState(self.seq, p.t, {k: np.array(v, dtype=float) for k, v in p.meas.items()},
                          p.y.copy(), self.applied.copy())

    def read(self, timeout):
        if not self.started:
            self.started = True
            return self._state()
        if self.interrupt_at is not None and self.seq >= self.interrupt_at:
            self.interrupt_at = None  # Ctrl-C once
            raise KeyboardInterrupt
        u = self.cmd if self.cmd is not None else self.applied
        self.plant.advance(u)
        self.applied = np.array(u, dtype=float)
        self.cmd = None
        self.seq += 1
        if self.seq in self.drop:
            return None
        return self._state()

    def write(self, command, seq, *, final=False):
        self.written.append((seq, np.array(command, dtype=float), final))
        if seq == self.seq:
            self.cmd = np.array(command, dtype=float)

    def close(self):
        pass


def _runtime(dp, robot, **cfg):
    from slidingmodes.engine.step import for_run

    ctrl = for_run(dp.controller)
    config = RuntimeConfig(dp.period, dp.timing.duration, watchdog=1.0, **cfg)
    return ctrl, Runtime(ctrl, robot, config, dp.safe(), measurements=list(dp.layout.measurements),
                         n_state=dp.layout.n_state)


def test_rate_limiter_clips_in_place():
    lim = RateLimiter(1000.0, 1e-3, 3)
    out = np.empty(3)
    ref = np.array([0.0, 1.0, -1.0])
    assert lim.apply(np.array([5.0, 1.5, -1.2]), ref, out)
    assert_allclose(out, [1.0, 1.5, -1.2], rtol=0, atol=1e-12)
    assert not lim.apply(np.array([0.5, 1.0, -1.0]), ref, out)
    with pytest.raises(ValueError, match="rate_limit"):
        RateLimiter(0.0, 1e-3, 1)


def _deployed_and_simulated(dp):
    """The run on an ideal robot (completed, nothing missed) and the simulator's run."""
    from slidingmodes.runtime.deploy import deployed_trajectory

    robot = PlantRobot(dp.plant())
    ctrl, rt = _runtime(dp, robot, rate_limit=1e12)
    res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
    assert res.stop_reason == COMPLETED
    traj = deployed_trajectory(dp, ctrl, res)
    ref = simulate(dp.world, dp.controller, dp.sensors, dp.timing, tau_init=dp.tau_init)
    return traj, ref, res


def test_ideal_robot_reproduces_the_simulator():
    dp = plan(resolve_scenario("pzt-force-limit"), PZT, min_period=0.0)
    traj, ref, res = _deployed_and_simulated(dp)
    assert traj.n == ref.n == 400
    for ch in ("x", "F_e", "u", "sigma_x", "sigma_F", "x_meas", "force_mode"):
        assert_allclose(traj[ch], ref[ch], rtol=RTOL, atol=ATOL, err_msg=ch)
    assert set(ref) <= set(traj)  # every channel of a simulated run, plus the rt_* ones
    assert res.counters["missed"] == 0 and res.counters["clamped"] == 0


def test_missed_cycles_hold_then_stop_with_the_named_reason():
    dp = plan(resolve_scenario("pzt-force-limit"), PZT, min_period=0.0)
    robot = PlantRobot(dp.plant(), drop=range(100, 105))  # 5 lost states: held, run goes on
    _, rt = _runtime(dp, robot)
    res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
    assert res.stop_reason == COMPLETED
    assert res.counters["missed"] == 5 and res.counters["max_consecutive_missed"] == 5
    held = [w for w in robot.written if 100 <= w[0] < 105]
    assert held and all(np.array_equal(w[1], held[0][1]) for w in held)  # held, not extrapolated

    robot = PlantRobot(dp.plant(), drop=range(100, 130))  # 30 lost: stop after 20
    _, rt = _runtime(dp, robot)
    res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
    assert res.stop_reason == COMMUNICATION
    assert res.counters["max_consecutive_missed"] == 20
    assert robot.written[-1][2]  # the last command is marked final


def _max_step(robot):
    cmds = np.array([w[1] for w in robot.written])
    return float(np.max(np.abs(np.diff(cmds, axis=0))))


def test_stops_are_ramps_within_the_rate_limit():
    dp = plan(resolve_scenario("pzt-force-limit"), PZT, min_period=0.0)
    rate = 2e4  # [V/s]: 1 V per 50 us period

    class Faulty(PlantRobot):
        def _state(self):
            st = super()._state()
            if self.seq >= 200:
                st.signals["x"][:] = math.nan  # a sensor fault: the controller reports it
            return st

    for robot, reason in ((Faulty(dp.plant()), CONTROLLER_FAULT),
                          (PlantRobot(dp.plant(), interrupt_at=150), INTERRUPTED)):
        _, rt = _runtime(dp, robot, rate_limit=rate)
        res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
        assert res.stop_reason == reason
        assert res.safe_reached
        assert robot.written[-1][2]
        assert _max_step(robot) <= rate * dp.period * (1 + 1e-9)
        target = dp.safe().command(robot._state().signals if reason == INTERRUPTED else
                                   PlantRobot(dp.plant())._state().signals)
        assert np.all(np.isfinite(target))


def test_elapsed_time_is_measured_and_clamped():
    dp = plan(resolve_scenario("pzt-force-limit"), PZT, min_period=0.0)

    class Slow(PlantRobot):
        def _state(self):
            st = super()._state()
            st.t = self.seq * dp.period * (1.0 if self.seq < 50 else 10.0)  # time stamps jump
            return st

    robot = Slow(dp.plant())
    _, rt = _runtime(dp, robot)
    res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
    t = res.telemetry.column("t")
    dt = np.diff(t)
    assert_allclose(dt[:49], dp.period, rtol=1e-9)
    assert res.counters["clamped"] > 0
    assert dt.max() <= 5 * dp.period * (1 + 1e-9)  # clamped at the default 5 T


def test_emulated_plant_keeps_the_simulators_clock_at_a_contact_onset():
    """The emulated plant's clock is t_k = k T like the simulator's, never a running sum: a
    load cell appearing exactly on a sample instant (t_on = 1150 T) is seen at that sample.
    With t += T the clock read 2.2999999999999 there, the cell was still absent at the sample
    and the deployed record missed its 12.75 N onset (docs/runtime.md)."""
    sets = {"T": 0.002, "substeps": 120, "D": 500, "D_F": 500, "contact_time": 2.3,
            "duration": 2.31}
    dp = plan(resolve_scenario("pzt-force-limit"), sets, min_period=0.0)
    plant = dp.plant()
    for k in range(1, 1151):
        plant.advance(plant.u)
        assert plant.t == k * dp.period
    traj, ref, _ = _deployed_and_simulated(dp)
    assert traj.n == ref.n == 1155
    assert ref["F_e"][1149] == 0.0 and ref["F_e"][1150] > 10.0  # the onset, on the sample
    for ch in ("x", "F_e", "u", "force_mode"):
        assert_allclose(traj[ch], ref[ch], rtol=1e-7, atol=1e-12, err_msg=ch)
