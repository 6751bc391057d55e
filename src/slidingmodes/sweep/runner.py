"""Running a sweep plan on Dask distributed.

By default a :class:`distributed.LocalCluster` bound to 127.0.0.1 (worker processes, one thread
each, no dashboard); with ``scheduler`` an existing cluster. Workers run a scenario and write its
run folder into a private temporary folder, and send the files back: the client writes every run
folder (so workers need no shared file system) as each run completes, the completion marker last.
A run that raises is recorded as failed with its error and traceback; a worker that dies is
recorded the same way; neither stops the other runs.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..experiment.scenario import Scenario
from . import store
from .cluster import LOOPBACK, SchedulerError, connect
from .plan import PlannedRun, SweepPlan, build_plan

if TYPE_CHECKING:
    from .cluster import LocalStart

__all__ = ["LOOPBACK", "SchedulerError", "connect", "execute_run", "execute_runs", "run_sweep"]

ProgressFn = Callable[[int, int, int], None]  # (done, failed, left), counted over the whole plan


#: prefix of the temporary folder in which a worker writes a run (``<prefix><pid>-<random>``)
TEMP_PREFIX = "slidingmodes-run-"


def _pid_alive(pid: int) -> bool:

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temp_folders(base: str | Path | None = None) -> int:
    """Remove the temporary run folders of worker processes that no longer exist (a worker
    killed while writing a run cannot remove its own); returns how many were removed."""
    import shutil
    import tempfile

    removed = 0
    for d in Path(base or tempfile.gettempdir()).glob(f"{TEMP_PREFIX}*-*"):
        pid_text = d.name[len(TEMP_PREFIX):].split("-", 1)[0]
        if d.is_dir() and pid_text.isdigit() and not _pid_alive(int(pid_text)):
            shutil.rmtree(d, ignore_errors=True)
            removed += 1
    return removed


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def execute_run(scenario: Scenario, overrides: dict[str, Any], figures: bool,
                trajectory: bool, *, clean: bool = True) -> dict[str, Any]:
    """Run one combination (on a worker) and return its run folder as bytes plus its status.

    Returns a dict with ``status`` ("ok" | "failed"), ``error`` (one line, "" when ok),
    ``traceback``, ``warnings`` (distinct warning messages, at most 10), ``n_warnings``,
    ``started``/``finished`` (UTC ISO), ``wall_time_s``, ``cpu_time_s`` (the worker process's
    CPU time for this run: on a shared machine the figure that compares), ``host``, ``pid`` and
    ``files``
    (file name -> bytes of the run folder written by :func:`slidingmodes.runs.write_run`).
    ``clean``: first remove the temporary folders that dead workers left
    (:func:`remove_stale_temp_folders`; :func:`execute_runs` does it once for its batch)."""
    import socket
    import tempfile
    import traceback
    import warnings

    from ..analysis.health import run_failure
    from ..runs import write_run

    started, t0, c0 = _now(), time.perf_counter(), time.process_time()
    if clean:
        remove_stale_temp_folders()
    files: dict[str, bytes] = {}
    status, error, tb = "ok", "", ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = scenario.run(overrides)
            failure = run_failure(result)
            if failure is not None:
                status, error = "failed", failure
            with tempfile.TemporaryDirectory(prefix=f"{TEMP_PREFIX}{os.getpid()}-") as tmp:
                write_run(scenario, result, Path(tmp), figures=figures, trajectory=trajectory,
                          report=True, failure=failure)
                files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir())
                         if p.is_file()}
        except Exception as e:
            status, error, tb = "failed", f"{type(e).__name__}: {e}", traceback.format_exc()
            files = {}
    messages = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    return {
        "status": status,
        "error": error,
        "traceback": tb,
        "warnings": messages[:10],
        "n_warnings": len(caught),
        "started": started,
        "finished": _now(),
        "wall_time_s": time.perf_counter() - t0,
        "cpu_time_s": time.process_time() - c0,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "files": files,
    }


def execute_runs(scenario: Scenario, batch: list[dict[str, Any]], figures: bool,
                 trajectory: bool) -> list[dict[str, Any]]:
    """:func:`execute_run` for each overrides of ``batch`` in turn (one Dask task for several
    runs of a long sweep: :func:`batch_size`); their outcomes in the same order."""
    remove_stale_temp_folders()
    return [execute_run(scenario, o, figures, trajectory, clean=False) for o in batch]


#: runs in one Dask task at most. A task costs the client, the scheduler and the worker some
#: milliseconds of CPU (its messages, the scenario sent with it and unpickled, the bookkeeping),
#: which a batch shares (docs/performance.md: 300 runs of 10 ms took 32 s of CPU one a task,
#: 18-19 s in batches). Small enough that the last batches still spread over the workers and
#: that a restart after an interruption repeats little.
MAX_BATCH = 8
#: batches per worker at least (the plan is split finer when it is short)
BATCHES_PER_WORKER = 4


def batch_size(pending: int, workers: int) -> int:
    """Runs per task for ``pending`` runs on ``workers`` worker threads: :data:`MAX_BATCH` at
    most, and at least :data:`BATCHES_PER_WORKER` tasks per worker (one run a task for a short
    plan)."""
    return max(1, min(MAX_BATCH, pending // max(1, BATCHES_PER_WORKER * workers)))


def batches(todo: list[PlannedRun], workers: int) -> list[list[PlannedRun]]:
    """``todo`` cut into tasks of :func:`batch_size` runs, in order, except the last
    ``workers`` batches' worth of runs, one run a task: the tasks run in about the order
    submitted, so the workers end within about one run of each other instead of one waiting for
    the other's last batch (up to :data:`MAX_BATCH` runs, ~3.6 s of one core for 8 seeds of
    ``pzt-force-limit``)."""
    size = batch_size(len(todo), workers)
    tail = max(0, len(todo) - size * max(1, workers))
    head = [todo[i:min(i + size, tail)] for i in range(0, tail, size)]
    return head + [[r] for r in todo[tail:]]


def _lost(run: PlannedRun, exc: BaseException) -> dict[str, Any]:
    """The outcome of a run whose worker died or whose result could not be fetched."""
    return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "traceback": "",
            "warnings": [], "n_warnings": 0, "started": "", "finished": _now(),
            "wall_time_s": float("nan"), "cpu_time_s": float("nan"), "host": "", "pid": -1,
            "files": {}}


@dataclass
class SweepSummary:
    """What a sweep did.

    Attributes:
        total: runs in the plan. skipped: done before this call (their markers existed).
        done: finished in this call without error. failed: failed in this call.
        failed_total: runs of the plan recorded as failed (this call or earlier).
        results: the results table path. figures: the metric figures. wall_time: seconds.
    """

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    failed_total: int = 0
    results: Path | None = None
    figures: list[Path] = field(default_factory=list)
    wall_time: float = 0.0


def run_sweep(
    plan: SweepPlan,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    client: Any = None,
    figures: bool = False,
    trajectories: bool = False,
    retry_failed: bool = False,
    extend: bool = False,
    metric_figures: bool = True,
    processes: bool = True,
    progress: ProgressFn | None = None,
    started: LocalStart | None = None,
) -> SweepSummary:
    """Run every planned run not yet done, writing each run folder as it completes.

    Args:
        plan: the validated plan (:func:`.plan.build_plan`).
        out: the sweep folder (created; a folder of the same sweep is resumed).
        workers: local worker processes (ignored with ``scheduler`` or ``client``).
        scheduler: address of an existing Dask scheduler (``tcp://host:port``).
        client: an existing ``distributed.Client`` to use as it is (benchmarks, tests).
        figures: draw each run's figures. trajectories: keep each run's trajectory.parquet.
        retry_failed: run again the runs recorded as failed (by default they count as done).
        extend: add this plan's new grid values and seeds to the plan stored in ``out``
            (:func:`.store.merged_grid`); without it another plan is refused.
        metric_figures: draw one figure per metric when the table is written.
        processes: local cluster of processes (True) or of threads in this process (tests).
        progress: called with (done, failed, left) at the start and after each run.
        started: a local cluster already starting (:class:`~.cluster.LocalStart`) to run on
            instead of a new one (``workers`` and ``processes`` are then its own); this call
            closes it.

    Returns the :class:`SweepSummary`; the table is ``out/results.parquet``.
    """

    out = Path(out)
    t0 = time.perf_counter()
    if extend:
        grid, seeds = store.merged_grid(out, plan.grid, plan.fixed, plan.seeds)
        plan = build_plan(plan.scenario, grid, fixed=plan.fixed, seeds=seeds,
                          scenario_ref=plan.scenario_ref, vary=plan.vary)
    local = client is None and scheduler is None
    try:
        store.check(out, plan, extended=extend)  # before connecting: a wrong folder fails fast
        todo, _, _ = _pending(plan, out, retry_failed)
        if todo and local and started is None:
            from .cluster import LocalStart

            started = LocalStart(workers, processes=processes)
        ctx: Any = contextlib.nullcontext(client)
        if todo and started is not None:
            ctx = contextlib.nullcontext(started.client())
        elif todo and client is None:
            ctx = connect(workers=workers, scheduler=scheduler, processes=processes)
        with ctx as cl:  # a scheduler that cannot be reached fails here, nothing written yet
            with store.locked(out):
                store.check(out, plan, extended=extend)  # again under the lock
                summary = _run_locked(cl, plan, out, figures, trajectories, retry_failed,
                                      extend, metric_figures, progress)
    finally:
        if started is not None:
            started.close()
    if local:  # a local cluster: its workers are gone
        remove_stale_temp_folders()
    summary.wall_time = time.perf_counter() - t0
    return summary


def has_pending(plan: SweepPlan, out: str | Path, *, retry_failed: bool = False,
                extend: bool = False) -> bool:
    """Whether :func:`run_sweep` with these arguments has runs to do (False too when it would
    refuse the folder: it says why itself, before any cluster is used)."""
    out = Path(out)
    try:
        if extend:
            grid, seeds = store.merged_grid(out, plan.grid, plan.fixed, plan.seeds)
            plan = build_plan(plan.scenario, grid, fixed=plan.fixed, seeds=seeds,
                              scenario_ref=plan.scenario_ref, vary=plan.vary)
        store.check(out, plan, extended=extend)
    except Exception:
        return False
    return bool(_pending(plan, out, retry_failed)[0])


def _pending(plan: SweepPlan, out: Path,
             retry_failed: bool) -> tuple[list[PlannedRun], int, int]:
    """The runs still to do, the runs done before (skipped) and how many of those failed."""
    todo: list[PlannedRun] = []
    skipped = prior_failed = 0
    for r in plan.runs:
        m = store.read_marker(store.run_dir(out, r.run_id))
        if m is None or (retry_failed and m["status"] == "failed"):
            todo.append(r)
        else:
            skipped += 1
            prior_failed += m["status"] == "failed"
    return todo, skipped, prior_failed


def _run_locked(client: Any, plan: SweepPlan, out: Path, figures: bool, trajectories: bool,
                retry_failed: bool, extend: bool, metric_figures: bool,
                progress: ProgressFn | None) -> SweepSummary:
    """Run the pending runs of ``plan`` (the folder's lock held) and write the table."""
    from .report import write_sweep_report
    from .results import write_results

    todo, skipped, prior_failed = _pending(plan, out, retry_failed)  # under the lock
    summary = SweepSummary(total=len(plan.runs), skipped=skipped)

    def report() -> None:
        if progress is not None:
            ok_total = summary.skipped - prior_failed + summary.done
            progress(ok_total, prior_failed + summary.failed, len(todo) - summary.done
                     - summary.failed)

    store.prepare(out, plan, extended=extend)
    report()
    try:
        if todo and client is not None:  # (None: nothing was pending before the lock)
            _execute(client, plan, todo, out, figures, trajectories, summary, report)
    finally:
        summary.failed_total = prior_failed + summary.failed
        summary.results, summary.figures = write_results(plan, out, figures=metric_figures)
        write_sweep_report(out)
    return summary


def _execute(client: Any, plan: SweepPlan, todo: list[PlannedRun], out: Path, figures: bool,
             trajectories: bool, summary: SweepSummary, report: Callable[[], None]) -> None:
    """Submit the pending runs in batches (:func:`batch_size`) and write each run folder as its
    batch completes.

    A task whose worker died (the scheduler has already retried it once) may not hold the run
    that killed it: the tasks queued on a worker die with it. Its runs are therefore run again
    after the rest, one at a time with nothing else in flight, so that only a run that kills its
    worker on its own is recorded as failed."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    workers = sum(client.nthreads().values()) or 1
    # the scenario travels with each task (a batch shares it): scattered to the workers once
    # instead, it was lost with them when every worker had died at a run that kills its worker
    scenario = plan.scenario
    futures: dict[Any, list[PlannedRun]] = {}

    def submit(batch: list[PlannedRun]) -> Any:
        key = f"slidingmodes-{token}-{batch[0].run_id}" + (f"-{len(batch)}" if len(batch) > 1
                                                          else "")
        if len(batch) == 1:
            fut = client.submit(execute_run, scenario, batch[0].overrides, figures,
                                trajectories, key=key, pure=False, retries=0)
        else:
            fut = client.submit(execute_runs, scenario, [r.overrides for r in batch], figures,
                                trajectories, key=key, pure=False, retries=0)
        futures[fut] = batch
        return fut

    def record(batch: list[PlannedRun], outcomes: list[dict[str, Any]]) -> None:
        for r, outcome in zip(batch, outcomes):
            store.write_outcome(out, r.run_id, outcome)
            if outcome["status"] == "ok":
                summary.done += 1
            else:
                summary.failed += 1
            report()

    pending = as_completed(loop=client.loop)
    for batch in batches(todo, workers):
        pending.add(submit(batch))
    suspects: list[PlannedRun] = []  # runs of tasks whose worker died, to run again alone
    try:
        for fut in pending:
            batch = futures.pop(fut)
            try:
                res = fut.result()
            except Exception:  # the worker died, or the result could not be sent back
                fut.release()
                suspects.extend(batch)
                continue
            fut.release()
            record(batch, [res] if len(batch) == 1 else list(res))
        for r in suspects:  # alone now: a death is this run's own
            fut = submit([r])
            try:
                outcome = fut.result()
            except Exception as e:
                outcome = _lost(r, e)
            futures.pop(fut)
            fut.release()
            record([r], [outcome])
    finally:
        if futures:  # interrupted: do not leave work queued on a shared cluster
            client.cancel(list(futures))
