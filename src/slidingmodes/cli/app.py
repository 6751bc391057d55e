"""The command group (its commands are added in the package's ``__init__``)."""

from __future__ import annotations

import click


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="slidingmodes")
@click.option("--debug", is_flag=True, help="Show Python tracebacks of errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Sliding-mode control of constrained mechanical systems: scenarios, runs, studies."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


