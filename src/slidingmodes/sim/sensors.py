"""Sensors: what turns the world's true signals into the controller's measurements.

Each :class:`Sensor` samples one true signal at its own period, adds seeded white noise, quantizes
(an encoder, an ADC) and either passes the latest sample or the average of its samples over the
control period to the controller (the paper's 100 us sensing averaged over a 1 ms control period).
A fault interval makes the sensor return NaN, to exercise the controller's fault handling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.types import FloatArray
from ..errors import ParameterError


@dataclass(frozen=True)
class Sensor:
    """One sensor.

    Args:
        signal: name of the world's true signal it reads (``"x"``, ``"F_e"``, ``"q"`` ...).
        name: name of the measurement given to the controller (default: ``signal``).
        period: sampling period [s]; None: the control period.
        quantization: resolution step [unit of the signal] (0: none); values are rounded to
            multiples of it after the noise is added.
        noise_std: RMS of additive white Gaussian noise [unit of the signal] (0: none).
        average: pass the mean of the samples of the last control period instead of the latest.
        faults: intervals [t0, t1) [s] during which the sensor reads NaN (fault injection).
    """

    signal: str
    name: str | None = None
    period: float | None = None
    quantization: float = 0.0
    noise_std: float = 0.0
    average: bool = False
    faults: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.period is not None and (not (self.period > 0) or not math.isfinite(self.period)):
            raise ParameterError(f"{self.label}.period", self.period, "period > 0 [s] or None")
        if not (self.quantization >= 0):
            raise ParameterError(f"{self.label}.quantization", self.quantization, "step >= 0")
        if not (self.noise_std >= 0):
            raise ParameterError(f"{self.label}.noise_std", self.noise_std, "noise RMS >= 0")

    @property
    def label(self) -> str:
        return self.name or self.signal


class SensorBank:
    """Run-time state of a set of sensors (noise generators, accumulators)."""

    _BLOCK = 4096

    def __init__(self, sensors: Sequence[Sensor], seed: int) -> None:
        labels = [s.label for s in sensors]
        if len(set(labels)) != len(labels):
            raise ParameterError("sensors", labels, "distinct measurement names")
        self.sensors = list(sensors)
        self._rngs = [np.random.default_rng([int(seed), i]) for i in range(len(sensors))]
        self._noise: list[FloatArray | None] = [None] * len(sensors)
        self._noise_pos = [0] * len(sensors)
        self._sum: list[FloatArray | None] = [None] * len(sensors)
        self._count = [0] * len(sensors)
        self._last: list[FloatArray | None] = [None] * len(sensors)

    def _draw(self, i: int, size: int) -> FloatArray:
        blk = self._noise[i]
        pos = self._noise_pos[i]
        if blk is None or pos + size > blk.shape[0]:
            blk = self._rngs[i].standard_normal(max(self._BLOCK, size))
            self._noise[i] = blk
            pos = 0
        self._noise_pos[i] = pos + size
        return blk[pos : pos + size]

    def sample(self, t: float, signals: dict[str, FloatArray], due: Sequence[int]) -> None:
        """Take a sample at time t for the sensors with indices ``due``."""
        for i in due:
            s = self.sensors[i]
            val = np.asarray(signals[s.signal], dtype=float).reshape(-1)
            if s.noise_std > 0:
                val = val + s.noise_std * self._draw(i, val.size)
            if s.quantization > 0:
                val = np.round(val / s.quantization) * s.quantization
            for t0, t1 in s.faults:
                if t0 <= t < t1:
                    val = np.full_like(val, np.nan)
            if val is signals[s.signal]:
                val = val.copy()
            self._last[i] = val
            if s.average:
                acc = self._sum[i]
                self._sum[i] = val.copy() if acc is None else acc + val
                self._count[i] += 1

    def read(self) -> dict[str, FloatArray]:
        """The measurements for the controller; resets the averaging windows."""
        out: dict[str, FloatArray] = {}
        for i, s in enumerate(self.sensors):
            if s.average and self._count[i] > 0:
                acc = self._sum[i]
                out[s.label] = (
                    acc / self._count[i] if acc is not None else np.full(1, np.nan)
                )
                self._sum[i] = None
                self._count[i] = 0
            else:
                last = self._last[i]
                if last is None:
                    raise RuntimeError(f"sensor '{s.label}' has no sample yet")
                out[s.label] = last
        return out
