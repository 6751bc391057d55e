"""The command line: a thin layer over the scenario API.

    slidingmodes list                         the built-in scenarios
    slidingmodes describe NAME|FILE           every parameter (unit, default, meaning) and channel
    slidingmodes run [NAME|FILE] [--set P=V ...] [--out DIR [--overwrite]] [--json]
    slidingmodes export NAME [--out FILE [--overwrite]]  a built-in as a TOML scenario file
    slidingmodes report DIR [--compare DIR2]  rebuild a run's (or two runs') HTML report
    slidingmodes sweep NAME|FILE --grid P=v1,v2 ... [--seeds N] [--workers N] --out DIR

Exit status: 0 on success, 2 for a usage error (unknown scenario or parameter, a value out of
range, an output path that cannot or must not be written: nothing has run), 3 for a run that
failed (diverged, faulted throughout, metrics not computable: its folder says why), 1 for a
failure during a command (a sweep with failed runs), 130 when interrupted. Errors are
one-line messages on stderr, never tracebacks (``--debug`` shows them).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from .errors import (
    ConfigError,
    MissingExtraError,
    ParameterError,
    SlidingModesError,
    UnknownNameError,
    require_extra,
)

if TYPE_CHECKING:  # the CLI imports its parts when a command runs (a fast start)
    from rich.console import Console

    from .analysis.report import RunFolder
    from .core.results import RunResult
    from .experiment.scenario import Scenario

DEFAULT_SCENARIO = "pzt-force-limit"


class UsageFailure(click.ClickException):
    exit_code = 2

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


class RunFailure(click.ClickException):
    exit_code = 1

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


class FailedRun(click.ClickException):
    """A run that diverged, was faulted throughout, or has no computable metrics: exit 3."""

    exit_code = 3

    def show(self, file: Any = None) -> None:
        click.echo(f"run failed: {self.message}", err=True)


def parse_value(text: str) -> Any:
    """A --set value: JSON if it parses (numbers, true/false, lists), a comma list, or text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    if "," in text:
        return [parse_value(s.strip()) for s in text.split(",") if s.strip()]
    return text


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise UsageFailure(f"--set expects PARAM=VALUE, got '{item}'")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _flatten(prefix: str, v: Any) -> list[tuple[str, Any]]:
    if isinstance(v, dict):
        rows: list[tuple[str, Any]] = []
        for k, x in v.items():
            rows += _flatten(f"{prefix}.{k}" if prefix else str(k), x)
        return rows
    return [(prefix, v)]


def _console(stderr: bool = False) -> Console:
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=False, width=160)


def print_metrics(result: RunResult) -> None:
    from rich.table import Table

    table = Table(title=f"{result.scenario}: metrics", show_lines=False)
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_column("unit")
    table.add_column("meaning", overflow="fold")
    for key, val in result.metrics.items():
        spec = result.metric_specs.get(key)
        for name, x in _flatten(key, val):
            table.add_row(name, _fmt(x), spec.unit if spec else "", spec.description if spec else "")
    _console().print(table)


class _Progress:
    """A progress bar on stderr."""

    def __init__(self, label: str, enabled: bool) -> None:
        self.enabled = enabled
        self.label = label
        self._p: Any = None
        self._task: Any = None

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.progress import BarColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

            self._p = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                "[progress.percentage]{task.percentage:>3.0f}%",
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=_console(stderr=True),
                transient=True,
            )
            self._p.__enter__()
            self._task = self._p.add_task(self.label, total=1.0)
        return self

    def __call__(self, frac: float) -> None:
        if self._p is not None:
            self._p.update(self._task, completed=frac)

    def __exit__(self, *exc: Any) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)


def _resolve(name: str) -> Scenario:
    """A built-in scenario by name, or the scenario of a TOML file."""
    from .experiment.files import resolve_scenario

    return resolve_scenario(name)


def _run_scenario(folder: RunFolder) -> Scenario:
    """The scenario of a run folder: its scenario file when it is still there, else its name."""
    source = folder.info.get("source")
    if isinstance(source, str) and Path(source).is_file():
        return _resolve(source)
    return _resolve(folder.scenario)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="slidingmodes")
