"""Small foundation types: the float array alias, channel and metric specs, one measurement and
the JSON conversion every file writer uses."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: The one alias for float64 arrays (shapes are given where used).
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ChannelSpec:
    """Documentation of a trajectory channel: unit and meaning."""

    unit: str
    description: str


@dataclass(frozen=True)
class MetricSpec:
    """Unit and meaning of a metric."""

    unit: str
    description: str


@dataclass
class Measurement:
    """One sample as the controller receives it: time [s] and every sensor signal by name."""

    t: float
    signals: dict[str, FloatArray]


def jsonable(x: Any) -> Any:
    """``x`` with tuples as lists, numpy scalars as Python numbers, dictionary keys as strings and
    NaN/inf as None, recursively: what ``json.dumps`` writes without loss of meaning."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
