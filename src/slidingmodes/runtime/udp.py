"""The client side of the emulator's protocol (:mod:`.protocol`): a :class:`~.robot.Robot`.

``udp://127.0.0.1:PORT`` only: the protocol has no authentication, so it stays on the loopback
interface (:func:`parse_robot_url` refuses anything else).
"""

from __future__ import annotations

import math
import select
import socket
from urllib.parse import urlparse

import numpy as np

from ..core.types import FloatArray
from ..errors import ParameterError
from . import protocol as pr
from .robot import RobotError, RobotState

LOOPBACK = ("127.0.0.1", "localhost")


def parse_robot_url(url: str) -> tuple[str, int]:
    """(host, port) of ``udp://127.0.0.1:PORT``; a ParameterError for anything else."""
    u = urlparse(url)
    try:
        port = u.port
    except ValueError:  # urlparse's own check: not a number, or beyond 65535
        port = None
    if u.scheme != "udp" or u.hostname not in LOOPBACK or port is None or not 0 < port:
        raise ParameterError("--robot", url, "udp://127.0.0.1:PORT with PORT in 1..65535 (the "
                             "emulator's protocol is loopback only)")
    return "127.0.0.1", int(port)


class UdpRobot:
    """The emulator seen as a robot (``read`` blocks until the next STATE; module docstring).

    Args:
        host, port: the emulator's address. layout: the scenario's layout. period: T [s].
    """

    delay_periods = 1  # the emulator says (STATE's delay field): 1 by default

    def __init__(self, host: str, port: int, layout: pr.Layout, period: float) -> None:
        if host not in LOOPBACK:
            raise ParameterError("host", host, "127.0.0.1")
        self.layout = layout
        self.period = period
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.connect(("127.0.0.1", port))
        self._sock.setblocking(False)
        self._buf = bytearray(max(65536, layout.state_bytes + 64))
        self._view = memoryview(self._buf)
        nm, ns = layout.n_meas, layout.n_state
        self._offsets = []
        o = 0
        for label, n in layout.measurements:
            self._offsets.append((label, o, o + n))
            o += n
        self._slices = (nm, nm + ns, nm + ns + layout.n_command)
        self._hello = pr.hello(layout, period)
        self._started = False
        self.received = 0
        self.sent = 0

    @property
    def n_command(self) -> int:
        return self.layout.n_command

    def _send(self, data: bytes) -> None:
        try:
            self._sock.send(data)
            self.sent += 1
        except ConnectionRefusedError:
            raise RobotError(self._gone()) from None
        except OSError as e:
            raise RobotError(f"sending to the emulator failed: {e}") from None

    def _recv(self, timeout: float) -> int:
        """Bytes of one packet received within ``timeout`` (0: none)."""
        try:
            return self._sock.recv_into(self._buf)
        except BlockingIOError:
            pass
        except ConnectionRefusedError:
            raise RobotError(self._gone()) from None
        if timeout <= 0:
            return 0
        r, _, _ = select.select([self._sock], [], [], timeout)
        if not r:
            return 0
        try:
            return self._sock.recv_into(self._buf)
        except BlockingIOError:
            return 0
        except ConnectionRefusedError:
            raise RobotError(self._gone()) from None

    def _gone(self) -> str:
        """Why the emulator is gone: its last ERROR if one is still queued, else refused."""
        for _ in range(64):
            try:
                n = self._sock.recv_into(self._buf)
            except OSError:
                break
            if n >= 4 and bytes(self._view[:4]) == pr.ERROR:
                return "the emulator stopped: " + bytes(self._view[4:n]).decode("utf-8",
                                                                                 "replace")
        return ("the emulator is not running on that port (connection refused: is "
                "`slidingmodes robot-sim` running there?)")

    def read(self, timeout: float) -> RobotState | None:
        if not self._started:
            return self._first(timeout)
        n = self._recv(timeout)
        newest = None
        while n:
            if bytes(self._view[:4]) == pr.ERROR:
                raise RobotError("the emulator stopped: "
                                 + bytes(self._view[4:n]).decode("utf-8", "replace"))
            st = self._parse(n)
            if st is not None and (newest is None or st.seq > newest.seq):
                newest = st
            n = self._recv(0.0)  # drain: only the newest state is of use
        return newest

    def _first(self, timeout: float) -> RobotState | None:
        """Open the session (HELLO, repeated every 0.2 s while the emulator is not yet
        listening or silent) and wait for STATE 0."""
        import time

        t_end = time.perf_counter() + timeout
        refused: RobotError | None = None
        while time.perf_counter() < t_end:
            t_try = min(t_end, time.perf_counter() + 0.2)
            try:
                self._send(self._hello)
            except RobotError as e:  # not listening yet: try again until the timeout
                refused = e
                time.sleep(max(0.0, t_try - time.perf_counter()))
                continue
            while time.perf_counter() < t_try:
                try:
                    n = self._recv(max(0.0, t_try - time.perf_counter()))
                except RobotError as e:
                    refused = e
                    break
                if not n:
                    continue
                if bytes(self._view[:4]) == pr.ERROR:
                    raise RobotError("the emulator refused the session: "
                                     + bytes(self._view[4:n]).decode("utf-8", "replace"))
                st = self._parse(n)
                if st is not None:
                    self._started = True
                    return st
        if refused is not None:
            raise refused
        return None

    def _parse(self, n: int) -> RobotState | None:
        if n != self.layout.state_bytes:
            return None
        head = pr.state_header(self._view[:n])
        if head is None:
            return None
        seq, t, delay = head
        self.delay_periods = int(delay)
        vals = np.frombuffer(self._buf, dtype="<f8", count=self._slices[2],
                             offset=pr.STATE_HEADER)
        self.received += 1
        a, b, c = self._slices
        signals = {label: vals[i:j].copy() for label, i, j in self._offsets}
        return RobotState(seq, t if math.isfinite(t) else math.nan, signals, vals[a:b].copy(),
                          vals[b:c].copy())

    def write(self, command: FloatArray, seq: int, *, final: bool = False) -> None:
        self._send(pr.pack_command(seq, command, final))

    def close(self) -> None:
        self._sock.close()