@click.option("--debug", is_flag=True, help="Show Python tracebacks of errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Sliding-mode control of constrained mechanical systems: scenarios, runs, studies."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


@cli.command("list")
def list_cmd() -> None:
    """List the built-in scenarios, one line each."""
    from .experiment.files import builtin_names, load_builtin

    for name in builtin_names():
        sc = load_builtin(name)
        click.echo(f"{name:20s} {sc.summary}")


@cli.command("describe")
@click.argument("name")
def describe_cmd(name: str) -> None:
    """Every parameter of scenario NAME with unit, default and meaning, and its channels."""
    from rich.markup import escape
    from rich.table import Table

    sc = _resolve(name)
    con = _console()
    con.print(f"[bold]{sc.name}[/bold]: {sc.summary}")
    doc = sc.documentation()
    if doc:
        con.print(doc.split("\n\n", 1)[-1] if doc.startswith("Scenario") else doc, markup=False)
    table = Table(title="parameters (--set NAME=VALUE)")
    for col in ("name", "unit", "default", "allowed", "meaning"):
        table.add_column(col, overflow="fold")
    for row in sc.describe():
        table.add_row(*(escape(str(x)) for x in (row["name"], row["unit"], _fmt(row["default"]),
                                                 row["allowed"], row["description"])))
    con.print(table)
    ch = sc.channel_docs()
    if ch:
        t2 = Table(title="trajectory channels (trajectory.parquet, SI units)")
        for col in ("channel", "unit", "meaning"):
            t2.add_column(col, overflow="fold")
        for k, (u, d) in ch.items():
            t2.add_row(escape(k), escape(u), escape(d))
        con.print(t2)


@cli.command("export")
@click.argument("name")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Write the file here (default: print it).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
def export_cmd(name: str, out: Path | None, overwrite: bool) -> None:
    """Write built-in scenario NAME as a TOML scenario file (runs with `slidingmodes run FILE`)."""
    from .experiment.files import exported_text
    from .runs import check_out_file

    if out is not None:
        check_out_file(out, overwrite=overwrite)
    text = exported_text(_resolve(name))
    if out is None:
        click.echo(text, nl=False)
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    click.echo(f"wrote {out}", err=True)


@cli.command("run")
@click.argument("name", required=False, default=DEFAULT_SCENARIO)
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="Override a documented parameter (repeatable).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Run folder (default: a new folder under runs/).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the metrics as one JSON object on stdout, nothing else.")
@click.option("--no-figures", is_flag=True, help="Do not draw the figures.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--overwrite", is_flag=True,
              help="Replace the --out folder entirely if it holds files of an earlier run.")
def run_cmd(name: str, sets: tuple[str, ...], out: Path | None, as_json: bool,
            no_figures: bool, quiet: bool, overwrite: bool) -> None:
    """Run scenario NAME (a built-in or a TOML file; default: pzt-force-limit) and write its run
    folder. Exit status 3 when the run failed (diverged, faulted throughout, no metrics): the
    folder is written, with the reason in run.json and metrics.json."""
    from .analysis.health import run_failure
    from .core.types import jsonable
    from .runs import check_out_folder, new_run_dir, write_run

    if out is not None:
        check_out_folder(out, overwrite=overwrite)  # before anything is built or simulated
    sc = _resolve(name)
    params = sc.parameters(parse_sets(sets))  # validated before anything runs
    outdir = out if out is not None else new_run_dir(Path("runs"), sc.name)
    with _Progress(f"{sc.name}", enabled=not quiet) as prog:
        result = sc.run(params.model_dump(), progress=prog)
    paths = write_run(sc, result, outdir, figures=not no_figures, overwrite=overwrite)
    failure = run_failure(result)
    if as_json:
        shown = result.metrics if failure is None else {"status": "failed", "reason": failure,
                                                         **result.metrics}
        click.echo(json.dumps(jsonable(shown)))
        if failure is not None:
            raise FailedRun(f"{failure} (run folder: {outdir})")
        return
    print_metrics(result)
    click.echo(f"wall time: {result.wall_time:.2f} s")
    click.echo(f"run folder: {outdir}")
    if "report" in paths:
        click.echo(f"report: {paths['report']}")
    for role, p in paths.items():
        if role.startswith("figure"):
            click.echo(f"figure: {p}")
    if failure is not None:
        raise FailedRun(f"{failure} (run folder: {outdir})")


@cli.command("report")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--compare", "other", type=click.Path(path_type=Path), default=None,
              metavar="OTHER_DIR", help="Put a second run folder side by side with RUN_DIR.")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="HTML file to write (default: RUN_DIR/report.html, with --compare "
                   "RUN_DIR/compare.html).")
