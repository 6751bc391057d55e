"""Encoders of the bilateral coupling manifolds (the kernel is :mod:`.couplings`).

:class:`~slidingmodes.manifolds.bilateral.PositionCoupling` and
:class:`~slidingmodes.manifolds.bilateral.ForceCoupling` whose coordinates are rows over q (the
compound plants of axes: bilateral-1dof, multilateral); a coordinate with a task term (the
five-bar handle of bilateral-xy) runs on the reference. The couplings read scalar signals
(forces, their running integrals), which only the compiled world loop (:mod:`.world_loop`)
passes, so they compile on a compound constant-inertia model (nv >= 2) only: the rigid-body step
and the 1-DOF loop never see them.
"""

from __future__ import annotations

from typing import Any

from ..manifolds.bilateral import INTEGRAL_SUFFIX, Coordinate, ForceCoupling, PositionCoupling
from . import layout as K
from .registry import MANIFOLDS, Encoding


def _rows(m: Any) -> list[Coordinate]:
    if type(m) is PositionCoupling:
        return [m.coord]
    return [m.velocity, m.damped]


def _check(m: Any, path: str, controller: Any) -> str | None:
    from ..plants.models import ConstantInertiaModel

    for c in _rows(m):
        if c.task is not None:
            return f"{path}: a {type(m).__name__} with a task-map coordinate (the x-y handle)"
        if c.row.size != controller.nv:
            return f"{path}: a coordinate row of {c.row.size} entries (nv = {controller.nv})"
    if type(controller.model) is not ConstantInertiaModel or controller.nv < 2:
        return (f"{path}: {type(m).__name__} on a {type(controller.model).__name__} with nv = "
                f"{controller.nv} (compiled in the world loop, on a compound ConstantInertiaModel)")
    return None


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
    return row
