"""Presets: the post-processing of a built-in experiment (its channels, metrics and figures).

An experiment file names a preset (``preset = "pzt-force-limit"``) to get exactly the metrics
and figures of the built-in scenario; without one it gets the metrics of its ``[[metrics]]``
tables and a generic figure. A preset is the module ``preset.py`` of a built-in's home
(:mod:`.homes`) defining ``PRESET = Preset(...)``; a file may also name a preset module of its
own by path (``preset = "my_preset.py"``, relative to the file).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.results import RunResult
from ..core.trajectory import Trajectory
from ..core.types import MetricSpec
from ..errors import ConfigError, UnknownNameError
from .built import Built
from .homes import BUILTIN_ROOT, PRESET_FILE, experiment_homes, load_module
from .scenario import ProgressFn
from .schema import Experiment


@dataclass
class Finished:
    """What a preset makes of a run: the trajectory (channels renamed or added), the metrics
    and their units, extra tables (written as parquet) and extra entries of run.json."""

    trajectory: Trajectory
    metrics: dict[str, Any]
    metric_specs: dict[str, MetricSpec]
    tables: dict[str, Trajectory] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


#: ``finish(traj, experiment, parts, options, progress)``; ``progress`` reports the preset's own
#: runs (a comparison run), None when nobody listens
Finish = Callable[[Trajectory, Experiment, Built, dict[str, Any], ProgressFn | None], Finished]
Figures = Callable[[RunResult, Path], list[Path]]


def one_run(options: dict[str, Any]) -> int:
    """The default of :attr:`Preset.runs`: one simulation per run."""
    return 1


@dataclass(frozen=True)
class Preset:
    """A preset.

    Attributes:
        name: its name. finish: :data:`Finish`. figures: ``figures(result, outdir) -> paths``.
        channels: documented channel names -> (unit, meaning).
        runs: number of simulations of a run, given the preset options (the preset's own
            comparison runs included; progress is shared among them).
        record_warnings: warning classes recorded during the run (listed in run.json
            ``warnings``) and issued again after it.
        doc: the long description (the preset module's docstring).
    """

    name: str
    finish: Finish
    figures: Figures
    channels: dict[str, tuple[str, str]] = field(default_factory=dict)
    runs: Callable[[dict[str, Any]], int] = one_run
    record_warnings: tuple[type[Warning], ...] = ()
    doc: str = ""


def load_preset(path: Path) -> Preset:
    """The ``PRESET`` of the preset module ``path`` (loaded once per process)."""
    mod = load_module(path)
    pre = getattr(mod, "PRESET", None)
    if not isinstance(pre, Preset):
        raise ConfigError(f"{path}: a preset module defines PRESET = Preset(...)")
    if not pre.doc and mod.__doc__:
        pre = dataclasses.replace(pre, doc=mod.__doc__.strip())
    return pre


def preset_path(value: str, base_dir: Path, root: Path = BUILTIN_ROOT) -> Path:
    """The module a file's ``preset`` names: a path ending in ``.py`` (relative to ``base_dir``)
    or the name of a built-in experiment (its home's ``preset.py``)."""
    if value.endswith(".py"):
        p = Path(value)
        return p if p.is_absolute() else Path(base_dir) / p
    names = experiment_homes(root)
    if value not in names:
        raise UnknownNameError("preset", value, names)
    return names[value] / PRESET_FILE


def find_preset(value: str, base_dir: Path) -> Preset:
    """The preset a file names (:func:`preset_path`)."""
    return load_preset(preset_path(value, base_dir))
