"""Encoders of the reaching laws (:mod:`slidingmodes.control.reaching`): the law's code and the
offset of its gains (and per-run state) at LV_F_LAW; the kernel is :mod:`.laws`."""

from __future__ import annotations

import numpy as np

from ..control.reaching import BoundaryLayerRelay, FiniteTime, Linear, Relay, SuperTwisting
from . import layout as K
from .registry import LAWS, Encoding, gains_fit

LawCode = tuple[int, int]


@LAWS.encodes(Linear, check=gains_fit(lambda law: (law.D,)))
def _linear(law: Linear, enc: Encoding, k: int) -> LawCode:
    return K.LAW_LINEAR, enc.floats(np.broadcast_to(law.D, (k,)))


@LAWS.encodes(Relay, check=gains_fit(lambda law: (law.K,)))
def _relay(law: Relay, enc: Encoding, k: int) -> LawCode:
    return K.LAW_RELAY, enc.floats(np.broadcast_to(law.K, (k,)))


@LAWS.encodes(BoundaryLayerRelay, check=gains_fit(lambda law: (law.K, law.phi)))
def _boundary(law: BoundaryLayerRelay, enc: Encoding, k: int) -> LawCode:
    return K.LAW_BOUNDARY, enc.floats(np.concatenate(
        [np.broadcast_to(law.K, (k,)), np.broadcast_to(law.phi, (k,))]))


@LAWS.encodes(FiniteTime)
def _finite(law: FiniteTime, enc: Encoding, k: int) -> LawCode:
    return K.LAW_FINITE, enc.floats([law.rho, law.delta])


@LAWS.encodes(SuperTwisting, check=gains_fit(lambda law: (law.k1, law.k2)))
def _super_twisting(law: SuperTwisting, enc: Encoding, k: int) -> LawCode:
    """k1, k2, then the state w (zero at the start of a run) and this step's w_{k+1}."""
    return K.LAW_SUPER_TWISTING, enc.floats(np.concatenate(
        [np.broadcast_to(law.k1, (k,)), np.broadcast_to(law.k2, (k,)), np.zeros(2 * k)]))
