"""Encoders of the controller class: a plain :class:`SlidingModeController` has no limit block;
a :class:`~slidingmodes.control.limited.LimitedController` writes its limits (one limit row each:
task row, kind, sign, bound, G, D, activation, hysteresis, reach, priority, inset, channel
slots, mode), its torque and rate limits, the reference's tolerances and a virtual level table
(the limit levels, then every level) that the kernel (:mod:`.limited`) solves the hierarchy on.

Channel slots follow ``LimitedController._solve_step``'s insertion order: per limit
``gap_<name>``, ``active_<name>``; then ``n_limits_active``, ``rank_loss_limits``,
``n_torque_bound`` and ``limit_loss_<level>`` -- before the levels' ``rank_loss_<level>``.
"""

from __future__ import annotations

import math
from typing import Any

from ..control import limited as lim_ref
from ..control.controller import SlidingModeController
from ..control.limited import LimitedController
from ..manifolds.limits import DistanceLimit, PlaneLimit, UnilateralLimit
from . import layout as K
from . import limited as lim_kernel
from .limited import float_count
from .registry import CONTROLLERS, TASKS, Encoding

#: the limit classes the kernel evaluates (exact types)
LIMIT_TYPES = (UnilateralLimit, PlaneLimit, DistanceLimit)


@CONTROLLERS.encodes(SlidingModeController)
def _plain(controller: SlidingModeController, enc: Encoding, level_rows: list[list[int]]) -> int:
    enc.i[K.H_LIMITS] = 0
    return 1


def _limited_check(ctl: LimitedController, path: str, controller: Any) -> str | None:
    if ctl.priority != "strict":
        return (f"limits with priority '{ctl.priority}' (the weighted comparison runs in the "
                "reference step)")
    for i, lim in enumerate(ctl.limits):
        if type(lim) not in LIMIT_TYPES:
            return f"limits[{i}]: limit {type(lim).__name__}"
        why = TASKS.reason(lim.task, f"limits[{i}].task", controller)
        if why:
            return why
    return None


@CONTROLLERS.encodes(LimitedController, check=_limited_check)
def _limited(ctl: LimitedController, enc: Encoding, level_rows: list[list[int]]) -> int:
    """The limit block (module docstring); returns the limit level's largest dim."""
    nv = enc.nv
    n = len(ctl.limits)
    blk = enc.ints([0] * K.LM_W)
    rows: list[list[int]] = []
    for lim in ctl.limits:
        row = [0] * K.LR_W
        row[K.LR_TASK] = enc.task(lim.task)
        row[K.LR_KIND] = 0 if lim.kind == "position" else 1
        row[K.LR_F] = enc.floats([lim.sign, lim.bound, lim.G, lim.D, lim.activation, lim.delta,
                                  0.0, 0.0, 0.0, 0.0, lim.reach, float(lim.priority),
                                  lim.inset])
        # slots 10, 11, 12: limited.REACH, limited.PRIORITY, limited.INSET
        row[K.LR_CH_GAP] = enc.slot(f"gap_{lim.name}")
        row[K.LR_CH_ACT] = enc.slot(f"active_{lim.name}")
        rows.append(row)
    b = enc.i
    b[blk + K.LM_N] = n
    b[blk + K.LM_O_ROWS] = enc.table(rows)
    b[blk + K.LM_CH_NACT] = enc.slot("n_limits_active")
    b[blk + K.LM_CH_RANK] = enc.slot("rank_loss_limits")
    b[blk + K.LM_CH_NBOUND] = enc.slot("n_torque_bound")
    b[blk + K.LM_CH_LOSS] = enc.slots([f"limit_loss_{lv.name}" for lv in ctl.levels])
    of = enc.zeros(float_count(n, nv))
    b[blk + K.LM_F] = of
    b[blk + K.LM_F_TL] = -1 if ctl.torque_limit is None else enc.floats(ctl.torque_limit)
    b[blk + K.LM_RATE] = enc.floats([math.inf if ctl.rate_limit is None else ctl.rate_limit])
    b[blk + K.LM_BOX_TOL] = enc.floats([lim_ref.BOX_TOL])
    b[blk + K.LM_RATE_TOL] = enc.floats([lim_ref.RATE_TOL])
    b[blk + K.LM_REDUCED_TOL] = enc.floats([lim_ref.REDUCED_RANK_TOL])
    b[blk + K.LM_I_ACT] = enc.ints([0] * max(n, 1))
    b[blk + K.LM_I_WAS] = enc.ints([0] * max(n, 1))
    b[blk + K.LM_I_FIX] = enc.ints([0] * nv)
    b[blk + K.LM_I_FREE] = enc.ints([0] * nv)
    # the virtual levels: the limit levels (one per priority group, pointed at the gathered
    # active rows each step by limited._gather), then every level
    gJ = of + 2 * n * nv + 8 * n  # limited._offsets
    sources = [(0, gJ, gJ + n * nv, gJ + 2 * n * nv)] * lim_kernel.NG + [
        (lr[K.LV_DIM], lr[K.LV_F_J], lr[K.LV_F_JP], lr[K.LV_F_D]) for lr in level_rows]
    vrows: list[list[int]] = []
    srows: list[list[int]] = []
    for r, (k, oJ, oJP, oT) in enumerate(sources):
        kk = n if r < lim_kernel.NG else k
        vrow = [0] * K.LV_W
        vrow[K.LV_DIM] = k
        vrow[K.LV_F_ASTORE] = enc.zeros(kk * kk + 1)
        vrow[K.LV_F_RATIO] = enc.zeros(1)
        vrows.append(vrow)
        srow = [0] * K.VS_W
        srow[K.VS_J], srow[K.VS_JP], srow[K.VS_T] = oJ, oJP, oT
        srow[K.VS_TINC] = enc.zeros(max(kk, 1))
        srow[K.VS_RJ] = enc.zeros(max(kk * nv, 1))
        srow[K.VS_RJP] = enc.zeros(max(kk * nv, 1))
        srow[K.VS_RT] = enc.zeros(max(kk, 1))
        srows.append(srow)
    b[blk + K.LM_O_VLEV] = enc.table(vrows)
    b[blk + K.LM_O_VSRC] = enc.table(srows)
    enc.i[K.H_LIMITS] = blk
    return max(n, 1)

