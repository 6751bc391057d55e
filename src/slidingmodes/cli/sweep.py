"""The sweep command: a grid or Monte Carlo study on a Dask cluster."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from ..errors import require_extra
from .common import RunFailure, UsageFailure, console, parse_sets, resolve


class _SweepInterrupted(click.ClickException):
    exit_code = 130

    def show(self, file: Any = None) -> None:
        click.echo(f"interrupted: {self.message}", err=True)


class _SweepProgress:
    """Runs done, failed and left: a rich bar on a terminal, one line per change otherwise."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        self.label, self.total, self.enabled = label, total, enabled
        self._p: Any = None
        self._task: Any = None
        self._console = console(stderr=True)

    def __enter__(self) -> _SweepProgress:
        if self.enabled and self._console.is_terminal:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(
                "[progress.description]{task.description}", BarColumn(),
                TextColumn("{task.fields[done]} done · {task.fields[failed]} failed · "
                           "{task.fields[left]} left"),
                TimeElapsedColumn(), console=self._console, transient=False)
            self._p.__enter__()
            self._task = self._p.add_task(self.label, total=self.total, done=0, failed=0,
                                          left=self.total)
        return self

    def __call__(self, done: int, failed: int, left: int) -> None:
        if self._p is not None:
            self._p.update(self._task, completed=done + failed, done=done, failed=failed,
                           left=left)
        elif self.enabled:
            click.echo(f"{self.label}: {done} done, {failed} failed, {left} left", err=True)

    def __exit__(self, *exc: Any) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)


@click.command("sweep")
@click.argument("name")
@click.option("--grid", "grids", multiple=True, metavar="PARAM=V1,V2,...",
              help="A swept parameter and its values (repeatable: every combination runs).")
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="A parameter value common to every run (repeatable).")
@click.option("--seeds", type=int, default=None, metavar="N",
              help="Run every combination with seed = 0 .. N-1 (Monte Carlo).")
@click.option("--vary", "varies", multiple=True, metavar="PARAM=uniform(A,B)|normal(M,S)",
              help="A parameter drawn anew for every seed from that seed's own stream "
                   "(repeatable; needs --seeds), e.g. mass_scale=uniform(0.9,1.1).")
@click.option("--workers", type=int, default=None, metavar="N",
              help="Worker processes of the local cluster (default 2).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Use the existing Dask cluster at ADDRESS (tcp://host:port).")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="Sweep folder (an interrupted sweep restarted with it skips finished runs).")
@click.option("--figures", is_flag=True, help="Draw each run's figures (off: faster).")
@click.option("--trajectories", is_flag=True, help="Keep each run's trajectory.parquet.")
@click.option("--retry-failed", is_flag=True, help="Run again the runs recorded as failed.")
@click.option("--extend", is_flag=True,
              help="Add new --grid values or more --seeds to the sweep stored in --out.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.option("--force", is_flag=True,
              help="Run even designs whose linearized sampled loop is unstable in some mode.")
def sweep_cmd(name: str, grids: tuple[str, ...], sets: tuple[str, ...], seeds: int | None,
              varies: tuple[str, ...], workers: int | None, scheduler: str | None, out: Path,
              figures: bool, trajectories: bool, retry_failed: bool, extend: bool,
              as_json: bool, quiet: bool, force: bool) -> None:
    """Run scenario NAME (or a scenario FILE) for every combination of the --grid values.

    Before anything runs, every distinct design of the plan is checked as `run` checks one (its
    linearized sampled loop in each mode; with --vary, at the smallest and largest values
    drawn): an unstable one refuses the sweep unless --force.

    Exit status 2 when the sweep is invalid (nothing has run), 1 when a run failed (the others
    ran; the table records the errors)."""
    import signal

    require_extra("distributed", extra="sweep", feature="slidingmodes sweep (Dask)")
    require_extra("pandas", extra="sweep", feature="slidingmodes sweep (its results table)")
    from ..sweep.cluster import WARM_IMPORTS, LocalStart, check_workers, probe_scheduler, scheduler_address
    from ..sweep.plan import build_plan, parse_grid, parse_vary
    from ..sweep.runner import has_pending, run_sweep
    from .analyze import check_design

    if scheduler is not None and workers is not None:
        raise UsageFailure("--workers sets the size of the local cluster; with --scheduler the "
                           "cluster's own workers run the sweep: give one of the two")
    if scheduler is not None:
        scheduler_address(scheduler)  # a malformed address: exit 2 before anything starts
    if workers is not None:
        check_workers(workers)  # too many local workers: exit 2 before anything starts
    sc = resolve(name)
    plan = build_plan(sc, parse_grid(grids), fixed=parse_sets(sets), seeds=seeds,
                      scenario_ref=name, vary=parse_vary(varies))  # validated before running
    if scheduler is not None:  # an unreachable cluster fails fast, before the design check
        probe_scheduler(scheduler_address(scheduler), scheduler)

    def _terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminate)
    started = None
    try:
        if not force and scheduler is None and has_pending(plan, out, retry_failed=retry_failed,
                                                           extend=extend):
            # the local cluster starts (3-8 s) while the designs are checked; a refused design,
            # an error or an interrupt closes it again (run_sweep's own finally, or below)
            started = LocalStart(2 if workers is None else workers,
                                 imports=(*WARM_IMPORTS, type(sc).__module__))
        if not force:
            for design in plan.designs():  # exit 2 when a design's linearized loop is unstable
                check_design(name, design)
        with _SweepProgress(f"sweep {sc.name}", len(plan.runs), enabled=not quiet) as prog:
            summary = run_sweep(plan, out, workers=2 if workers is None else workers,
                                scheduler=scheduler, figures=figures, trajectories=trajectories,
                                retry_failed=retry_failed, extend=extend, progress=prog,
                                started=started)
    except KeyboardInterrupt:
        raise _SweepInterrupted(f"sweep interrupted; the finished runs are kept in {out}/runs: "
                                "run the same command again to do the rest") from None
    finally:
        if started is not None:
            started.close()  # (a no-op when run_sweep has closed it)
        signal.signal(signal.SIGTERM, previous)
    if as_json:
        click.echo(json.dumps({
            "runs": summary.total, "skipped": summary.skipped, "done": summary.done,
            "failed": summary.failed, "failed_total": summary.failed_total,
            "wall_time_s": summary.wall_time, "results": str(summary.results),
            "figures": [str(p) for p in summary.figures]}))
    else:
        click.echo(f"{summary.total} runs: {summary.skipped} done before (skipped), "
                   f"{summary.done} done now, {summary.failed} failed now; "
                   f"wall time {summary.wall_time:.1f} s")
        click.echo(f"results: {summary.results}")
        if summary.figures:
            click.echo(f"figures: {summary.figures[0].parent} ({len(summary.figures)})")
    if summary.failed_total:
        raise RunFailure(f"{summary.failed_total} of {summary.total} runs failed; see the "
                         f"'status' and 'error' columns of {summary.results} and "
                         "runs/<run_id>/error.txt")
