"""The emulated robot: a run's world paced by the wall clock, served over UDP on 127.0.0.1.

:class:`Emulator` speaks :mod:`.protocol`: a client opens a session with HELLO (the layout is
checked), the emulator sends STATE 0 until COMMAND 0 arrives, then ticks every control period T
of the wall clock: at tick k it takes the COMMAND answering STATE k - 1 if it arrived before the
tick, else holds the last command (``fresh`` = 0 in the record), sends STATE k and integrates the
world over [k T, (k + 1) T] with that command (:class:`~.plant.EmulatedPlant`). A command thus
acts one period after the state it answers, as on a 1 kHz arm, and the client has the whole
period to answer; the simulator's zero-order hold applies it at once. A final COMMAND,
``idle_timeout`` without any command, or 20 consecutive ticks without a command in time
(libfranka's ``communication_constraints_violation``: an ERROR tells the client) ends the
session; the emulator then holds the last command
until the next session or the end (on hardware the robot's own idle controller or brakes take over).

Injected faults (:class:`Faults`) act on STATE packets: each is lost with probability ``loss``;
``burst`` consecutive ones are lost from the first tick at or after ``burst_at`` [s]; each is sent
``delay`` [s] plus a uniform random ``[0, jitter]`` [s] late. Every tick is recorded
(:meth:`Emulator.record`): time, the command applied and whether it was fresh, the state sent
or lost, and the world's state -- what the robot side can be checked against.
"""

from __future__ import annotations

import gc
import heapq
import math
import select
import socket
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.types import FloatArray
from ..errors import ParameterError
from . import protocol as pr
from .plant import EmulatedPlant

#: how a session ends when the robot went ``max_held`` ticks without a command (libfranka's)
REFLEX = "communication_constraints_violation"


@dataclass(frozen=True)
class Faults:
    """Injected faults on the STATE packets (module docstring); times in [s]."""

    loss: float = 0.0
    burst_at: float | None = None
    burst: int = 0
    delay: float = 0.0
    jitter: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (0.0 <= self.loss < 1.0):
            raise ParameterError("--loss", self.loss, "a probability in [0, 1)")
        if self.burst < 0:
            raise ParameterError("--burst", self.burst, "a count >= 0")
        if self.burst > 0 and self.burst_at is None:
            raise ParameterError("--burst", self.burst, "with --burst-at S")
        if self.burst_at is not None and not (math.isfinite(self.burst_at) and self.burst_at >= 0):
            raise ParameterError("--burst-at", self.burst_at, "a finite time >= 0 [s]")
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ParameterError("--delay", self.delay, "a finite time >= 0 [s]")
        if not (math.isfinite(self.jitter) and self.jitter >= 0):
            raise ParameterError("--jitter", self.jitter, "a finite time >= 0 [s]")
        if self.seed < 0:
            raise ParameterError("--seed", self.seed, "an integer >= 0")


class _Record:
    """Per-tick record in growing chunks (allocated outside the tick when a chunk fills)."""

    def __init__(self, n_u: int, n_state: int, chunk: int = 20000) -> None:
        self.n_u, self.n_state, self.chunk = n_u, n_state, chunk
        self.blocks: list[FloatArray] = []
        self.i = chunk
        self.width = 5 + n_u + n_state

    def add(self, t: float, seq: int, fresh: bool, sent: bool, late: float, u: FloatArray,
            y: FloatArray) -> None:
        if self.i >= self.chunk:
            self.blocks.append(np.full((self.chunk, self.width), np.nan))
            self.i = 0
        row = self.blocks[-1][self.i]
        row[0], row[1], row[2], row[3], row[4] = t, seq, fresh, sent, late
        row[5 : 5 + self.n_u] = u
        row[5 + self.n_u :] = y
        self.i += 1

    def array(self) -> FloatArray:
        if not self.blocks:
            return np.zeros((0, self.width))
        full = [*self.blocks[:-1], self.blocks[-1][:self.i]]
        return np.vstack(full)


