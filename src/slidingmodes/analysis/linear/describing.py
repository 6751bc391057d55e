"""The describing-function prediction of a relay's limit cycle (chattering) in a sampled loop.

A relay Psi = K sign(sigma) has no linear model, but for a sinusoidal sigma of amplitude a its
describing function is a real gain N(a) (``ct.describing_function``; 4 K / (pi a) for the ideal
relay). Harmonic balance: the loop chatters at the amplitude a and frequency w at which the loop
with the relay replaced by the linear law Psi = N(a) sigma has a pair of poles on the unit circle
at z = exp(+-j w T). So the prediction needs only the linear model of the loop with a linear
reaching law of gain D (the same controller object, its relay swapped for ``Linear(D)``): the
gain D* at which the loop loses stability (bisection), the angle of its critical poles there,
and the amplitude solving N(a) = D*.

This assumes the loop filters the relay's harmonics (its lag and the plant's resonance well below
the sampling rate) and a relay without hysteresis; it says nothing of a relay whose cycle is
locked to the sampling (period 2 T).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import control as ct
import numpy as np

from ...core.types import FloatArray
from ...errors import ModelError
from .bisect import bisect_bracket
from .loop import ModeResult


@dataclass(frozen=True)
class RelayPrediction:
    """The predicted limit cycle.

    Attributes:
        gain: D* [1/s], the linear-law gain at which the loop loses stability.
        frequency: the limit cycle's frequency [Hz] (the critical poles' angle / (2 pi T)).
        amplitude: the amplitude of sigma's fundamental [unit of sigma] (N(a) = D*).
        radius: the spectral radius just above D* (check: 1 within the bisection tolerance).
    """

    gain: float
    frequency: float
    amplitude: float
    radius: float


def relay_limit_cycle(loop_at: Callable[[float], ModeResult],
                      relay: Callable[[FloatArray], FloatArray], d_lo: float, d_hi: float,
                      *, rtol: float = 1e-4) -> RelayPrediction:
    """The limit cycle of ``relay`` (a static odd map sigma -> Psi) in the loop whose linear model
    with the linear law of gain D is ``loop_at(D)`` (module docstring); ``d_lo`` (stable) and
    ``d_hi`` (unstable) bracket the loss of stability."""
    br = bisect_bracket(lambda d: loop_at(d).stable, d_lo, d_hi, rtol=rtol)
    if br is None:
        raise ModelError(f"the loop does not lose stability between D = {d_lo:g} and {d_hi:g} "
                         "1/s: no relay limit cycle predicted there")
    d_star = br[1]
    crit = loop_at(d_star)
    z = crit.poles[int(np.argmax(np.abs(crit.poles)))]
    freq = abs(float(np.angle(z))) / (2 * math.pi * crit.T)

    def gain(a: float) -> float:
        return float(np.real(np.ravel(ct.describing_function(relay, [a]))[0]))

    # N(a) decreases with a: bracket and bisect N(a) = D*
    lo, hi = 1e-12, 1.0
    while gain(hi) > d_star:
        hi *= 10.0
    while gain(lo) < d_star:  # pragma: no cover - N(a) -> inf as a -> 0 for a relay
        lo /= 10.0
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if gain(mid) > d_star:
            lo = mid
        else:
            hi = mid
        if hi / lo < 1 + 1e-6:
            break
    return RelayPrediction(d_star, freq, math.sqrt(lo * hi), crit.spectral_radius)
