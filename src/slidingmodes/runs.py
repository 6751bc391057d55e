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
from pathlib import Path
from typing import Any

from .core.results import RunResult
from .core.types import jsonable
from .experiment.scenario import Scenario


def versions() -> dict[str, str]:
    """Versions of Python and of the libraries a run depends on."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("slidingmodes", "numpy", "scipy", "numba", "pin", "mujoco", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def new_run_dir(base: Path, scenario: str) -> Path:
    """A fresh folder ``base/<scenario>-<UTC timestamp>[-n]``."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    d = base / f"{scenario}-{stamp}"
    i = 1
    while d.exists():
        d = base / f"{scenario}-{stamp}-{i}"
        i += 1
    return d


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
    trajectory: bool = True, report: bool = True,
) -> dict[str, Path]:
    """Write a run folder (see module docstring); returns the written files by role.

    ``trajectory=False`` leaves out ``trajectory.parquet`` (sweeps keep only metrics by default);
    ``report=False`` leaves out ``report.html`` (written last, from the folder's files)."""
    outdir.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    m = outdir / "metrics.json"
    m.write_text(json.dumps(jsonable(result.metrics), indent=2, sort_keys=False) + "\n")
    paths["metrics"] = m
    info = {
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
