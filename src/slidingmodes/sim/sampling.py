"""The periods of a sampled-data run: :class:`Timing` and which sensor samples at which tick."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import ParameterError
from .sensors import Sensor


def _ratio(big: float, small: float, what: str, field: str) -> int:
    r = big / small
    n = round(r)
    if n < 1 or abs(r - n) > 1e-6 * max(1.0, r):
        raise ParameterError(
            field, small, f"a period that divides the {what} ({big:g} s) an integer number of times"
        )
    return int(n)


@dataclass(frozen=True)
class Timing:
    """The periods of a sampled-data run (validated).

    Args:
        control_period: T_c [s].
        integration_step: h [s]; must divide every sensor period.
        duration: simulated time [s]; rounded down to whole control periods.
    """

    control_period: float
    integration_step: float
    duration: float

    def __post_init__(self) -> None:
        for field, val in (
            ("control_period", self.control_period),
            ("integration_step", self.integration_step),
            ("duration", self.duration),
        ):
            if not (val > 0) or not math.isfinite(val):
                raise ParameterError(field, val, f"{field} > 0 [s]")


def sensor_schedule(sensors: Sequence[Sensor], timing: Timing) -> tuple[int, list[list[int]]]:
    """Integration steps per base tick, and for each base tick in a control period the sensors
    that sample (indices into ``sensors``).

    The base tick is the smallest sensor period; every sensor period must divide the control
    period and be a whole number of base ticks, and the integration step must divide the base
    tick (:class:`ParameterError` naming the period otherwise)."""
    Tc = timing.control_period
    periods = [s.period if s.period is not None else Tc for s in sensors]
    base = min(periods) if periods else Tc
    n_ticks = _ratio(Tc, base, "control period", "sensor period")
    n_sub = _ratio(base, timing.integration_step, "sensor period", "integration_step")
    due: list[list[int]] = [[] for _ in range(n_ticks)]
    for i, (s, p) in enumerate(zip(sensors, periods)):
        every = _ratio(p, base, "smallest sensor period", f"sensors[{s.label}].period")
        _ratio(Tc, p, "control period", f"sensors[{s.label}].period")
        for j in range(n_ticks):
            if (j + 1) % every == 0:
                due[j].append(i)
    return n_sub, due


def control_steps(timing: Timing) -> int:
    """Control periods in ``timing.duration`` (rounded down); :class:`ParameterError` when the
    duration is shorter than one control period."""
    Tc = timing.control_period
    n_ctrl = math.floor(timing.duration / Tc + 1e-9)
    if n_ctrl < 1:
        raise ParameterError("duration", timing.duration, f"duration >= control period {Tc:g} s")
    return n_ctrl
