"""The sweep folder on disk, and the completion marker that makes restarts skip finished runs.

    <out>/sweep.json                 the plan (scenario, grid, fixed values, seeds)
    <out>/runs/<run_id>/             one run folder per run (metrics.json, run.json, report.html,
                                     figures with --figures, trajectory.parquet with
                                     --trajectories; error.txt with the traceback of a failure)
    <out>/runs/<run_id>/done.json    the completion marker, written last (atomically)
    <out>/results.parquet            one row per run (see :mod:`.results`)
    <out>/figures/<metric>.png       one figure per numeric metric

A run counts as done when its ``done.json`` exists; a folder without it (a run interrupted while
being written) is removed and the run is done again.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from .plan import SweepPlan

MARKER = "done.json"
PLAN_FILE = "sweep.json"
RUNS = "runs"
RESULTS = "results.parquet"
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
    return data if isinstance(data, dict) and data.get("status") in ("ok", "failed") else None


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


def check(out: Path, plan: SweepPlan) -> None:
    """Refuse, before anything is written, a file or a folder that is not this sweep's."""
    if out.exists() and not out.is_dir():
        raise ParameterError("--out", str(out), "a folder (this path is a file)")
    existing = out / PLAN_FILE
    if existing.is_file():
        try:
            prev = json.loads(existing.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            prev = {}
        if isinstance(prev, dict) and prev.get("scenario") not in (None, plan.scenario.name):
            raise ParameterError(
                "--out", str(out),
                f"a new folder, or one holding a sweep of '{plan.scenario.name}' (it holds a "
                f"sweep of '{prev.get('scenario')}')")
    elif out.is_dir() and any(out.iterdir()) and not (out / RUNS).is_dir():
        raise ParameterError("--out", str(out), "an empty or new folder, or a sweep folder to "
                             "resume (this folder holds other files)")


def prepare(out: Path, plan: SweepPlan) -> None:
    """Create (or reopen) the sweep folder and write the plan (``sweep.json``)."""
    check(out, plan)
    existing = out / PLAN_FILE
    (out / RUNS).mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(existing, (json.dumps(plan.describe(), indent=2) + "\n").encode("utf-8"))
