"""Run folders: what a run leaves on disk.

A run folder holds ``metrics.json`` (the metrics), ``run.json`` (scenario, parameters, units,
versions, seed, wall time), ``trajectory.parquet`` (one column per scalar channel, SI units,
with units and meanings in the file's metadata), any study tables (``<name>.parquet``) and the
figures (``*.png``).
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
import re
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

from .analysis.health import run_failure
from .core.results import RunResult
from .core.types import jsonable
from .errors import ParameterError
from .experiment.scenario import Scenario

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def slug(name: str) -> str:
    """A file-name-safe form of ``name`` (letters, digits, ``. _ -``; at most 64 characters; never
    empty, never ``.`` or ``..``): a scenario's name never chooses where a folder goes."""
    out = re.sub(r"\.{2,}", ".", _UNSAFE.sub("-", name)).strip("-.")[:64].strip("-.")
    return out or "run"


def _writable_ancestor(path: Path, what: str) -> None:
    anc = path if path.is_dir() else path.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise ParameterError(what, str(path), f"a path below a folder ({anc} is a file)")
    try:
        with tempfile.TemporaryFile(dir=anc):
            pass
    except OSError as exc:
        raise ParameterError(what, str(path), f"a writable location ({anc}: "
                             f"{exc.strerror or exc})") from None


def check_out_folder(path: Path, *, overwrite: bool = False, what: str = "--out") -> None:
    """Refuse, before any work, a run folder that cannot or must not be written: a file, a path
    below a file, an unwritable place, or a folder holding files (unless ``overwrite``: the
    folder is then replaced entirely when the run is written)."""
    if path.exists():
        if not path.is_dir():
            raise ParameterError(what, str(path), "a folder (this path is a file)")
        if any(path.iterdir()) and not overwrite:
            raise ParameterError(what, str(path), "a new or empty folder (this one holds files "
                                 "of an earlier run): give --overwrite to replace it entirely, "
                                 "or another folder")
    _writable_ancestor(path, what)


def check_out_file(path: Path, *, overwrite: bool = False, what: str = "--out") -> None:
    """Refuse, before any work, an output file that cannot or must not be written: a folder, a
    path below a file, an unwritable place, or an existing file (unless ``overwrite``)."""
    if path.is_dir():
        raise ParameterError(what, str(path), "a file path (this path is a folder)")
    if path.exists() and not overwrite:
        raise ParameterError(what, str(path), "a new file (this one exists): give --overwrite "
                             "to replace it, or another path")
    _writable_ancestor(path, what)


def versions() -> dict[str, str]:
    """Versions of Python and of the libraries a run depends on."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> dict[str, str]:  # read once per process (each read parses the metadata)
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("slidingmodes", "numpy", "scipy", "numba", "pin", "mujoco", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def new_run_dir(base: Path, scenario: str) -> Path:
    """A fresh folder ``base/<slug of scenario>-<UTC timestamp>[-n]``."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    name = slug(scenario)
    d = base / f"{name}-{stamp}"
    i = 1
    while d.exists():
        d = base / f"{name}-{stamp}-{i}"
        i += 1
    return d


class _Unknown:
    """The default of :func:`write_run`'s ``failure``: not judged by the caller."""


_UNKNOWN = _Unknown()


def _animation(result: RunResult, outdir: Path, spec: dict[str, Any]) -> Path | None:
    """A short MuJoCo replay of a multibody run (``result.extra["animation"]``: robot and
    optionally table_point / table_normal)."""
    from .analysis.animation import write_animation
    from .environment.frame_contact import Table

    tp = spec.get("table_point")
    table = None
    if tp is not None:  # the stiffness only matters for simulation, not for drawing
        table = Table(tp, spec.get("table_normal", (0.0, 0.0, 1.0)), stiffness=1.0)
    return write_animation(result.trajectory, outdir, robot=str(spec.get("robot", "panda")),
                           table=table)


def write_run(
    scenario: Scenario, result: RunResult, outdir: Path, *, figures: bool = True,
    trajectory: bool = True, report: bool = True, overwrite: bool = False,
    failure: str | _Unknown | None = _UNKNOWN,
) -> dict[str, Path]:
    """Write a run folder (see module docstring); returns the written files by role.

    ``trajectory=False`` leaves out ``trajectory.parquet`` (sweeps keep only metrics by default);
    ``report=False`` leaves out ``report.html`` (written last, from the folder's files). A folder
    holding files is refused unless ``overwrite``, which replaces it entirely. A failed run
    (:func:`~slidingmodes.analysis.health.run_failure`) is written too, with ``"status":
    "failed"`` and the reason in ``run.json`` and ``metrics.json``; ``failure``: that reason
    (None: not failed) when the caller has judged the run already."""
    check_out_folder(outdir, overwrite=overwrite)
    if overwrite and outdir.is_dir() and any(outdir.iterdir()):
        shutil.rmtree(outdir)  # replaced entirely: nothing of the earlier run remains
    outdir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    if isinstance(failure, _Unknown):
        failure = run_failure(result)
    metrics = dict(result.metrics)
    if failure is not None:
        metrics = {"status": "failed", "reason": failure, **metrics}
    m = outdir / "metrics.json"
    m.write_text(json.dumps(jsonable(metrics), indent=2, sort_keys=False) + "\n")
    paths["metrics"] = m
    info = {
        "status": "ok" if failure is None else "failed",
        "failure": failure,
        "scenario": result.scenario,
        "source": getattr(scenario, "source", None),
        "params": jsonable(result.params.model_dump()),
        "param_units": {r["name"]: r["unit"] for r in scenario.describe()},
        "metric_specs": {
            k: {"unit": s.unit, "description": s.description}
            for k, s in result.metric_specs.items()
        },
        "versions": versions(),
        "seed": jsonable(getattr(result.params, "seed", None)),
        "wall_time_s": result.wall_time,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "extra": jsonable(result.extra),
    }
    r = outdir / "run.json"
    r.write_text(json.dumps(info, indent=2) + "\n")
    paths["run"] = r
    if trajectory:
        tp = outdir / "trajectory.parquet"
        result.trajectory.to_parquet(tp)
        paths["trajectory"] = tp
    for name, table in result.tables.items():
        p = outdir / f"{name}.parquet"
        table.to_parquet(p)
        paths[name] = p
    if figures:
        for i, f in enumerate(scenario.figures(result, outdir)):
            paths[f"figure{i}"] = f
        anim = result.extra.get("animation")
        if isinstance(anim, dict):
            a = _animation(result, outdir, anim)
            if a is not None:
                paths["animation"] = a
    if report:
        from .analysis.report import write_report

        paths["report"] = write_report(outdir, lookup=lambda _folder: scenario)
    return paths
