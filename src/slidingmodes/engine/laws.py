"""Reaching laws of the compiled step: Psi(sigma) of :mod:`slidingmodes.control.reaching`.

:func:`reaching_law` writes Psi(sigma) of a level's law (linear, relay, boundary-layer relay,
finite time, super-twisting) with the reference's operations in the reference's order;
:func:`commit_law` advances the per-run state of a stateful law (the super-twisting integral
w_{k+1} = w_k + T k2 sign(sigma_k)) when a step succeeds.
"""

from __future__ import annotations

import math

from numba import njit

from .jit_options import CALLEE
from .layout import (
    F_T,
    LAW_BOUNDARY,
    LAW_LINEAR,
    LAW_RELAY,
    LAW_SUPER_TWISTING,
    LV_F_LAW,
    LV_LAW,
)
from .memory import ld, st


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def _sign(s):  # pragma: no cover - compiled
    """np.sign: 1, -1, 0, or NaN for NaN."""
    return 1.0 if s > 0 else (-1.0 if s < 0 else (0.0 if s == 0 else s))


@njit(cache=True, error_model="numpy", inline="always")
def _finite_time(fw, p, k, osig, opsi):  # pragma: no cover - compiled
    """FiniteTime: (rho v^delta / (sigma^T sigma)) sigma, v = sigma^T sigma / 2; 0 at 0."""
    ss = 0.0
    for i in range(k):
        ss += ld(fw, osig + i) * ld(fw, osig + i)
    if ss == 0.0:
        for i in range(k):
            st(fw, opsi + i, 0.0)
        return
    vv = 0.5 * ss
    coef = ld(fw, p) * vv ** ld(fw, p + 1) / ss
    for i in range(k):
        st(fw, opsi + i, coef * ld(fw, osig + i))


@njit(cache=True, error_model="numpy", forceinline=True, **CALLEE)
def reaching_law(iw, fw, lrow, k, osig, opsi):  # pragma: no cover - compiled
    """Psi(sigma) of the level's reaching law (control.reaching) at opsi."""
    kind = ld(iw, lrow + LV_LAW)
    p = ld(iw, lrow + LV_F_LAW)
    if kind == LAW_LINEAR:
        for i in range(k):
            st(fw, opsi + i, ld(fw, p + i) * ld(fw, osig + i))
    elif kind == LAW_RELAY:
        for i in range(k):
            st(fw, opsi + i, ld(fw, p + i) * _sign(ld(fw, osig + i)))
    elif kind == LAW_BOUNDARY:
        for i in range(k):
            x = ld(fw, osig + i) / ld(fw, p + k + i)
            if x < -1.0:
                x = -1.0
            elif x > 1.0:
                x = 1.0
            st(fw, opsi + i, ld(fw, p + i) * x)
    elif kind == LAW_SUPER_TWISTING:  # k1 |s|^(1/2) sign(s) + w; w_new = w + T k2 sign(s)
        T = ld(fw, F_T)
        for i in range(k):
            s = ld(fw, osig + i)
            sg = _sign(s)
            w = ld(fw, p + 2 * k + i)
            st(fw, opsi + i, ld(fw, p + i) * math.sqrt(abs(s)) * sg + w)
            st(fw, p + 3 * k + i, w + T * ld(fw, p + k + i) * sg)
    else:
        _finite_time(fw, p, k, osig, opsi)


@njit(cache=True, error_model="numpy", inline="always")
def commit_law(iw, fw, lrow, k):  # pragma: no cover - compiled
    """The per-run state of the level's law after a successful step (super-twisting: w)."""
    if ld(iw, lrow + LV_LAW) == LAW_SUPER_TWISTING:
        p = ld(iw, lrow + LV_F_LAW)
        for i in range(k):
            st(fw, p + 2 * k + i, ld(fw, p + 3 * k + i))

