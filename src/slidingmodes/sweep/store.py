"""The sweep folder on disk, and the completion marker that makes restarts skip finished runs.

    <out>/sweep.json                 the plan (scenario, grid, fixed values, seeds)
    <out>/runs/<run_id>/             one run folder per run (metrics.json, run.json, report.html,
                                     figures with --figures, trajectory.parquet with
                                     --trajectories; error.txt with the traceback of a failure)
    <out>/runs/<run_id>/done.json    the completion marker, written last (atomically)
    <out>/results.parquet            one row per run (see :mod:`.results`)
    <out>/figures/<metric>.png       one figure per numeric metric

A run counts as done when its ``done.json`` exists and, for a successful run, its
``metrics.json`` is there and readable; a folder without them (a run interrupted while being
written, a file deleted by hand) is removed and the run is done again. A sweep folder holds one
plan: a sweep with another grid, other fixed values or other seeds is refused unless asked to
extend the stored plan (:func:`merged_grid`), so the table always covers every run on disk. While a
sweep writes a folder it holds ``<out>/.sweep.lock`` (an advisory lock the system releases when
the process ends, however it ends); a second sweep of the same folder is refused.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from .plan import SweepPlan

MARKER = "done.json"
PLAN_FILE = "sweep.json"
RUNS = "runs"
LOCK = ".sweep.lock"
METRICS = "metrics.json"
RESULTS = "results.parquet"
SPREAD = "spread.parquet"
FIGURES = "figures"


def figure_name(metric: str) -> str:
    """File name of a metric's figure under ``figures/``."""
    return (re.sub(r"[^A-Za-z0-9._=+-]+", "-", metric).strip("-") or "metric") + ".png"


def run_dir(out: Path, run_id: str) -> Path:
    return out / RUNS / run_id


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The completion marker of a run folder, or None when the run is not done."""
    p = folder / MARKER
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(data, dict) or data.get("status") not in ("ok", "failed"):
        return None
    if data["status"] == "ok":  # a finished run has its metrics: verify before skipping it
        try:
            metrics = json.loads((folder / METRICS).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
        if not isinstance(metrics, dict):
            return None
    return data


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_outcome(out: Path, run_id: str, outcome: dict[str, Any]) -> Path:
    """Write one finished run: its files, ``error.txt`` for a failure, then the marker, last.

    ``outcome`` is what :func:`.runner.execute_run` returns (``files``: name -> bytes, plus the
    status fields that go into the marker)."""
    folder = run_dir(out, run_id)
    if folder.exists():  # left by an interrupted write: not done, start clean
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for name, data in outcome.get("files", {}).items():
        if "/" in name or name.startswith(".") or name == MARKER:
            continue  # only plain file names of the run folder
        (folder / name).write_bytes(data)
    if outcome.get("traceback"):
        (folder / "error.txt").write_text(str(outcome["traceback"]), encoding="utf-8")
    marker = {k: v for k, v in outcome.items() if k not in ("files", "traceback")}
    marker["run_id"] = run_id
    _atomic_write_bytes(folder / MARKER, (json.dumps(marker, indent=2) + "\n").encode("utf-8"))
    return folder


def stored_plan(out: Path) -> dict[str, Any] | None:
    """The plan stored in a sweep folder (``sweep.json``), or None."""
    try:
        prev = json.loads((out / PLAN_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    return prev if isinstance(prev, dict) else None


_PLAN_KEYS = ("grid", "fixed", "seeds", "vary")


def check(out: Path, plan: SweepPlan, *, extended: bool = False) -> None:
    """Refuse, before anything is written, a file or a folder that is not this sweep's: a file,
    a folder of other files, a sweep of another scenario or with another plan (grid, fixed
    values, seeds, varied parameters; ``extended``: ``plan`` was made by :func:`merged_grid`
    from the stored one)."""
    if out.exists() and not out.is_dir():
        raise ParameterError("--out", str(out), "a folder (this path is a file)")
    if (out / PLAN_FILE).is_file():
        prev = stored_plan(out) or {}
        if prev.get("scenario") not in (None, plan.scenario.name):
            raise ParameterError(
                "--out", str(out),
                f"a new folder, or one holding a sweep of '{plan.scenario.name}' (it holds a "
                f"sweep of '{prev.get('scenario')}')")
        new = plan.describe()
        prev = {"vary": {}, **prev}  # a sweep stored before --vary existed varied nothing
        keys = ("vary",) if extended else _PLAN_KEYS  # --extend adds grid values and seeds only
        differ = [k for k in keys if k in prev and prev[k] != new[k]]
        if differ:
            stored = ", ".join(f"{k} = {json.dumps(prev[k])}" for k in differ)
            raise ParameterError(
                "--out", str(out),
                f"the same plan as the sweep stored there ({stored}); give the same --grid, "
                "--set and --seeds to resume it, --extend to add runs to it, or a new folder")
    elif (out.is_dir() and any(p.name != LOCK for p in out.iterdir())
          and not (out / RUNS).is_dir()):
        raise ParameterError("--out", str(out), "an empty or new folder, or a sweep folder to "
                             "resume (this folder holds other files)")


def merged_grid(out: Path, grid: dict[str, list[Any]], fixed: dict[str, Any],
                seeds: int | None) -> tuple[dict[str, list[Any]], int | None]:
    """The grid and seeds of the stored plan extended by ``grid``/``seeds`` (``--extend``).

    Every stored value stays (in its order, new values after it), so every run on disk stays in
    the plan and in its table; the swept names and the fixed values must be the stored ones
    (another name or fixed value would be another sweep). Without a stored plan: unchanged."""
    prev = stored_plan(out)
    if prev is None:
        return grid, seeds
    old_grid = prev.get("grid") or {}
    if list(old_grid) != list(grid):
        raise ParameterError("--grid", sorted(grid), f"the swept parameters of the stored plan "
                             f"({', '.join(old_grid) or 'none'}) to --extend it")
    if (prev.get("fixed") or {}) != fixed:
        raise ParameterError("--set", fixed, f"the fixed values of the stored plan "
                             f"({json.dumps(prev.get('fixed') or {})}) to --extend it")
    merged = {n: list(old_grid[n]) + [v for v in grid[n] if v not in old_grid[n]] for n in grid}
    old_seeds = prev.get("seeds")
    if old_seeds is not None and seeds is not None:
        seeds = max(int(old_seeds), seeds)
    elif old_seeds is not None or seeds is not None:
        raise ParameterError("--seeds", seeds, f"{old_seeds} or more, as the stored plan, to "
                             "--extend it")
    return merged, seeds


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold the sweep folder's lock (``.sweep.lock``) while writing it.

    Raises:
        ParameterError: another sweep (a live process) holds it; names the lock file.
    """
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    fh = open(path, "a+", encoding="utf-8")  # held (and locked) for the whole block
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise ParameterError("--out", str(out), f"a folder no other sweep is writing "
                                 f"(locked by {holder}: {path})") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        yield
    finally:
        fh.close()  # releases the lock


def prepare(out: Path, plan: SweepPlan, *, extended: bool = False) -> None:
    """Create (or reopen) the sweep folder and write the plan (``sweep.json``)."""
    check(out, plan, extended=extended)
    existing = out / PLAN_FILE
    (out / RUNS).mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(existing, (json.dumps(plan.describe(), indent=2) + "\n").encode("utf-8"))
