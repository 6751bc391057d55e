"""What a run produces: :class:`RunResult` and the units of its metrics (:class:`MetricSpec`).

The scenario interface itself is :mod:`slidingmodes.experiment.scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from ..sim.trajectory import Trajectory


@dataclass(frozen=True)
class MetricSpec:
    """Unit and meaning of a metric."""

    unit: str
    description: str


@dataclass
class RunResult:
    """What a scenario run produces.

    Attributes:
        scenario: scenario name. params: the validated parameters (the scenario's
            :class:`~slidingmodes.experiment.scenario.ScenarioParams` model).
        trajectory: the run's trajectory (for studies: their representative time series).
        metrics: JSON-serializable metrics (floats, ints, bools, lists, nested dicts).
        metric_specs: unit and meaning of each top-level metric.
        tables: extra tables (name -> Trajectory-like column dict), written as parquet.
        wall_time: seconds spent in the run.
    """

    scenario: str
    params: BaseModel
    trajectory: Trajectory
    metrics: dict[str, Any]
    metric_specs: dict[str, MetricSpec]
    tables: dict[str, Trajectory] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
