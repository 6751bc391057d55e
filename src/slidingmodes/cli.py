"""The command line: a thin layer over the scenario API.

    slidingmodes list                         the built-in scenarios
    slidingmodes describe NAME                every parameter (unit, default, meaning) and channel
    slidingmodes run [NAME] [--set P=V ...] [--out DIR] [--json]

Exit status: 0 on success, 2 for a usage error (unknown scenario or parameter, a value out of
range: nothing has run), 1 for a failure during a run. Errors are one-line messages on stderr,
never tracebacks (``--debug`` shows them).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from .errors import ConfigError, ParameterError, SlidingModesError, UnknownNameError

DEFAULT_SCENARIO = "pzt-force-limit"


class UsageFailure(click.ClickException):
    exit_code = 2

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


class RunFailure(click.ClickException):
    exit_code = 1

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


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


def _console(stderr: bool = False) -> Any:
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=False, width=160)


def print_metrics(result: Any) -> None:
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


def _resolve(name: str) -> Any:
    from .scenarios import registry

    return registry.get(name)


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
    from .scenarios import registry

    for name in registry.names():
        sc = registry.get(name)
        click.echo(f"{name:20s} {sc.summary}")


@cli.command("describe")
@click.argument("name")
def describe_cmd(name: str) -> None:
    """Every parameter of scenario NAME with unit, default and meaning, and its channels."""
    from rich.table import Table

    sc = _resolve(name)
    con = _console()
    con.print(f"[bold]{sc.name}[/bold]: {sc.summary}")
    doc = (sys.modules[type(sc).__module__].__doc__ or "").strip()
    if doc:
        con.print(doc.split("\n\n", 1)[-1] if doc.startswith("Scenario") else doc)
    table = Table(title="parameters (--set NAME=VALUE)")
    for col in ("name", "unit", "default", "allowed", "meaning"):
        table.add_column(col, overflow="fold")
    for row in sc.describe():
        table.add_row(row["name"], row["unit"], _fmt(row["default"]), row["allowed"],
                      row["description"])
    con.print(table)
    ch = sc.channel_docs()
    if ch:
        t2 = Table(title="trajectory channels (trajectory.parquet, SI units)")
        for col in ("channel", "unit", "meaning"):
            t2.add_column(col, overflow="fold")
        for k, (u, d) in ch.items():
            t2.add_row(k, u, d)
        con.print(t2)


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
def run_cmd(name: str, sets: tuple[str, ...], out: Path | None, as_json: bool,
            no_figures: bool, quiet: bool) -> None:
    """Run scenario NAME (default: pzt-force-limit) and write its run folder."""
    from .runs import _jsonable, new_run_dir, write_run

    sc = _resolve(name)
    params = sc.parameters(parse_sets(sets))  # validated before anything runs
    outdir = out if out is not None else new_run_dir(Path("runs"), sc.name)
    with _Progress(f"{sc.name}", enabled=not quiet) as prog:
        result = sc.run(params.model_dump(), progress=prog)
    paths = write_run(sc, result, outdir, figures=not no_figures)
    if as_json:
        click.echo(json.dumps(_jsonable(result.metrics)))
        return
    print_metrics(result)
    click.echo(f"wall time: {result.wall_time:.2f} s")
    click.echo(f"run folder: {outdir}")
    for role, p in paths.items():
        if role.startswith("figure"):
            click.echo(f"figure: {p}")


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
    except (UnknownNameError, ParameterError, ConfigError) as e:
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
