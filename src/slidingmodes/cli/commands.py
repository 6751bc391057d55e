"""The single-run commands: list, describe, export, run, report."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .analyze import check_design
from .common import (
    DEFAULT_SCENARIO,
    FailedRun,
    Progress,
    UsageFailure,
    console,
    fmt,
    keep_freed_memory,
    parse_sets,
    print_metrics,
    resolve,
    run_scenario,
)
from .limits import limits_table


@click.command("list")
def list_cmd() -> None:
    """List the built-in scenarios, one line each."""
    from ..experiment.files import builtin_names, load_builtin

    for name in builtin_names():
        sc = load_builtin(name)
        click.echo(f"{name:20s} {sc.summary}")


@click.command("describe")
@click.argument("name")
def describe_cmd(name: str) -> None:
    """Every parameter of scenario NAME with unit, default and meaning, and its channels."""
    from rich.markup import escape
    from rich.table import Table

    sc = resolve(name)
    con = console()
    con.print(f"[bold]{sc.name}[/bold]: {sc.summary}")
    doc = sc.documentation()
    if doc:
        con.print(doc.split("\n\n", 1)[-1] if doc.startswith("Scenario") else doc, markup=False)
    table = Table(title="parameters (--set NAME=VALUE)")
    for col in ("name", "unit", "default", "allowed", "meaning"):
        table.add_column(col, overflow="fold")
    for row in sc.describe():
        table.add_row(*(escape(str(x)) for x in (row["name"], row["unit"], fmt(row["default"]),
                                                 row["allowed"], row["description"])))
    con.print(table)
    limits_table(sc, con)
    ch = sc.channel_docs()
    if ch:
        t2 = Table(title="trajectory channels (trajectory.parquet, SI units)")
        for col in ("channel", "unit", "meaning"):
            t2.add_column(col, overflow="fold")
        for k, (u, d) in ch.items():
            t2.add_row(escape(k), escape(u), escape(d))
        con.print(t2)


@click.command("export")
@click.argument("name")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Write the file here (default: print it).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --out file.")
def export_cmd(name: str, out: Path | None, overwrite: bool) -> None:
    """Write built-in scenario NAME as a TOML scenario file (runs with `slidingmodes run FILE`)."""
    from ..experiment.files import exported_text
    from ..runs import check_out_file

    if out is not None:
        check_out_file(out, overwrite=overwrite)
    text = exported_text(resolve(name))
    if out is None:
        click.echo(text, nl=False)
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    click.echo(f"wrote {out}", err=True)


#: what the run needs after its simulation, before its figures (the metrics' spectra, then
#: ``trajectory.parquet``): imported by the warm-up thread beside the simulation, not after it
_BEFORE_FIGURES = ("scipy.fft", "pyarrow.parquet")


class _WarmDuringRun:
    """The run's progress function that, at the simulation's first report, starts matplotlib's
    warm-up (:func:`~slidingmodes.analysis.figures.warm_in_background`, with the Parquet
    writer's import first) beside it: the compiled loop and the metrics' FFT run without the
    GIL, so the imports have the interpreter to themselves while they run (started before the
    run, it competed with the run's own imports and numba's set-up instead, and was over before
    the loop began). Nothing waits for it but the first figure (``figures.pyplot``): the run
    folder's JSON and Parquet files are written while it may still run."""

    def __init__(self, progress: Progress, *, enabled: bool) -> None:
        self._progress = progress
        self._enabled = enabled
        self._started = False

    def __call__(self, fraction: float) -> None:
        if self._enabled and not self._started:
            from ..analysis.figures import warm_in_background

            warm_in_background(imports=_BEFORE_FIGURES)
            self._started = True
        self._progress(fraction)


@click.command("run")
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
@click.option("--force", is_flag=True,
              help="Run even when a mode's linearized sampled loop is unstable.")
def run_cmd(name: str, sets: tuple[str, ...], out: Path | None, as_json: bool,
            no_figures: bool, quiet: bool, overwrite: bool, force: bool) -> None:
    """Run scenario NAME (a built-in or a TOML file; default: pzt-force-limit) and write its run
    folder. Exit status 3 when the run failed (diverged, faulted throughout, no metrics): the
    folder is written, with the reason in run.json and metrics.json."""
    from ..analysis.health import run_failure
    from ..core.types import jsonable
    from ..runs import check_out_folder, new_run_dir, write_run

    if out is not None:
        check_out_folder(out, overwrite=overwrite)  # before anything is built or simulated
    keep_freed_memory()
    sc = resolve(name)
    params = sc.parameters(parse_sets(sets))  # validated before anything runs
    from ..experiment.warmup import start_compiling

    start_compiling(sc, params)  # a cold cache: the kernels compile beside the design check
    if not force:
        check_design(name, parse_sets(sets))  # exit 2 when a linearized mode is unstable
    outdir = out if out is not None else new_run_dir(Path("runs"), sc.name)
    with Progress(f"{sc.name}", enabled=not quiet) as prog:
        warm = _WarmDuringRun(prog, enabled=not no_figures)
        result = sc.run(params.model_dump(), progress=warm)
    failure = run_failure(result)
    paths = write_run(sc, result, outdir, figures=not no_figures, overwrite=overwrite,
                      failure=failure)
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


@click.command("report")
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
    from ..analysis.report import write_compare, write_report
    from ..runs import check_out_file
    from ..sweep.report import is_sweep_folder, write_sweep_report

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
        path = write_report(run_dir, out, lookup=run_scenario)
    else:
        lab = None
        if labels is not None:
            parts = [s.strip() for s in labels.split(",")]
            if len(parts) != 2 or not all(parts):
                raise UsageFailure(f"--labels expects two names 'A,B', got '{labels}'")
            lab = (parts[0], parts[1])
        path = write_compare(run_dir, other, out, labels=lab, lookup=run_scenario)
    click.echo(f"report: {path}")
