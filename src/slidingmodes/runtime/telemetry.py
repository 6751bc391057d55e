"""Telemetry: a preallocated ring buffer filled in the loop, read out after it.

Each cycle writes one row of fixed columns (timing, flags) and five blocks (the command written,
the command the rate limiter started from, the robot's state vector, the measurements, the
controller's channels) into arrays allocated
before the loop. When more cycles run than the buffer holds, the oldest rows are overwritten
(``dropped`` counts them); :meth:`Telemetry.rows` returns the kept rows in time order.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..core.types import FloatArray

#: the fixed columns of every row, in order, with their units and meanings
COLUMNS = {
    "t": ("s", "controller time (the measured elapsed time, clamped, summed)"),
    "robot_t": ("s", "the robot's time stamp of the state"),
    "seq": ("1", "the robot's sequence number of the state"),
    "period": ("s", "wall time between this state's arrival and the previous one's (first: T)"),
    "compute": ("s", "wall time from the state's arrival to the command's write"),
    "missed": ("1", "states lost just before this one (sequence gap)"),
    "late": ("1", "1 when the command was written more than one period after the state arrived"),
    "clamped": ("1", "1 when the measured elapsed time was clamped"),
    "limited": ("1", "1 when the rate limiter changed the command"),
    "phase": ("1", "0 control, 1 the stop ramp to the safe command"),
}


class Telemetry:
    """The ring buffer (module docstring).

    Args:
        capacity: rows kept. n_command, n_state: sizes of the command and the state vector.
        measurements: (label, size) of each measured signal, in order. channels: the controller
            channel names, in the order of :meth:`record`'s ``channels`` argument.
    """

    def __init__(self, capacity: int, n_command: int, n_state: int,
                 measurements: Sequence[tuple[str, int]], channels: Sequence[str]) -> None:
        self.capacity = max(1, int(capacity))
        self.measurements = list(measurements)
        self.channels = list(channels)
        self.n_meas = sum(n for _, n in self.measurements)
        self.fixed = np.zeros((self.capacity, len(COLUMNS)))
        self.command = np.zeros((self.capacity, n_command))
        self.reference = np.zeros((self.capacity, n_command))
        self.state = np.zeros((self.capacity, n_state))
        # zero-filled (mapped lazily by the system: no pause to allocate); rows not written are
        # never read
        self.meas = np.zeros((self.capacity, self.n_meas))
        self.values = np.zeros((self.capacity, len(self.channels)))
        self._offsets = []
        o = 0
        for label, n in self.measurements:
            self._offsets.append((label, o, o + n))
            o += n
        self.count = 0

    @property
    def dropped(self) -> int:
        return max(0, self.count - self.capacity)

    def next_row(self) -> int:
        """The row the next cycle fills (advances the ring)."""
        i = self.count % self.capacity
        self.count += 1
        return i

    def record(self, i: int, fixed: Sequence[float], command: FloatArray, reference: FloatArray,
               state: FloatArray, signals: dict[str, FloatArray], channels: FloatArray | None
               ) -> None:
        """Fill row ``i`` (no allocation beyond what numpy's item assignment does):
        ``command`` written, ``reference`` the command the rate limiter started from."""
        self.fixed[i] = fixed
        self.command[i] = command
        self.reference[i] = reference
        if state.size == self.state.shape[1]:
            self.state[i] = state
        meas = self.meas[i]
        for label, a, b in self._offsets:
            val = signals.get(label)
            if val is not None:
                meas[a:b] = val
        if channels is not None:
            self.values[i, : channels.size] = channels

    def rows(self) -> slice | NDArray[np.intp]:
        """Indices of the kept rows in time order."""
        if self.count <= self.capacity:
            return slice(0, self.count)
        start = self.count % self.capacity
        return np.concatenate([np.arange(start, self.capacity), np.arange(0, start)])

    def column(self, name: str) -> FloatArray:
        j = list(COLUMNS).index(name)
        return np.asarray(self.fixed[self.rows(), j])

    def measurement(self, label: str) -> FloatArray:
        """The kept rows of one measured signal, (rows, size)."""
        for lb, a, b in self._offsets:
            if lb == label:
                return np.asarray(self.meas[self.rows(), a:b])
        raise KeyError(label)
