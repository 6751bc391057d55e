"""What a run will cost, estimated before it runs (issue 13.8).

:func:`estimate` counts, from the built parts of an experiment, the recorded rows (control
periods, or every integration step with ``record = "integration"``), the recorded channels (plant
state or signals, measurements, every channel of the controller and its manifolds) and the integration steps.
:func:`check_resources` refuses, with a :class:`~slidingmodes.errors.ConfigError` that gives the
estimate and the remedy, a run whose trajectory would need more than :data:`MEMORY_FRACTION` of
the machine's memory, or absurd work: more than :data:`MAX_SUBSTEPS` integration steps per
control period or :data:`MAX_INTEGRATION_STEPS` in all.

The memory figure is ``rows x channels x 8 bytes x`` :data:`COPIES` (the loop's buffers, the
trajectory and the table written to Parquet exist at once).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ..sim.sampling import Timing
from .built import Built, BuiltCases, BuiltRun, BuiltSites

#: share of the machine's memory a run's trajectory may take
MEMORY_FRACTION = 0.5
#: copies of the trajectory that exist at once (loop buffers, Trajectory, Parquet table)
COPIES = 3
#: most integration steps per control period, and in a whole run
MAX_SUBSTEPS = 100_000
MAX_INTEGRATION_STEPS = 2_000_000_000


@dataclass(frozen=True)
class Estimate:
    """The size of a run: recorded ``rows`` and ``channels``, integration ``steps`` in all and
    per control period (``substeps``), and the trajectory's memory [bytes]."""

    rows: int
    channels: int
    steps: int
    substeps: int
    memory: int


def machine_memory() -> int:
    """Physical memory of the machine [bytes] (sysconf where it has it, the same figure as
    psutil's ``virtual_memory().total`` on Linux, without psutil's import: 30-60 ms of every
    run; psutil elsewhere)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows)
        import psutil

        return int(psutil.virtual_memory().total)


def run_estimate(timing: Timing, world: Any, sensors: Sequence[Any],
                 controllers: Sequence[Any], record: str = "control") -> Estimate:
    """The size of one simulated run (:class:`Estimate`) of ``world`` with these sensors and
    controllers (each with ``channel_specs()``) over ``timing``; for a study's own runs, which
    are not built experiments (e.g. ``boundary-layer``'s)."""
    tm = timing
    # the ratio can overflow a float (duration 1e308 s): clamp it, the check refuses it anyway
    n_ctrl = max(1, math.floor(min(tm.duration / tm.control_period, 1e300) + 1e-9))
    substeps = max(1, round(tm.control_period / tm.integration_step))
    rows = n_ctrl * substeps + 1 if record == "integration" else n_ctrl
    channels = 1 + max(int(world.n_state), len(world.signal_specs())) + len(sensors)
    for c in controllers:
        channels += len(c.channel_specs())
    return Estimate(rows, channels, n_ctrl * substeps, substeps, rows * channels * 8 * COPIES)


def _one(parts: BuiltRun | BuiltSites, record: str) -> Estimate:
    controllers = ([s.controller for s in parts.sites] if isinstance(parts, BuiltSites)
                   else [parts.controller])
    return run_estimate(parts.timing, parts.world, parts.sensors, controllers, record)


def estimate(parts: Built, record: str = "control") -> Estimate:
    """The size of a run of ``parts`` (:class:`Estimate`; the cases of a ``[[cases]]``
    experiment add up, their largest step count per period counts)."""
    if not isinstance(parts, BuiltCases):
        return _one(parts, record)
    each = [_one(c.parts, c.experiment.timing.record) for c in parts.cases]
    if not each:
        return Estimate(0, 0, 0, 0, 0)
    return Estimate(max(e.rows for e in each), sum(e.channels for e in each),
                    sum(e.steps for e in each), max(e.substeps for e in each),
                    sum(e.memory for e in each))


def _bytes(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} TB"  # pragma: no cover


def check_resources(parts: Built, record: str = "control", *, where: str = "",
                    memory_limit: float | None = None) -> Estimate:
    """Refuse a run that would exceed the memory limit (default :data:`MEMORY_FRACTION` of the
    machine's memory) or the work limits; returns the estimate otherwise."""
    return check_estimate(estimate(parts, record), record, where=where,
                          memory_limit=memory_limit)


def check_estimate(est: Estimate, record: str = "control", *, where: str = "",
                   memory_limit: float | None = None) -> Estimate:
    """:func:`check_resources` of an estimate (:func:`run_estimate` for a study's own runs)."""
    at = f"{where}: " if where else ""
    if est.substeps > MAX_SUBSTEPS:
        raise ConfigError(f"{at}timing: {est.substeps} integration steps per control period "
                          f"(more than {MAX_SUBSTEPS}); lower 'substeps' (or integration_step "
                          "coarser)")
    if est.steps > MAX_INTEGRATION_STEPS:
        raise ConfigError(f"{at}timing: the run needs {est.steps:.3g} integration steps (more "
                          f"than {MAX_INTEGRATION_STEPS:.3g}); shorten 'duration', lengthen the "
                          "control period or lower 'substeps'")
    limit = MEMORY_FRACTION * machine_memory() if memory_limit is None else memory_limit
    if est.memory > limit:
        rec = (" or record = 'control' (one row per control period)" if record == "integration"
               else "")
        raise ConfigError(f"{at}timing: the trajectory would need about {_bytes(est.memory)} "
                          f"({est.rows} rows x {est.channels} channels), more than the limit of "
                          f"{_bytes(limit)} (half the machine's memory); shorten 'duration' or "
                          f"lengthen the control period{rec}")
    return est
