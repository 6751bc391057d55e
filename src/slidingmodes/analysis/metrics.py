"""Metric building blocks: pure functions of trajectory arrays.

Scenario metrics are assembled from these; nothing here recomputes the physics.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..core.types import FloatArray

BoolArray = NDArray[np.bool_]


def rms(x: FloatArray, mask: BoolArray | None = None) -> float:
    """Root mean square of ``x`` (over ``mask``); NaN if empty."""
    a = np.asarray(x, dtype=float)
    if mask is not None:
        a = a[mask]
    if a.size == 0:
        return math.nan
    return float(np.sqrt(np.mean(a * a)))


def max_abs(x: FloatArray, mask: BoolArray | None = None) -> float:
    a = np.asarray(x, dtype=float)
    if mask is not None:
        a = a[mask]
    return float(np.max(np.abs(a))) if a.size else math.nan


def segments(mask: BoolArray) -> list[tuple[int, int]]:
    """Contiguous runs of True as half-open index intervals [start, stop)."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(m.astype(np.int8))
    starts: list[int] = [int(i) for i in np.flatnonzero(d == 1) + 1]
    stops: list[int] = [int(i) for i in np.flatnonzero(d == -1) + 1]
    if m[0]:
        starts.insert(0, 0)
    if m[-1]:
        stops.append(m.size)
    return list(zip(starts, stops))


def transitions(x: FloatArray) -> int:
    """Number of changes of value of a piecewise-constant channel (a mode); samples without a
    value (NaN, e.g. while a fault held the command) are skipped."""
    a = np.asarray(x)
    a = a[~np.isnan(a)] if a.dtype.kind == "f" else a
    return int(np.count_nonzero(a[1:] != a[:-1])) if a.size > 1 else 0


def _ordered(t: FloatArray) -> bool:
    """Sample times in order (non-decreasing, no NaN): a trajectory's."""
    return t.ndim == 1 and bool(np.all(t[1:] >= t[:-1]))


def at_or_after(t: FloatArray, t0: float) -> slice | BoolArray:
    """The samples with ``t >= t0``: a slice of ordered sample times (views, no copies of the
    channels it selects), else the mask ``t >= t0``; either selects the same samples."""
    if _ordered(t):
        return slice(int(np.searchsorted(t, t0, side="left")), None)
    return t >= t0


def exclude_after(t: FloatArray, events: FloatArray, window: float) -> BoolArray:
    """Mask that is False within ``window`` seconds after any event time (``te <= t < te +
    window``). Sample times in order (a trajectory's) are cut by bisection, others sample by
    sample: the same mask."""
    keep = np.ones(t.shape, dtype=bool)
    events = np.atleast_1d(events)
    if events.size == 0:
        return keep
    if _ordered(t):  # [lo, hi) each
        lo = np.searchsorted(t, events, side="left")
        hi = np.searchsorted(t, events + window, side="left")
        for a, b in zip(lo.tolist(), hi.tolist()):
            keep[a:b] = False
        return keep
    for te in events:
        keep &= ~((t >= te) & (t < te + window))
    return keep


def loglog_slope(x: FloatArray, y: FloatArray) -> float:
    """Least-squares slope of log y against log x (NaN if fewer than two positive points)."""
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    ok = (xa > 0) & (ya > 0) & np.isfinite(ya)
    if np.count_nonzero(ok) < 2:
        return math.nan
    return float(np.polyfit(np.log(xa[ok]), np.log(ya[ok]), 1)[0])
