"""What a run produces (:class:`RunResult`) and the base of every parameter model it carries
(:class:`ScenarioParams`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict

from .trajectory import Trajectory
from .types import MetricSpec


class ScenarioParams(BaseModel):
    """Base of every scenario's parameter model: strict about unknown names."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


@dataclass
class RunResult:
    """What a scenario run produces.

    Attributes:
        scenario: scenario name. params: the validated parameters.
        trajectory: the run's trajectory (for studies: their representative time series).
        metrics: JSON-serializable metrics (floats, ints, bools, lists, nested dicts).
        metric_specs: unit and meaning of each top-level metric.
        tables: extra tables (name -> Trajectory-like column dict), written as parquet.
        wall_time: seconds spent in the run.
    """

    scenario: str
    params: ScenarioParams
    trajectory: Trajectory
    metrics: dict[str, Any]
    metric_specs: dict[str, MetricSpec]
    tables: dict[str, Trajectory] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
