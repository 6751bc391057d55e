"""Presets: the post-processing of a built-in experiment (its channels, metrics and figures).

An experiment file names a preset (``preset = "pzt-force-limit"``) to get exactly the metrics
and figures of the built-in scenario; without one it gets the metrics of its ``[[metrics]]``
tables and a generic figure. Presets are registered by the scenario modules that define them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.results import RunResult
from ..core.trajectory import Trajectory
from ..core.types import MetricSpec
from ..errors import UnknownNameError

Finish = Callable[[Trajectory, Any, dict[str, Any], dict[str, Any]],
                  tuple[Trajectory, dict[str, Any], dict[str, MetricSpec]]]
Figures = Callable[[RunResult, Path], list[Path]]


@dataclass(frozen=True)
class Preset:
    """``finish(traj, experiment, parts, options) -> (traj, metrics, metric_specs)``;
    ``figures(result, outdir) -> paths``; ``channels``: documented channel names."""

    name: str
    finish: Finish
    figures: Figures
    channels: dict[str, tuple[str, str]] = field(default_factory=dict)


_PRESETS: dict[str, Preset] = {}


def register_preset(preset: Preset) -> Preset:
    _PRESETS[preset.name] = preset
    return preset


def get_preset(name: str) -> Preset:
    from ..scenarios import registry

    registry.names()  # scenario modules register their presets on import
    if name not in _PRESETS:
        raise UnknownNameError("preset", name, _PRESETS)
    return _PRESETS[name]


def preset_names() -> list[str]:
    from ..scenarios import registry

    registry.names()
    return sorted(_PRESETS)
