"""What every command shares: exit-status exceptions, --set parsing, tables, progress."""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

if TYPE_CHECKING:  # the CLI imports its parts when a command runs (a fast start)
    from rich.console import Console

    from ..analysis.report import RunFolder
    from ..core.results import RunResult
    from ..experiment.scenario import Scenario

DEFAULT_SCENARIO = "pzt-force-limit"

#: glibc's ``mallopt`` parameters (malloc.h) and the values :func:`keep_freed_memory` sets: the
#: largest mmap threshold glibc accepts (32 MiB on 64 bits), and a trim threshold of 2 GiB
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 2**20
TRIM_THRESHOLD = 2**31 - 1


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


#: the longest --set value [characters] and the integer range of one (TOML's, 64-bit)
MAX_SET_TEXT = 100_000
INT_RANGE = (-(2**63), 2**63 - 1)


def keep_freed_memory() -> bool:
    """Let glibc's malloc keep the memory a run frees for its next allocations (a run's
    temporaries of 5-50 MB each: the metrics' arrays, the Parquet columns) instead of returning
    it to the kernel and faulting it in again page by page: blocks up to 32 MiB from the heap,
    not from a new mapping each, and the heap not trimmed below 2 GiB of free space. The
    process holds its peak memory until it exits. Measured here on the default run: 99 700 ->
    73 400 page faults, 0.35-0.38 -> 0.24-0.31 s of system CPU (docs/performance.md). Not done
    when ``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_`` or ``GLIBC_TUNABLES`` is set (the
    user's choice wins) or where there is no glibc; returns whether both were set."""
    if not sys.platform.startswith("linux") or any(
            v in os.environ for v in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_",
                                      "GLIBC_TUNABLES")):
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError):  # musl and others: no mallopt
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # the mmap threshold first: setting either turns glibc's own adjustment of both off
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def parse_value(text: str) -> Any:
    """A --set value: JSON if it parses (numbers, true/false, lists), a comma list, or text.

    Raises:
        ValueError: an integer outside the 64-bit range, or a value nested too deeply.
    """
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    except RecursionError:
        raise ValueError("nested too deeply") from None
    except ValueError:  # an integer past Python's int-to-string limit
        raise ValueError("an integer of thousands of digits (integers are 64-bit; use a float "
                         "such as 1e30)") from None
    else:
        _check_ints(value)
        return value
    if "," in text:
        return [parse_value(s.strip()) for s in text.split(",") if s.strip()]
    return text


def _check_ints(value: Any) -> None:
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, int) and not isinstance(v, bool) and not (
                INT_RANGE[0] <= v <= INT_RANGE[1]):
            raise ValueError(f"an integer of {len(str(abs(v)))} digits (integers are 64-bit; "
                             "use a float such as 1e30)")


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise UsageFailure(f"--set expects PARAM=VALUE, got '{item[:80]}'")
        k, v = item.split("=", 1)
        if len(v) > MAX_SET_TEXT:
            raise UsageFailure(f"--set {k.strip()}: the value has {len(v)} characters (at most "
                               f"{MAX_SET_TEXT})")
        try:
            out[k.strip()] = parse_value(v.strip())
        except ValueError as exc:
            raise UsageFailure(f"--set {k.strip()}: {exc}") from None
    return out


def fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def flatten(prefix: str, v: Any) -> list[tuple[str, Any]]:
    if isinstance(v, dict):
        rows: list[tuple[str, Any]] = []
        for k, x in v.items():
            rows += flatten(f"{prefix}.{k}" if prefix else str(k), x)
        return rows
    return [(prefix, v)]


def console(stderr: bool = False) -> Console:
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
        for name, x in flatten(key, val):
            table.add_row(name, fmt(x), spec.unit if spec else "", spec.description if spec else "")
    console().print(table)


class Progress:
    """A progress bar on stderr."""

    def __init__(self, label: str, enabled: bool) -> None:
        self.enabled = enabled
        self.label = label
        self._p: Any = None
        self._task: Any = None

    def __enter__(self) -> Progress:
        if self.enabled:
            from rich.progress import BarColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

            self._p = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                "[progress.percentage]{task.percentage:>3.0f}%",
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=console(stderr=True),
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


def resolve(name: str) -> Scenario:
    """A built-in scenario by name, or the scenario of a TOML file."""
    from ..experiment.files import resolve_scenario

    return resolve_scenario(name)


def run_scenario(folder: RunFolder) -> Scenario:
    """The scenario of a run folder: its scenario file when it is still there, else its name."""
    source = folder.info.get("source")
    if isinstance(source, str) and Path(source).is_file():
        return resolve(source)
    return resolve(folder.scenario)


