"""The emulated plant: a run's world and sensors advanced one control period at a time.

What the simulator does between two control instants (:func:`slidingmodes.sim.simulate.simulate`
and :func:`slidingmodes.sim.link.simulate_sites`), one period per call: the world integrated with
the command held, the sensors sampling at their ticks (noise, quantization, averaging), and the
measurements the controller reads next. :mod:`.emulator` paces it by the wall clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..sim.sampling import Timing, sensor_schedule
from ..sim.sensors import Sensor, SensorBank
from .protocol import Layout


class EmulatedPlant:
    """A world, its sensors and the command held (module docstring).

    Args:
        world: the run's world (a :class:`~slidingmodes.sim.world.World` or a sites' world
            with ``integrate_ticks``). sensors, timing: the run's. u_init: the command held
            before t = 0. seed: the sensor-noise seed.
    """

    def __init__(self, world: Any, sensors: Sequence[Sensor], timing: Timing,
                 u_init: FloatArray, *, seed: int = 0) -> None:
        self.world = world
        self.sensors = list(sensors)
        self.timing = timing
        self.u_init = np.asarray(u_init, dtype=float).copy()
        self.seed = seed
        self.n_sub, self.due = sensor_schedule(self.sensors, timing)
        self.sites_world = hasattr(world, "integrate_ticks")
        self.reset()
        for _ in range(3):  # first calls build caches (Pinocchio data, MuJoCo): not in a tick
            self.advance(self.u_init)
        self.reset()
        self.layout = Layout(int(world.n_u), tuple((s.label, int(np.asarray(self.meas[s.label])
                                                                  .size)) for s in self.sensors),
                             int(world.n_state))

    def reset(self) -> None:
        """Back to the initial state (a new session)."""
        self.y = np.asarray(self.world.initial_state(), dtype=float)
        self.k = 0  # periods advanced: t = k T, as the simulator's t_k (never a running sum)
        self.t = 0.0
        self.bank = SensorBank(self.sensors, self.seed)
        self.bank.sample(0.0, self.world.sample(0.0, self.y), range(len(self.sensors)))
        self.meas = self.bank.read()
        self.u = self.u_init.copy()

    def measurement_vector(self) -> FloatArray:
        return np.concatenate([np.asarray(self.meas[s.label], dtype=float).reshape(-1)
                               for s in self.sensors])

    def advance(self, u: FloatArray) -> None:
        """One control period with ``u`` held; then ``t``, ``y`` and ``meas`` are the next
        instant's."""
        self.u = np.asarray(u, dtype=float)
        T = self.timing.control_period
        h = self.timing.integration_step
        n_ticks = len(self.due)
        t = self.t
        if self.sites_world:
            states = self.world.integrate_ticks(self.y, t, self.u, h, self.n_sub, n_ticks)
            tick_t = np.asarray(t + h * self.n_sub * np.arange(1, n_ticks + 1), dtype=float)
            rows = self.world.sample_many(tick_t, states)
            for j in range(n_ticks):
                if self.due[j]:
                    self.bank.sample(float(tick_t[j]), rows[j], self.due[j])
            self.y = np.asarray(states[-1], dtype=float).copy()
        else:
            y = self.y
            for j in range(n_ticks):
                tj = t + j * self.n_sub * h
                y = self.world.integrate(y, tj, self.u, h, self.n_sub, compiled=True)
                if self.due[j]:
                    tn = t + (j + 1) * self.n_sub * h
                    self.bank.sample(tn, self.world.sample(tn, y), self.due[j])
            self.y = y
        self.meas = self.bank.read()
        self.k += 1
        self.t = self.k * T
