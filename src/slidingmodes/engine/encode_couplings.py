"""Encoders of the bilateral coupling manifolds (the kernel is :mod:`.couplings`).

:class:`~slidingmodes.manifolds.bilateral.PositionCoupling` and
:class:`~slidingmodes.manifolds.bilateral.ForceCoupling` whose coordinates are rows over q (the
compound plants of axes: bilateral-1dof, multilateral), and on bilateral-xy's compound
``TeleoperatorModel`` also with a task term (the five-bar's handle point: the task's row and
w, x_0 in the manifold row, evaluated by :mod:`.constrained_model` after the rows). The couplings
read scalar signals (forces, their running integrals), which only the compiled world loop
(:mod:`.world_loop`) and the compound step (:mod:`.constrained_step`) pass, so they compile on a
compound constant-inertia model (nv >= 2) or a ``TeleoperatorModel`` only: the rigid-body step
and the 1-DOF loop never see them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..manifolds.bilateral import INTEGRAL_SUFFIX, Coordinate, ForceCoupling, PositionCoupling
from . import layout as K
from .registry import MANIFOLDS, Encoding


def _rows(m: Any) -> list[Coordinate]:
    if type(m) is PositionCoupling:
        return [m.coord]
    return [m.velocity, m.damped]


def _check(m: Any, path: str, controller: Any) -> str | None:
    from ..plants.compound import TeleoperatorModel
    from ..plants.models import ConstantInertiaModel
    from .registry import TASKS

    compound = type(controller.model) is TeleoperatorModel
    if len({c.task.dim for c in _rows(m) if c.task is not None}) > 1:
        return f"{path}: a {type(m).__name__} whose coordinates' task maps differ in dimension"
    for c in _rows(m):
        if c.task is not None:
            if not compound:
                return (f"{path}: a {type(m).__name__} with a task-map coordinate on a "
                        f"{type(controller.model).__name__} (compiled on a TeleoperatorModel)")
            why = TASKS.reason(c.task, f"{path}.task", controller)
            if why:
                return why
        if c.row.size != controller.nv:
            return f"{path}: a coordinate row of {c.row.size} entries (nv = {controller.nv})"
    if compound:
        return None
    if type(controller.model) is not ConstantInertiaModel or controller.nv < 2:
        return (f"{path}: {type(m).__name__} on a {type(controller.model).__name__} with nv = "
                f"{controller.nv} (compiled in the world loop, on a compound ConstantInertiaModel, "
                "or on a TeleoperatorModel)")
    return None


def _terms(m: Any, enc: Encoding, row: list[int]) -> None:
    """The coordinates' task terms w . (x(q) - x_0) (layout ``MN_I_TERMS``, ``MN_F_TERMS``;
    evaluated by :mod:`.constrained_model` after the rows over q), if any has one."""
    coords = _rows(m)
    if all(c.task is None for c in coords):
        return
    rows, floats = [], [0.0]  # m_t(q(0)) first
    shared: Any = next(x.task for x in coords if x.task is not None)
    for c in coords:
        if c.task is None:  # a zero term (w = 0 on the other coordinate's task)
            task, w, x0 = shared, np.zeros(shared.dim), np.zeros(shared.dim)
        else:
            task, w, x0 = c.task, c.task_row, c.offset
        k = task.dim
        rows.append(enc.task(task))
        floats += [*w, *x0, *np.zeros(k + k * enc.nv + k + enc.nv)]
    row[K.MN_I_TERMS] = enc.ints(rows)
    row[K.MN_F_TERMS] = enc.floats(floats)


def _row(m: Any, enc: Encoding, row0: int, kind: int) -> list[int]:
    row = [0] * K.MN_W
    row[K.MN_KIND] = kind
    row[K.MN_DIM] = 1
    row[K.MN_ROW] = row0
    row[K.MN_CH_E] = enc.slots([f"zeta_{m.name}"])
    return row


@MANIFOLDS.encodes(PositionCoupling, check=_check)
def _position(m: PositionCoupling, enc: Encoding, row0: int) -> list[int]:
    row = _row(m, enc, row0, K.MK_POSITION_COUPLING)
    row[K.MN_F_FMAP] = enc.floats(m.coord.row)
    row[K.MN_F_G] = enc.floats([m.C])
    _terms(m, enc, row)
    return row


@MANIFOLDS.encodes(ForceCoupling, check=_check)
def _force(m: ForceCoupling, enc: Encoding, row0: int) -> list[int]:
    row = _row(m, enc, row0, K.MK_FORCE_COUPLING)
    row[K.MN_F_FMAP] = enc.floats(m.velocity.row)
    row[K.MN_F_COMPL] = enc.floats(m.damped.row)
    row[K.MN_F_G] = enc.floats([m.K_F, m.B_v])
    row[K.MN_NF] = len(m.forces)
    row[K.MN_I_FAXES] = enc.ints([enc.scalar(s) for s, _ in m.forces]
                                 + [enc.scalar(s + INTEGRAL_SUFFIX) for s, _ in m.forces])
    row[K.MN_F_ADM] = enc.floats([c for _, c in m.forces])
    row[K.MN_F_S] = enc.zeros(2)  # the integral, m(q(0))
    _terms(m, enc, row)
    return row
