"""Encoders of the references (:mod:`slidingmodes.references`): one term row each (the kernel is
:func:`~.kinematics.eval_reference`); a ``SumReference`` is flattened into its terms."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..references import Circle, Constant, Ramp, Sinusoid, SumReference, Waypoints
from . import layout as K
from .registry import REFERENCES, Encoding


def _row(ref: Any, kind: int, pf: int, n: int = 0) -> list[list[int]]:
    row = [0] * K.RT_W
    row[K.RT_TYPE] = kind
    row[K.RT_DIM] = ref.dim
    row[K.RT_PF] = pf
    row[K.RT_N] = n
    return [row]


@REFERENCES.encodes(Constant)
def _constant(ref: Constant, enc: Encoding) -> list[list[int]]:
    return _row(ref, K.R_CONSTANT, enc.floats(ref.value))


@REFERENCES.encodes(Sinusoid)
def _sinusoid(ref: Sinusoid, enc: Encoding) -> list[list[int]]:
    return _row(ref, K.R_SINUSOID, enc.floats(
        np.concatenate([ref.offset, ref.amplitude, ref.omega, ref.phase])))


@REFERENCES.encodes(Circle)
def _circle(ref: Circle, enc: Encoding) -> list[list[int]]:
    return _row(ref, K.R_CIRCLE, enc.floats(
        np.concatenate([ref.center, [ref.radius, ref.omega, ref.phase], ref.u, ref.w])))


@REFERENCES.encodes(Ramp)
def _ramp(ref: Ramp, enc: Encoding) -> list[list[int]]:
    return _row(ref, K.R_RAMP, enc.floats(
        np.concatenate([ref.start, ref.end, [ref.t0, ref.duration]])))


def _spline_check(ref: Waypoints, path: str, controller: Any) -> str | None:
    c = ref.coefficients
    m = ref.times.size
    if c.shape != (4, m - 1, ref.dim) or not np.array_equal(ref.breakpoints, ref.times):
        return f"{path}: a Waypoints spline of unexpected form"
    return None


@REFERENCES.encodes(Waypoints, check=_spline_check)
def _waypoints(ref: Waypoints, enc: Encoding) -> list[list[int]]:
    """The cubic spline's breakpoints, end points and coefficients (4, m - 1, dim)."""
    return _row(ref, K.R_SPLINE, enc.floats(np.concatenate(
        [ref.times, ref.points[0], ref.points[-1],
         ref.coefficients.ravel()])), ref.times.size)


def _sum_check(ref: SumReference, path: str, controller: Any) -> str | None:
    for i, p in enumerate(ref.parts):
        why = REFERENCES.reason(p, f"{path}.parts[{i}]", controller)
        if why:
            return why
        if p.dim != ref.dim:
            return f"{path}: a sum of references of different dimensions"
    return None


@REFERENCES.encodes(SumReference, check=_sum_check)
def _sum(ref: SumReference, enc: Encoding) -> list[list[int]]:
    """The parts' terms, summed by the kernel in order (r_0 + r_1 + ...)."""
    rows: list[list[int]] = []
    for p in ref.parts:
        rows += REFERENCES.encode(p, enc)
    return rows
