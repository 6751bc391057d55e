"""The Dask cluster of a sweep: a new local one bound to 127.0.0.1 (worker processes, one
thread each, no dashboard), started in the background (:class:`LocalStart`: its start overlaps
``slidingmodes sweep``'s design checks), or an existing scheduler (``--scheduler``) probed and
connected to."""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from ..errors import ParameterError, SlidingModesError

CONNECT_TIMEOUT = 5.0  # [s] to reach an existing scheduler (the error comes well within 10 s)

#: LocalCluster options that keep every listening socket on 127.0.0.1: TCP on loopback (the
#: in-process transport would put the HTTP servers on every interface), no dashboard, and the
#: scheduler's HTTP server (health, metrics) on a free loopback port instead of 8787
LOOPBACK: dict[str, Any] = {
    "host": "127.0.0.1", "protocol": "tcp", "dashboard_address": None,
    "scheduler_kwargs": {"dashboard": False, "dashboard_address": "127.0.0.1:0"},
}

#: Dask settings of a local cluster's worker processes. Dask starts its workers with
#: MALLOC_TRIM_THRESHOLD_ = 64 KiB (memory handed back to the system at every free); a run allocates
#: and frees some 400 MB of arrays (the trajectory, the metrics' spectra), so every run page-faulted
#: all of it in again: ~220 k page faults and 0.7-0.9 s of system CPU per pzt-force-limit run. With
#: large arrays from the heap (not a fresh mmap each: MALLOC_MMAP_THRESHOLD_, the setting that
#: matters) and the freed memory kept, the next run reuses it (~2 k page faults). Each worker then
#: holds about one run's peak memory.
WORKER_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 2**33,
    "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_": 2**32,
    "distributed.worker.profile.enabled": False,  # its stack sampling every 10 ms
}

#: Dask settings of a local cluster's scheduler (in this process), nannies and workers: their
#: periodic callbacks less often. By default every server checks its event loop every 20 ms and
#: samples its process every 500 ms, and each nanny and worker reads its memory every 100 ms: an
#: idle two-worker cluster cost this process ~60 ms and each worker ~25 ms of CPU per second
#: (docs/performance.md), ~6 % of a core taken from the runs for the whole sweep. None of these
#: callbacks does a run's work; a blocked event loop is still reported (after 3 s, as before).
QUIET_CONFIG: dict[str, Any] = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.deploy.cluster-repr-interval": "10s",
}

class SchedulerError(SlidingModesError, ConnectionError):
    """The Dask scheduler named by ``--scheduler`` cannot be reached or used."""


def scheduler_address(text: str) -> str:
    """``HOST:PORT`` or ``tcp://HOST:PORT`` (also ``tls://``) as a Dask address.

    Raises :class:`ParameterError` for anything else, before any connection is tried."""
    addr = text.strip() if "://" in text else f"tcp://{text.strip()}"
    scheme, _, loc = addr.partition("://")
    host, _, port = loc.rpartition(":")
    if scheme not in ("tcp", "tls") or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ParameterError("--scheduler", text, "a scheduler address tcp://HOST:PORT "
                             "(for example tcp://127.0.0.1:8786)")
    return addr


def probe_scheduler(addr: str, given: str) -> None:
    """Ask the scheduler who it is (Dask's ``identity``), so that a closed port, a server that
    is not a Dask scheduler or a scheduler without workers fails fast and clearly.

    Raises :class:`SchedulerError` within about :data:`CONNECT_TIMEOUT` seconds."""
    import asyncio
    import socket

    from distributed.comm import connect as comm_connect

    host, _, port = addr.partition("://")[2].rpartition(":")
    try:  # a plain TCP connection first: nothing listening and "not Dask" are told apart
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT).close()
        connected = True
    except OSError:
        connected = False

    async def ask() -> Any:
        comm = await comm_connect(addr, timeout=CONNECT_TIMEOUT)
        try:
            await comm.write({"op": "identity"})
            return await asyncio.wait_for(comm.read(), CONNECT_TIMEOUT / 2)
        finally:
            comm.abort()

    try:
        ident = asyncio.run(asyncio.wait_for(ask(), CONNECT_TIMEOUT + 1.0))
    except Exception as e:
        if connected:  # something listens there, and its answer is not Dask's (or none came)
            raise SchedulerError(
                f"'{given}' accepted the connection but did not answer as a Dask scheduler "
                f"within {CONNECT_TIMEOUT / 2:g} s ({type(e).__name__}); is it the "
                "scheduler's address (dask scheduler prints it)?") from None
        raise SchedulerError(
            f"cannot reach the Dask scheduler at '{given}' within {CONNECT_TIMEOUT:g} s "
            f"({type(e).__name__}: {e}); start one (dask scheduler) and its workers, or omit "
            "--scheduler for a local cluster") from None
    if not isinstance(ident, dict) or ident.get("type") != "Scheduler":
        raise SchedulerError(f"'{given}' answered, but not as a Dask scheduler")
    if not ident.get("n_workers"):
        raise SchedulerError(f"the Dask scheduler at '{given}' has no workers: start some "
                             f"(dask worker {addr}) before the sweep")


