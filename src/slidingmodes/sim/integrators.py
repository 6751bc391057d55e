"""Fixed-step integrators of the simulator: one clear Python reference and a compiled fast path.

Both integrate y' = f(t, y, u) with the command u held constant (zero-order hold) over ``n``
classical RK4 steps of size ``h``. The compiled version takes a numba ``rhs(t, y, u, p, dy)``
selected by an integer identifier (numba caches module-level functions only, and calling a
first-class function argument costs several microseconds per call); the tests compare it against
the reference. The PZT's right-hand side (and :func:`rhs_by_kind`, :func:`rk4_steps`) are
inlined into their callers (``inline="always"``, numba's IR inlining: the same operations in the
same order): a call per stage, with five arrays passed, cost about as much as the arithmetic of
the stage. For the PZT, :func:`rk4_steps` holds the state in scalars (``_pzt_rk4_steps`` on
:func:`~slidingmodes.plants.piezo.pzt_derivative`, the rhs's scalar form): the same operations
in the same order as the array loop, without storing and reloading the stages.
``pzt_derivative`` itself is a function of its own, which LLVM inlines (numba's IR inlining of
its four calls per step cost about 4 s of the 1-DOF loop's cold compile). The Axis1D's rhs
(a loop of sines) stays a call: inlined four times per RK4 step into the 1-DOF loop it
multiplied the loop's compile time.
"""

from __future__ import annotations

from collections.abc import Callable

import numba as nb
import numpy as np

from ..core.types import FloatArray
from ..plants.axis import axis_rhs
from ..plants.piezo import pzt_derivative, pzt_rhs


def rk4_reference(
    f: Callable[[float, FloatArray, FloatArray], FloatArray],
    y: FloatArray,
    t: float,
    u: FloatArray,
    h: float,
    n: int,
    record: FloatArray | None = None,
) -> FloatArray:
    """n RK4 steps of f from (t, y) with u held; fills ``record[i]`` with the state after step i."""
    y = np.array(y, dtype=float)
    for i in range(n):
        k1 = f(t, y, u)
        k2 = f(t + 0.5 * h, y + 0.5 * h * k1, u)
        k3 = f(t + 0.5 * h, y + 0.5 * h * k2, u)
        k4 = f(t + h, y + h * k3, u)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t = t + h
        if record is not None:
            record[i] = y
    return y


#: identifiers of the compiled right-hand sides known to :func:`rhs_by_kind`
RHS_PZT = 0
RHS_AXIS = 1


@nb.njit(cache=True, inline="always")
def rhs_by_kind(kind, t, y, u, p, dy):
    """Dispatch to a compiled rhs by identifier, in compiled code (numba cannot cache
    first-class functions).

    A new compiled world adds its rhs here and in :data:`_ENTRIES` under a new identifier.
    """
    if kind == RHS_PZT:
        pzt_rhs(t, y, u, p, dy)
    elif kind == RHS_AXIS:
        axis_rhs(t, y, u, p, dy)
    else:
        raise ValueError("unknown compiled rhs")


#: each identifier's compiled rhs, for calls from Python (:func:`compiled_rhs`)
_ENTRIES = {RHS_PZT: pzt_rhs, RHS_AXIS: axis_rhs}


def compiled_rhs(kind: int, t: float, y: FloatArray, u: FloatArray, p: FloatArray,
                 dy: FloatArray) -> None:
    """:func:`rhs_by_kind` called from Python (a world's ``derivative``: the linearization and
    the integration-step check before a run): the rhs of that identifier alone is compiled (or
    loaded). The jitted dispatcher, called from Python, compiled every rhs it knows: the PZT's
    first run compiled the Axis1D's rhs too (about 1 s of its cold start)."""
    fn = _ENTRIES.get(int(kind))
    if fn is None:
        raise ValueError("unknown compiled rhs")
    fn(t, y, u, p, dy)


@nb.njit(cache=True, inline="always")
def _pzt_rk4_steps(y, t, u, h, n, p, record, row0, do_record):
    """The RK4 steps of :func:`rk4_steps` for the PZT, its state held in scalars: the same
    operations in the same order as the array loop (so the same numbers, bit for bit), but
    without the stores and reloads of the stage arrays (which the compiler must keep: it cannot
    prove that ``y``, the stages and ``p`` do not overlap), and with ``p`` read once."""
    x0 = y[0]
    x1 = y[1]
    x2 = y[2]
    x3 = y[3]
    hh = 0.5 * h
    h6 = h / 6.0
    for i in range(n):
        a0, a1, a2, a3 = pzt_derivative(t, x0, x1, x2, x3, u, p)
        b0, b1, b2, b3 = pzt_derivative(t + 0.5 * h, x0 + hh * a0, x1 + hh * a1, x2 + hh * a2,
                                        x3 + hh * a3, u, p)
        c0, c1, c2, c3 = pzt_derivative(t + 0.5 * h, x0 + hh * b0, x1 + hh * b1, x2 + hh * b2,
                                        x3 + hh * b3, u, p)
        d0, d1, d2, d3 = pzt_derivative(t + h, x0 + h * c0, x1 + h * c1, x2 + h * c2,
                                        x3 + h * c3, u, p)
        x0 = x0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        x1 = x1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        x2 = x2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        x3 = x3 + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        t = t + h
        if do_record:
            record[row0 + i, 0] = x0
            record[row0 + i, 1] = x1
            record[row0 + i, 2] = x2
            record[row0 + i, 3] = x3
    y[0] = x0
    y[1] = x1
    y[2] = x2
    y[3] = x3


@nb.njit(cache=True, inline="always")
def rk4_steps(kind, y, t, u, h, n, p, work, record, row0, do_record):
    """n RK4 steps of the rhs ``kind`` in place on ``y``; ``work`` is (5, size) scratch;
    with ``do_record`` the state after step i goes to ``record[row0 + i]``. The PZT's steps
    are inlined here; every other rhs is one call to :func:`_rk4_generic` (not inlined: the
    loop that runs the PZT does not compile the generic branch into itself)."""
    if kind == RHS_PZT:
        _pzt_rk4_steps(y, t, u[0], h, n, p, record, row0, do_record)
        return
    _rk4_generic(kind, y, t, u, h, n, p, work, record, row0, do_record)


@nb.njit(cache=True)
def _rk4_generic(kind, y, t, u, h, n, p, work, record, row0, do_record):
    """:func:`rk4_steps` for any rhs of :func:`rhs_by_kind` (the same arithmetic)."""
    m = y.size
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    for i in range(n):
        rhs_by_kind(kind, t, y, u, p, k1)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k1[j]
        rhs_by_kind(kind, t + 0.5 * h, tmp, u, p, k2)
        for j in range(m):
            tmp[j] = y[j] + 0.5 * h * k2[j]
        rhs_by_kind(kind, t + 0.5 * h, tmp, u, p, k3)
        for j in range(m):
            tmp[j] = y[j] + h * k3[j]
        rhs_by_kind(kind, t + h, tmp, u, p, k4)
        for j in range(m):
            y[j] = y[j] + (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        t = t + h
        if do_record:
            for j in range(m):
                record[row0 + i, j] = y[j]


@nb.njit(cache=True)
def rk4_compiled(kind, y, t, u, h, n, p, record, do_record):
    """Compiled twin of :func:`rk4_reference` for the rhs with identifier ``kind``."""
    y = y.copy()
    work = np.empty((5, y.size))
    rk4_steps(kind, y, t, u, h, n, p, work, record, np.int64(0), do_record)
    return y
