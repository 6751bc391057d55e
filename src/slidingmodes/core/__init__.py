"""Foundation types shared by every layer (the bottom of the import layers, above
:mod:`slidingmodes.errors`): array aliases, channel and metric specs, the controller's model
state and the per-sample context, task maps, the measurement, the trajectory and the run result.

Nothing here imports another part of slidingmodes except :mod:`slidingmodes.errors`.
"""

from .model import Context, ControlModel, ModelState, TaskEval, TaskMap
from .results import RunResult, ScenarioParams
from .trajectory import Trajectory
from .types import ChannelSpec, FloatArray, Measurement, MetricSpec, jsonable

__all__ = [
    "ChannelSpec",
    "Context",
    "ControlModel",
    "FloatArray",
    "Measurement",
    "MetricSpec",
    "ModelState",
    "RunResult",
    "ScenarioParams",
    "TaskEval",
    "TaskMap",
    "Trajectory",
    "jsonable",
]
