"""The command line: a thin layer over the scenario API.

    slidingmodes list                         the built-in scenarios
    slidingmodes describe NAME|FILE           every parameter (unit, default, meaning) and channel
    slidingmodes run [NAME|FILE] [--set P=V ...] [--out DIR [--overwrite]] [--json] [--force]
    slidingmodes export NAME [--out FILE [--overwrite]]  a built-in as a TOML scenario file
    slidingmodes report DIR [--compare DIR2]  rebuild a run's (or two runs') HTML report
    slidingmodes sweep NAME|FILE --grid P=v1,v2 ... [--seeds N] [--workers N] --out DIR
    slidingmodes analyze NAME|FILE [--set P=V ...] [--json] [--no-limits] [--out DIR]
    slidingmodes robot-sim NAME|FILE --port PORT [--loss P] [--burst-at S --burst N] ...
    slidingmodes deploy NAME|FILE --robot udp://127.0.0.1:PORT --duration S --out DIR

Exit status: 0 on success, 2 for a usage error (unknown scenario or parameter, a value out of
range, an output path that cannot or must not be written, a design whose linearized sampled
loop is unstable without --force: nothing has run), 3 for a run that
failed (diverged, faulted throughout, metrics not computable: its folder says why), 1 for a
failure during a command (a sweep with failed runs), 130 when interrupted. Errors are
one-line messages on stderr, never tracebacks (``--debug`` shows them).
"""

from __future__ import annotations

import atexit
import os
import sys
import threading
from collections.abc import Sequence
from typing import NoReturn

import click

from ..errors import (
    ConfigError,
    MissingExtraError,
    ParameterError,
    RunFailedError,
    SlidingModesError,
    UnknownNameError,
)
from .analyze import analyze_cmd
from .app import cli
from .commands import describe_cmd, export_cmd, list_cmd, report_cmd, run_cmd
from .common import parse_sets, parse_value
from .deploy import deploy_cmd
from .robot_sim import robot_sim_cmd
from .sweep import sweep_cmd

__all__ = ["cli", "entry", "main", "parse_sets", "parse_value"]

for _command in (list_cmd, describe_cmd, export_cmd, run_cmd, report_cmd, sweep_cmd, analyze_cmd):
    cli.add_command(_command)
cli.add_command(robot_sim_cmd)
cli.add_command(deploy_cmd)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: returns the exit status (see module docstring)."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    # no huge pages for numpy's large arrays (set before numpy is imported; an explicit
    # NUMPY_MADVISE_HUGEPAGE wins): a run writes each of its trajectory arrays once, and where
    # the kernel's transparent huge pages are "madvise" (with defrag "madvise", Ubuntu's default)
    # numpy's madvise makes the first touch of each wait for the kernel's compaction -- measured
    # here: 55 MB first written in 130-200 ms with it, 36-40 ms without; the default run's loop
    # 0.20 s faster (docs/performance.md)
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    try:
        rv = cli.main(args=args, prog_name="slidingmodes", standalone_mode=False)
        return rv if isinstance(rv, int) else 0  # click returns an Exit's code here
    except click.exceptions.Exit as e:
        return int(e.exit_code)
    except click.ClickException as e:
        e.show()
        return e.exit_code
    except click.exceptions.Abort:  # click's form of KeyboardInterrupt (Ctrl-C)
        click.echo("interrupted", err=True)
        return 130
    except (UnknownNameError, ParameterError, ConfigError, MissingExtraError) as e:
        if debug:
            raise
        click.echo(f"error: {e}", err=True)
        return 2
    except RunFailedError as e:
        if debug:
            raise
        click.echo(f"run failed: {e}", err=True)
        return 3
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


def entry(argv: Sequence[str] | None = None) -> NoReturn:
    """The ``slidingmodes`` command (and ``python -m slidingmodes``): :func:`main`, then the
    process ends without the interpreter's teardown.

    Freeing every module a run has loaded (numba's compiled code, Pinocchio, pandas, pyarrow,
    matplotlib) took 0.2-0.8 s of every command here (docs/performance.md), after its last file
    was written and closed, and writes nothing. What Python's own exit does that matters is
    done first, in its order: the non-daemon threads joined (threading's shutdown, which also
    ends concurrent.futures' workers), the atexit handlers run (logging's flush, temporary
    folders and other ``weakref.finalize`` clean-ups, multiprocessing's children, Dask's),
    stdout and stderr flushed. With ``--debug`` an error propagates as a traceback, as before.
    """
    rc = main(argv)
    try:
        shutdown = getattr(threading, "_shutdown", None)
        if shutdown is not None:
            shutdown()
        else:  # pragma: no cover - every CPython has it
            for t in threading.enumerate():
                if t is not threading.main_thread() and not t.daemon:
                    t.join()
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:  # anything odd (Ctrl-C now, a closed stream): Python's own exit
        sys.exit(rc)
    os._exit(rc)
