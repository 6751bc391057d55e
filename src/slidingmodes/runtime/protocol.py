"""The emulator's UDP protocol (127.0.0.1 only; little-endian; float64 values).

Both sides build the same scenario, so both know the *layout*: the command size ``n_command``,
the measured signals in the scenario's sensor order with their sizes (``n_meas`` values in all)
and the size of the world's state vector ``n_state``.

===========  =========  ==========================================================================
packet       direction  bytes
===========  =========  ==========================================================================
HELLO        to robot   ``b"SMH1"``, uint32 n_command, uint32 n_meas, uint32 n_state, float64
                        period [s]: opens a session (the robot checks the layout)
STATE        to client  ``b"SMS1"``, uint32 seq, float64 t [s], uint32 delay (periods from a
                        state to the command answering it acting: 0 or 1), n_meas measured
                        values, n_state state values, n_command values of the command in force
                        (the last one the robot took: libfranka's ``tau_J_d``)
COMMAND      to robot   ``b"SMC1"``, uint32 seq (the STATE it answers), uint32 flags (1: final,
                        the session ends and the robot holds this command), n_command values
ERROR        to client  ``b"SME1"``, a UTF-8 message (layout mismatch ...); the session is refused
===========  =========  ==========================================================================

Timing: the robot sends STATE 0 (and repeats it every 0.1 s) until COMMAND 0 arrives; that
starts its clock; STATE k leaves at k T of that clock. With ``delay`` = 1 (default) the COMMAND
answering STATE k must arrive before the tick (k + 1) T and acts over [(k + 1) T, (k + 2) T]
(as on a 1 kHz arm); with ``delay`` = 0 it must arrive in time for the robot to integrate the
period before its next tick (the period less the integration time) and acts over
[k T, (k + 1) T], as the simulator's zero-order hold. A command that misses its deadline is
dropped and the robot holds the last one (a missed cycle).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ..core.types import FloatArray

HELLO = b"SMH1"
STATE = b"SMS1"
COMMAND = b"SMC1"
ERROR = b"SME1"
FINAL = 1

_HELLO = struct.Struct("<4sIIId")
_STATE = struct.Struct("<4sIdI")
_COMMAND = struct.Struct("<4sII")


@dataclass(frozen=True)
class Layout:
    """What both sides agree on: command size, measured signals (label, size) and state size."""

    n_command: int
    measurements: tuple[tuple[str, int], ...]
    n_state: int

    @property
    def n_meas(self) -> int:
        return sum(n for _, n in self.measurements)

    @property
    def state_bytes(self) -> int:
        return _STATE.size + 8 * (self.n_meas + self.n_state + self.n_command)

    @property
    def command_bytes(self) -> int:
        return _COMMAND.size + 8 * self.n_command


def hello(layout: Layout, period: float) -> bytes:
    return _HELLO.pack(HELLO, layout.n_command, layout.n_meas, layout.n_state, period)


def parse_hello(data: bytes) -> tuple[int, int, int, float] | None:
    if len(data) != _HELLO.size or data[:4] != HELLO:
        return None
    _, nc, nm, ns, period = _HELLO.unpack(data)
    return nc, nm, ns, period


def pack_state(seq: int, t: float, meas: FloatArray, state: FloatArray, applied: FloatArray,
               delay: int = 1) -> bytes:
    return (_STATE.pack(STATE, seq & 0xFFFFFFFF, t, delay) + np.ascontiguousarray(meas, "<f8").tobytes()
            + np.ascontiguousarray(state, "<f8").tobytes()
            + np.ascontiguousarray(applied, "<f8").tobytes())


def state_header(buf: bytes | bytearray | memoryview) -> tuple[int, float, int] | None:
    """(seq, t, delay) of a STATE packet, None for anything else."""
    if len(buf) < _STATE.size or bytes(buf[:4]) != STATE:
        return None
    _, seq, t, delay = _STATE.unpack_from(buf)
    return seq, t, delay


def pack_command(seq: int, command: FloatArray, final: bool = False) -> bytes:
    return (_COMMAND.pack(COMMAND, seq & 0xFFFFFFFF, FINAL if final else 0)
            + np.ascontiguousarray(command, "<f8").tobytes())


def parse_command(data: bytes, n_command: int) -> tuple[int, int, FloatArray] | None:
    if len(data) != _COMMAND.size + 8 * n_command or data[:4] != COMMAND:
        return None
    _, seq, flags = _COMMAND.unpack_from(data)
    u = np.frombuffer(data, dtype="<f8", count=n_command, offset=_COMMAND.size).copy()
    return seq, flags, u


def error(message: str) -> bytes:
    return ERROR + message.encode("utf-8")[:1000]


STATE_HEADER = _STATE.size