class Emulator:
    """The emulated robot server (module docstring).

    Args:
        plant: the world and sensors. port: UDP port on 127.0.0.1 (0: any free one). faults:
            the injected faults. idle_timeout: a session ends after this long without a command
            [s]. delay: periods from a state to the command answering it acting (1: as on a
            1 kHz arm; 0: as the simulator's zero-order hold, the client's deadline then being
            the period less the world's integration time).
    """

    def __init__(self, plant: EmulatedPlant, port: int, faults: Faults | None = None, *,
                 idle_timeout: float = 1.0, delay: int = 1) -> None:
        if delay not in (0, 1):
            raise ParameterError("--command-delay", delay, "0 or 1 [periods]")
        self.delay = delay
        self.max_held = 20
        self._held_run = 0
        self.plant = plant
        self.faults = faults or Faults()
        self.idle_timeout = idle_timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.port = int(self.sock.getsockname()[1])
        self.layout = plant.layout
        self.rec = _Record(self.layout.n_command, self.layout.n_state)
        self.counters: dict[str, Any] = {"sessions": 0, "ticks": 0, "fresh": 0, "held": 0,
                                         "states_lost": 0, "overruns": 0, "end": ""}
        self._rng = np.random.default_rng([int(self.faults.seed), 7919])
        self._pending: list[tuple[float, int, bytes]] = []
        self._client: Any = None
        self._stop = False
        self._last_cmd_time = 0.0
        self._sent_at = 0.0
        self._answer = math.nan

    # ------------------------------------------------------------------------------------
    @property
    def client(self) -> str:
        """The client's address, ``host:port`` ("" before a session)."""
        return "" if self._client is None else f"{self._client[0]}:{self._client[1]}"

    def stop(self) -> None:
        self._stop = True

    def close(self) -> None:
        self.sock.close()

    def _recv(self, timeout: float) -> tuple[bytes, Any] | None:
        try:
            return self.sock.recvfrom(65536)
        except BlockingIOError:
            pass
        if timeout <= 0:
            return None
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return None
        try:
            return self.sock.recvfrom(65536)
        except BlockingIOError:
            return None

    def _sendto(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self._client)
        except OSError:
            pass  # the client went away: its packets stop, the idle timeout ends the session

    def _flush(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, _, data = heapq.heappop(self._pending)
            self._sendto(data)

    def _send_state(self, seq: int, now: float) -> bool:
        f = self.faults
        p = self.plant
        lost = bool(f.loss > 0 and self._rng.random() < f.loss)
        T = p.timing.control_period
        if f.burst_at is not None and f.burst > 0:
            k0 = math.ceil(f.burst_at / T - 1e-9)
            lost = lost or (k0 <= seq < k0 + f.burst)
        if lost:
            self.counters["states_lost"] += 1
            return False
        data = pr.pack_state(seq, p.t, p.measurement_vector(), p.y, p.u, self.delay)
        lag = f.delay + (self._rng.uniform(0.0, f.jitter) if f.jitter > 0 else 0.0)
        if lag <= 0:
            self._sendto(data)
        else:
            heapq.heappush(self._pending, (now + lag, seq, data))
        return True

    # ------------------------------------------------------------------------------------
    def wait_session(self, timeout: float | None = None) -> bool:
        """Wait for a valid HELLO (refusing others with ERROR); True when a session opens."""
        t_end = None if timeout is None else time.perf_counter() + timeout
        lay = self.layout
        T = self.plant.timing.control_period
        while not self._stop and (t_end is None or time.perf_counter() < t_end):
            got = self._recv(0.1)
            if got is None:
                continue
            data, addr = got
            h = pr.parse_hello(data)
            if h is None:
                continue
            if h[:3] != (lay.n_command, lay.n_meas, lay.n_state) or abs(h[3] - T) > 1e-12:
                self.sock.sendto(pr.error(
                    f"layout mismatch: this emulator has n_command={lay.n_command}, "
                    f"n_meas={lay.n_meas}, n_state={lay.n_state}, period={T:g} s; the client "
                    f"sent {h[0]}, {h[1]}, {h[2]}, {h[3]:g} s (same scenario and --set on both "
                    "sides?)"), addr)
                continue
            self._client = addr
            return True
        return False

    def run_session(self, max_duration: float | None = None) -> str:
        """One session (module docstring); returns why it ended. The garbage collector is
        collected, frozen and disabled for the session."""
        gc.collect()
        gc.freeze()
        enabled = gc.isenabled()
        gc.disable()
        try:
            return self._session(max_duration)
        finally:
            if enabled:
                gc.enable()
            gc.unfreeze()

    def _session(self, max_duration: float | None) -> str:
        p = self.plant
        p.reset()
        self._held_run = 0
        self.counters["sessions"] += 1
        self._pending.clear()
        n_u = self.layout.n_command
        # STATE 0 until COMMAND 0 (the clock starts with it)
        cmd = None
        t_try = 0.0
        t_give_up = time.perf_counter() + 10.0
        while cmd is None:
            if self._stop:
                return "stopped"
            now = time.perf_counter()
            if now > t_give_up:
                return "no first command"
            if now >= t_try:
                self._sendto(pr.pack_state(0, 0.0, p.measurement_vector(), p.y, p.u, self.delay))
                t_try = now + 0.1
            got = self._recv(0.02)
            if got is not None and got[1] == self._client:
                c = pr.parse_command(got[0], n_u)
                if c is not None and c[0] == 0:
                    cmd = c
        if self.delay == 0:
            return self._ticks_now(time.perf_counter(), cmd, max_duration)
        return self._ticks(time.perf_counter(), cmd, max_duration)

    def _ticks_now(self, t0: float, first: tuple[int, int, FloatArray],
                   max_duration: float | None) -> str:
        """``delay`` = 0: the COMMAND answering STATE k acts over [k T, (k + 1) T]; it is accepted
        until t0 + (k + 1) T less the world's integration time (a running maximum), then the
        period is integrated and STATE k + 1 leaves at its tick."""
        p = self.plant
        T = p.timing.control_period
        self._last_cmd_time = t0
        self._sent_at = t0
        self._answer = math.nan
        cm: tuple[int, int, FloatArray] | None = first
        final = bool(first[1] & pr.FINAL)
        sent = True
        a_est = 0.0
        k = 0
        while True:
            answer = self._answer if cm is not None and cm is not first else math.nan
            if cm is not None:
                p.u = np.asarray(cm[2], dtype=float)
            self._row(k, cm is not None, sent, p.u, answer)
            if final:
                return "final command"
            if k > 0 and self._reflex(cm is not None):
                return REFLEX
            ta = time.perf_counter()
            p.advance(p.u)
            a_est = max(0.999 * a_est, time.perf_counter() - ta)
            k += 1
            end = self._end_reason(max_duration)
            if end is not None:
                return end
            _, fin = self._wait(t0 + k * T, -1)
            now = time.perf_counter()
            t0 = self._slip(t0, k, now)
            self._sent_at = now
            self._answer = math.nan
            sent = self._send_state(k, now)
            cm, fin2 = self._wait(t0 + (k + 1) * T - min(a_est, 0.8 * T), k)
            final = final or fin or fin2

    def _end_reason(self, max_duration: float | None) -> str | None:
        """Why the session ends after a tick (stop asked, duration reached, client silent
        for ``idle_timeout``), or None."""
        if self._stop:
            return "stopped"
        if max_duration is not None and (
                self.plant.t >= max_duration - 0.5 * self.plant.timing.control_period):
            return "duration"
        if time.perf_counter() - self._last_cmd_time > self.idle_timeout:
            return "client silent"
        return None

    def _slip(self, t0: float, k: int, now: float) -> float:
        """The emulator's clock origin after tick k: when it fell behind by more than half a
        period it slips (``overruns``), so robot time stays k T."""
        T = self.plant.timing.control_period
        if now > t0 + k * T + 0.5 * T:
            self.counters["overruns"] += 1
            return now - k * T
        return t0

    def _reflex(self, fresh: bool) -> bool:
        """libfranka's rule on the robot side: after ``max_held`` consecutive ticks without a
        fresh command the robot stops the session (ERROR to the client) and holds."""
        self._held_run = 0 if fresh else self._held_run + 1
        if self._held_run < self.max_held:
            return False
        self._sendto(pr.error(f"{REFLEX}: {self._held_run} consecutive ticks without a command "
                              "in time; the robot holds the last one"))
        return True

    def _row(self, seq: int, fresh: bool, sent: bool, u: FloatArray, answer: float) -> None:
        c = self.counters
        c["ticks"] += 1
        c["fresh" if fresh else "held"] += 1
        self.rec.add(seq * self.plant.timing.control_period, seq, fresh, sent, answer, u,
                     self.plant.y)

    def _wait(self, until: float, want: int) -> tuple[tuple[int, int, FloatArray] | None, bool]:
        """Receive until ``until``: (the COMMAND answering STATE ``want`` if it came, whether a
        final command came); delayed states go out when due."""
        n_u = self.layout.n_command
        final = False
        found = None
        while True:
            now = time.perf_counter()
            self._flush(now)
            # past the tick, what is already in the socket still counts (it came before the
            # emulator looked: e.g. while it integrated)
            wake = until if not self._pending else min(until, self._pending[0][0])
            got = self._recv(max(0.0, wake - now))
            if got is None and now >= until:
                return found, final
            if got is None or got[1] != self._client:
                continue
            cm = pr.parse_command(got[0], n_u)
            if cm is None:
                continue
            self._last_cmd_time = time.perf_counter()
            final = final or bool(cm[1] & pr.FINAL)
            if cm[0] == want:
                found = cm
                self._answer = self._last_cmd_time - self._sent_at

    def _ticks(self, t0: float, first: tuple[int, int, FloatArray], max_duration: float | None
               ) -> str:
        """The clock starts when COMMAND 0 arrives (t0). Over [k T, (k + 1) T] the robot applies
        the COMMAND answering STATE k - 1 if it arrived before the tick k T, else it holds the
        last one (one period from state to applied command, as on a 1 kHz arm); STATE k leaves
        at t0 + k T and reports that command as applied. When the emulator itself falls behind
        by more than half a period its clock slips (``overruns``): robot time stays k T."""
        p = self.plant
        T = p.timing.control_period
        self._last_cmd_time = t0
        self._sent_at = t0
        self._answer = math.nan
        self._row(0, True, True, p.u, math.nan)  # over [0, T]: the command held before t = 0
        p.advance(p.u)
        pending: tuple[int, int, FloatArray] | None = first
        final = bool(first[1] & pr.FINAL)
        k = 1
        while True:
            cm, fin = self._wait(t0 + k * T, k - 1)
            cm = cm if cm is not None else pending
            pending = None
            final = final or fin
            now = time.perf_counter()
            t0 = self._slip(t0, k, now)
            answer = self._answer if cm is not None and cm is not first else math.nan
            applied = cm[2] if cm is not None else p.u
            p.u = np.asarray(applied, dtype=float)
            self._sent_at = now
            self._answer = math.nan
            sent = self._send_state(k, now)
            self._row(k, cm is not None, sent, p.u, answer)
            if final:
                return "final command"
            if self._reflex(cm is not None):
                return REFLEX
            p.advance(p.u)
            k += 1
            end = self._end_reason(max_duration)
            if end is not None:
                return end

    # ------------------------------------------------------------------------------------
    def record(self) -> dict[str, FloatArray]:
        """Columns of the record, one row per tick k: t = k T [s], seq, fresh (1: the command
        answering STATE k, 0: the last one held), sent (1: STATE k was sent, 0: lost), answer
        (wall time from sending STATE k to its command's arrival [s]), u_<i> (the command
        applied over [k T, (k + 1) T]) and y_<i> (the world's state at k T)."""
        a = self.rec.array()
        out = {"t": a[:, 0], "seq": a[:, 1], "fresh": a[:, 2], "sent": a[:, 3],
               "answer": a[:, 4]}
        n_u = self.layout.n_command
        for i in range(n_u):
            out[f"u_{i}"] = a[:, 5 + i]
        for i in range(self.layout.n_state):
            out[f"y_{i}"] = a[:, 5 + n_u + i]
        return out
