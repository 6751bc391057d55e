"""Did a run fail? The checks a bench engineer makes before trusting a result (issue 13.3).

A run has failed when

* its simulation diverged: a true (not measured) channel of the trajectory is NaN or infinite,
  or a position-like channel (unit m or rad) exceeds :data:`EXPLODED` -- reported as divergence
  of the integrator, with the first time and channel, never as a sensor fault;
* every control sample was faulted (the ``fault`` channel is never 0: the controller held its
  initial command throughout);
* its metrics cannot be computed: the metrics are empty, or every numeric metric is undefined;
* its preset says so (``extra["failure"]``: e.g. ``panda-limits`` when a limit was not held); a
  preset that judged its run itself puts ``extra["failure"] = None`` when the run passed;
* a limit slipped: a ``gap_<name>`` channel that has its ``active_<name>`` (a
  LimitedController's gap s (x - b), <= 0 allowed, as the controller measures it) exceeds
  :data:`LIMIT_SLIP` in its own unit -- any scenario file with a ``[limits]`` table, not only
  a preset with its own check;
* otherwise, one of its pass flags is false (the ``pass`` table, or ``all_pass``): the reason
  names every false flag, and the measured value of each flag named after a metric
  (``"<metric> < <threshold>"``, :func:`threshold_flags`). A run whose pass flags say it did not
  do what it was designed to do is a failed run (exit 3), whatever the other metrics.

Measured channels (``*_meas``, ``*_meas_<i>``) may hold NaN during a sensor fault, which the
controller handles (``fault = 1``); they are not evidence of divergence.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from ..core.results import RunResult
from ..core.trajectory import Trajectory

#: a position beyond this many metres (or radians) is an exploded simulation, not a motion
EXPLODED = 1e6

_MEASURED = re.compile(r".*_meas(_\d+)?$")
#: a limit's gap beyond this (m, rad, m/s or rad/s past its bound) is a limit not held
LIMIT_SLIP = 1e-3


def limit_slip(traj: Trajectory) -> str | None:
    """The first limit whose measured gap exceeds LIMIT_SLIP (module docstring), or None."""
    for key in traj:
        if not key.startswith("gap_") or f"active_{key[4:]}" not in traj:
            continue  # only a limit's own pair of channels (gap_<name>, active_<name>)
        g = np.asarray(traj[key], dtype=float)
        bad = np.flatnonzero(g > LIMIT_SLIP)
        if bad.size:
            k = int(bad[0])
            t = float(traj.t[k])
            return (f"limit {key[4:]} not held: its gap reached {float(np.max(g)):.4g} (past "
                    f"its bound by more than {LIMIT_SLIP:g}) from t = {t:.4g} s")
    return None


def _true_channels(traj: Trajectory) -> Iterator[str]:
    for name in traj:
        if name != "t" and not _MEASURED.match(name):
            yield name


def _all_sound(x: np.ndarray, positional: bool) -> bool:
    """Is every sample finite (and, ``positional``, within EXPLODED)? Without a temporary
    array: a finite sum has no NaN or infinite term (a sum that overflows is answered False, and
    the caller then looks at the samples one by one, as for any False)."""
    with np.errstate(all="ignore"):  # an overflow of the sum is an answer, not a warning
        if positional:  # a NaN makes max and min NaN, an infinity is beyond EXPLODED
            return float(np.max(x)) <= EXPLODED and float(np.min(x)) >= -EXPLODED
        return math.isfinite(float(np.sum(x)))


def _row_major_base(x: np.ndarray) -> np.ndarray | None:
    """The row-major 2-D float64 array of which ``x`` is a column (the state a loop records
    time-major), else None."""
    b = x.base
    if (not isinstance(b, np.ndarray) or b.ndim != 2 or not b.flags.c_contiguous
            or b.dtype != np.float64 or x.dtype != np.float64 or x.shape[0] != b.shape[0]
            or x.strides != (b.strides[0],)):
        return None
    offset = x.__array_interface__["data"][0] - b.__array_interface__["data"][0]
    return b if 0 <= offset < b.strides[0] else None


class _Extremes:
    """Screens the columns of a row-major 2-D array (a loop's time-major state) together: one
    contiguous pass for the max and one for the min of the whole array instead of strided
    passes per column (a NaN makes both NaN, an infinity one of them)."""

    def __init__(self) -> None:
        self._done: dict[int, tuple[np.ndarray, float, float]] = {}

    def sound(self, x: np.ndarray, positional: bool) -> bool:
        """:func:`_all_sound` of ``x``: True at once when ``x`` is a column of an array whose
        every element is finite (and, ``positional``, within EXPLODED); otherwise ``x``'s own
        screen."""
        b = _row_major_base(x)
        if b is not None:
            if id(b) not in self._done or self._done[id(b)][0] is not b:
                with np.errstate(all="ignore"):
                    self._done[id(b)] = (b, float(np.max(b)), float(np.min(b)))
            _, top, bottom = self._done[id(b)]
            if math.isfinite(top) and math.isfinite(bottom) and (
                    not positional or (top <= EXPLODED and bottom >= -EXPLODED)):
                return True
        return _all_sound(x, positional)


def divergence(traj: Trajectory) -> str | None:
    """The first sign of a diverged simulation in ``traj`` (module docstring), or None."""
    t = np.asarray(traj["t"], dtype=float) if "t" in traj else None
    start = 0  # before the first valid control step a controller channel may be undefined
    if "fault" in traj:
        ok = np.asarray(traj["fault"], dtype=float) == 0
        if ok.size == 0 or not ok.any():
            return None  # never acted: run_failure reports that instead
        start = int(np.argmax(ok))
    first: tuple[int, str, str] | None = None
    extremes = _Extremes()
    for name in _true_channels(traj):
        x = np.asarray(traj[name], dtype=float)
        if x.ndim != 1 or x.size == 0:
            continue
        spec = traj.specs.get(name)
        positional = spec is not None and spec.unit in ("m", "rad")
        if extremes.sound(x, positional):
            continue  # nothing non-finite, nothing beyond EXPLODED: the tests below find nothing
        bad = ~np.isfinite(x)
        bad[:start] = False
        what = "non-finite"
        if spec is not None and spec.unit in ("m", "rad"):
            huge = np.abs(np.where(bad, 0.0, x)) > EXPLODED
            if huge.any() and (not bad.any() or np.argmax(huge) < np.argmax(bad)):
                bad, what = huge, f"beyond {EXPLODED:g} {spec.unit}"
        if bad.any():
            i = int(np.argmax(bad))
            if first is None or i < first[0]:
                first = (i, name, what)
    if first is None:
        return None
    i, name, what = first
    when = f" at t = {t[i]:.6g} s" if t is not None and i < t.size else ""
    return (f"the simulation diverged{when}: channel '{name}' became {what} "
            "(integrator divergence; check the step, the gains and the contact stiffness)")


def _numeric_leaves(value: Any) -> Iterator[float | None]:
    if isinstance(value, dict):
        for v in value.values():
            yield from _numeric_leaves(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _numeric_leaves(v)
    elif value is None:
        yield None
    elif isinstance(value, (bool, int, float)) and not isinstance(value, bool):
        yield float(value)


def run_failure(result: RunResult) -> str | None:
    """Why ``result`` is a failed run (module docstring), or None when it is not."""
    traj = result.trajectory
    if "fault" in traj and np.asarray(traj["fault"]).size > 0:
        f = np.asarray(traj["fault"], dtype=float)
        if np.all(f != 0):
            return "every control sample was faulted: the controller never acted"
    reason = divergence(traj)
    if reason is not None:
        return reason
    judged = "failure" in result.extra  # the preset judged its own pass flags
    told = result.extra.get("failure")  # e.g. a limit not held
    if isinstance(told, str) and told:
        return told
    slip = limit_slip(traj)
    if slip is not None:
        return slip
    if not result.metrics:
        return "the run produced no metrics"
    leaves = list(_numeric_leaves(result.metrics))
    if leaves and all(v is None or not math.isfinite(v) for v in leaves):
        return "the metrics could not be computed (every numeric metric is undefined)"
    return None if judged else false_flags(result.metrics)


def threshold_flags(metrics: dict[str, Any],
                    rules: Iterable[tuple[str, Callable[[float], bool]]]) -> dict[str, bool]:
    """Pass flags named ``"<metric> <criterion>"`` (the metric's key first, dotted for a nested
    one: ``"push_recovery_deviation.with_observer < 0.1"``), each ``test(value)`` of that
    metric. A flag whose metric is undefined (None or NaN: its samples do not exist in the run,
    e.g. no contact in a short run) is left out, not passed."""
    flags: dict[str, bool] = {}
    for name, test in rules:
        v = _metric(metrics, name.split(" ", 1)[0])
        if v is not None and math.isfinite(v):
            flags[name] = bool(test(v))
    return flags


def _metric(metrics: dict[str, Any], key: str) -> float | None:
    """The numeric metric at a dotted ``key`` of ``metrics``, or None."""
    v: Any = metrics
    for part in key.split("."):
        if not isinstance(v, dict) or part not in v:
            return None
        v = v[part]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def false_flags(metrics: dict[str, Any]) -> str | None:
    """'pass flags not met: ...' naming the false flags of ``metrics`` (its ``pass`` table, or
    ``all_pass``) and the measured value of each flag named after a metric, or None when every
    flag holds or there are none."""
    flags = metrics.get("pass")
    bad = [k for k, ok in flags.items() if ok is False] if isinstance(flags, dict) else []
    measured = [f"{key} = {v:.4g}" for key, v in
                ((k.split(" ", 1)[0], _metric(metrics, k.split(" ", 1)[0])) for k in bad)
                if v is not None]
    if bad and measured:
        return f"pass flags not met: {'; '.join(bad)} (measured: {', '.join(measured)})"
    if not bad and metrics.get("all_pass") is False:  # per-case tables (e.g. multilateral)
        bad = [f"{case}: {k}" for case, m in metrics.items() if isinstance(m, dict)
               and isinstance(m.get("pass"), dict) for k, ok in m["pass"].items() if ok is False]
        if metrics.get("no_chattering") is False:
            bad.append("no chattering")
        bad = bad or ["all_pass"]
    return f"pass flags not met: {'; '.join(bad)}" if bad else None