def check_workers(workers: int, *, local: bool = True) -> None:
    """Refuses a worker count that is not an integer >= 1 or, for a local cluster, more than
    this machine's cores (each local worker is a process with a few hundred MB)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("--workers", workers, "an integer >= 1")
    cores = os.cpu_count() or 1
    if local and workers > cores:
        raise ParameterError("--workers", workers,
                             f"at most {cores}, the cores of this machine (each local worker is "
                             "a process of its own with a few hundred MB; more than the cores "
                             "only share them); for more, --scheduler on a Dask cluster")


@contextlib.contextmanager
def connect(*, workers: int = 2, scheduler: str | None = None,
            processes: bool = True) -> Iterator[Any]:
    """A Dask client: on a new local cluster (127.0.0.1, ``workers`` processes with one thread
    each, no dashboard), or on the existing scheduler at address ``scheduler``.

    Raises:
        ParameterError: ``workers`` < 1, a malformed ``scheduler`` address.
        SchedulerError: the scheduler cannot be reached within :data:`CONNECT_TIMEOUT` seconds,
            is not a Dask scheduler, or has no workers.
    """
    check_workers(workers, local=scheduler is None)
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        addr = scheduler_address(scheduler)
        probe_scheduler(addr, scheduler)
        try:
            client = Client(addr, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except Exception as e:
            raise SchedulerError(
                f"cannot connect a client to the Dask scheduler at '{scheduler}' within "
                f"{CONNECT_TIMEOUT:g} s ({type(e).__name__}: {e})") from None
        try:
            yield client
        finally:
            client.close()
        return
    # a run that kills its worker is retried once on another, then recorded as failed
    with dask.config.set({"distributed.scheduler.allowed-failures": 1, **WORKER_CONFIG,
                          **QUIET_CONFIG}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                               **LOOPBACK, silence_logs=logging.ERROR)
        client = Client(cluster, set_as_default=False)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


#: modules a worker imports for its runs (:func:`execute_run`, the run folder, the metrics),
#: imported by :class:`LocalStart` while the caller still checks the designs: a worker's first
#: task otherwise pays them, after the checks (~1 s of CPU a worker here)
WARM_IMPORTS = ("slidingmodes.runs", "slidingmodes.analysis.health",
                "slidingmodes.experiment.files", "slidingmodes.engine.loop")


def _import_modules(names: tuple[str, ...]) -> None:
    import importlib

    for name in names:
        importlib.import_module(name)


class LocalStart:
    """A local cluster (:func:`connect`) started in a background thread, so that its start (the
    scheduler, the nannies spawning their workers, the workers' imports: 3-8 s here) overlaps
    what the caller does meanwhile (``slidingmodes sweep``: its design checks).

    :meth:`client` waits for the start and returns the client (or raises the start's error);
    :meth:`close` waits for the start, then closes the cluster (once; later calls do nothing):
    call it in a ``finally`` (an interrupt or an error while the cluster starts still closes
    it, with its worker processes)."""

    def __init__(self, workers: int = 2, *, processes: bool = True,
                 imports: tuple[str, ...] = WARM_IMPORTS) -> None:
        import threading

        check_workers(workers)  # bad input: exit 2 before anything starts
        self._ctx: Any = None
        self._client: Any = None
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._start, args=(workers, processes, imports),
                                        name="slidingmodes-cluster-start", daemon=True)
        self._thread.start()

    def _start(self, workers: int, processes: bool, imports: tuple[str, ...]) -> None:
        try:
            ctx = connect(workers=workers, processes=processes)
            self._client = ctx.__enter__()
            self._ctx = ctx
        except BaseException as e:  # handed to the caller by client()
            self._error = e
            return
        if processes and imports:
            # the workers import what a run needs now, not when their first task arrives
            with contextlib.suppress(Exception):
                self._client.run(_import_modules, imports)

    def client(self) -> Any:
        """The started cluster's client (waits for the start)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._client

    def close(self) -> None:
        """Close the cluster (waiting for its start first)."""
        self._thread.join()
        with self._lock:
            ctx, self._ctx = self._ctx, None
        if ctx is not None:
            ctx.__exit__(None, None, None)