@click.option("--labels", default=None, metavar="A,B",
              help="Column titles for --compare (default: the folder names).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
def report_cmd(run_dir: Path, other: Path | None, out: Path | None, labels: str | None,
               overwrite: bool) -> None:
    """Rebuild the HTML report of RUN_DIR from its files (metrics.json, run.json, *.png).

    RUN_DIR may also be a sweep folder (sweep.json, results.parquet, figures/)."""
    from .analysis.report import write_compare, write_report
    from .runs import check_out_file
    from .sweep.report import is_sweep_folder, write_sweep_report

    if out is not None:
        check_out_file(out, overwrite=overwrite)

    if is_sweep_folder(run_dir):
        if other is not None or labels is not None:
            raise UsageFailure(f"{run_dir} is a sweep folder: --compare and --labels apply to "
                               "run folders")
        path = write_sweep_report(run_dir, out)
    elif other is None:
        if labels is not None:
            raise UsageFailure("--labels applies to --compare only")
        path = write_report(run_dir, out, lookup=_run_scenario)
    else:
        lab = None
        if labels is not None:
            parts = [s.strip() for s in labels.split(",")]
            if len(parts) != 2 or not all(parts):
                raise UsageFailure(f"--labels expects two names 'A,B', got '{labels}'")
            lab = (parts[0], parts[1])
        path = write_compare(run_dir, other, out, labels=lab, lookup=_run_scenario)
    click.echo(f"report: {path}")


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
        self._console = _console(stderr=True)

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


@cli.command("sweep")
@click.argument("name")
@click.option("--grid", "grids", multiple=True, metavar="PARAM=V1,V2,...",
              help="A swept parameter and its values (repeatable: every combination runs).")
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="A parameter value common to every run (repeatable).")
@click.option("--seeds", type=int, default=None, metavar="N",
              help="Run every combination with seed = 0 .. N-1 (Monte Carlo).")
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
def sweep_cmd(name: str, grids: tuple[str, ...], sets: tuple[str, ...], seeds: int | None,
              workers: int | None, scheduler: str | None, out: Path, figures: bool,
              trajectories: bool, retry_failed: bool, extend: bool, as_json: bool,
              quiet: bool) -> None:
    """Run scenario NAME (or a scenario FILE) for every combination of the --grid values.

    Exit status 2 when the sweep is invalid (nothing has run), 1 when a run failed (the others
    ran; the table records the errors)."""
    import signal

    require_extra("distributed", extra="sweep", feature="slidingmodes sweep (Dask)")
    require_extra("pandas", extra="sweep", feature="slidingmodes sweep (its results table)")
    from .sweep.plan import build_plan, parse_grid
    from .sweep.runner import run_sweep, scheduler_address

    if scheduler is not None and workers is not None:
        raise UsageFailure("--workers sets the size of the local cluster; with --scheduler the "
                           "cluster's own workers run the sweep: give one of the two")
    if scheduler is not None:
        scheduler_address(scheduler)  # a malformed address: exit 2 before anything starts
    sc = _resolve(name)
    plan = build_plan(sc, parse_grid(grids), fixed=parse_sets(sets), seeds=seeds,
                      scenario_ref=name)  # validated before anything is submitted

    def _terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with _SweepProgress(f"sweep {sc.name}", len(plan.runs), enabled=not quiet) as prog:
            summary = run_sweep(plan, out, workers=2 if workers is None else workers,
                                scheduler=scheduler, figures=figures, trajectories=trajectories,
                                retry_failed=retry_failed, extend=extend, progress=prog)
    except KeyboardInterrupt:
        raise _SweepInterrupted(f"sweep interrupted; the finished runs are kept in {out}/runs: "
                                "run the same command again to do the rest") from None
    finally:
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: returns the exit status (see module docstring)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        cli.main(args=args, prog_name="slidingmodes", standalone_mode=False)
        return 0
    except click.exceptions.Exit as e:
        return int(e.exit_code)
    except click.ClickException as e:
        e.show()
        return e.exit_code
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 1
    except (UnknownNameError, ParameterError, ConfigError, MissingExtraError) as e:
        if debug:
            raise
        click.echo(f"error: {e}", err=True)
        return 2
    except SlidingModesError as e:
        if debug:
            raise
        click.echo(f"error: {e}", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        return 130
    except Exception as e:  # a bug: one line, and how to see more
        if debug:
            raise
        click.echo(f"internal error: {type(e).__name__}: {e} (rerun with --debug for the "
                   "traceback)", err=True)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
