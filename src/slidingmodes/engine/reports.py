"""What the compiled loops report through Python, with the reference controller's texts: rank-loss
warnings, fault warnings and the ModelErrors of a task map (shared by :mod:`.step` and
:mod:`.loop`; the kernels return codes, these turn them into the reference's messages)."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError, RankLossWarning
from . import layout as K

if TYPE_CHECKING:
    from ..control.controller import SlidingModeController


def fault_message(kind: int, t: float) -> str:
    """The reference's FaultWarning text of a fault of ``kind`` (1 or 2) at ``t`` [s]."""
    if kind == 1:
        return f"non-finite measurement at t = {t:.6g} s: holding the last valid command"
    return (f"non-finite command at t = {t:.6g} s (singular model?): "
            "holding the last valid command")


class Reports:
    """The reports of one encoded controller (level names and rows, task names)."""

    def __init__(self, controller: SlidingModeController, iw: NDArray[np.int64],
                 task_names: list[tuple[str, ...]]) -> None:
        self.level_names = [lv.name for lv in controller.levels]
        self.level_dims = list(controller.level_dims)
        self.level_rows = [int(iw[K.H_O_LEVELS]) + li * K.LV_W
                           for li in range(len(self.level_dims))]
        self.task_names = task_names

    def rank(self, iw: NDArray[np.int64], fw: NDArray[np.float64], stacklevel: int) -> None:
        """The reference's ``_report_rank`` for the levels whose rank loss changed (a
        RankLossWarning for a new loss), and the committed loss updated."""
        for li, off in enumerate(self.level_rows):
            lost = int(iw[off + K.LV_LOST])
            if lost == int(iw[off + K.LV_RANK]):
                continue
            if lost > 0:
                k = self.level_dims[li]
                if k == 1:
                    ratio = float(fw[int(iw[off + K.LV_F_RATIO])])
                else:
                    o = int(iw[off + K.LV_F_ASTORE])
                    A = fw[o:o + k * k].reshape(k, k)
                    ratio = float(np.linalg.eigvalsh(A)[0] / fw[o + k * k])
                warnings.warn(
                    f"level '{self.level_names[li]}' lost {lost} of {k} directions "
                    f"(eigenvalue ratio {ratio:.2e}); solved with a damped inverse, "
                    "higher levels unaffected",
                    RankLossWarning,
                    stacklevel=stacklevel + 1,
                )
            iw[off + K.LV_RANK] = lost

    def raise_task_error(self, code: int, iw: NDArray[np.int64],
                         fw: NDArray[np.float64]) -> None:
        """Raise the reference's ModelError for a kernel code TASK_ERROR + status."""
        status = code - K.TASK_ERROR
        names = self.task_names[int(iw[K.H_ERR_TASK])]
        if status == K.TASK_NEAR_PI:
            theta = float(fw[K.F_ERR_VALUE])
            raise ModelError(
                f"frame '{names[0]}' is {theta:.4f} rad from the orientation chart origin "
                "base_rotation; the SO(3) log chart is singular at pi rad: choose a base_rotation "
                "close to the orientations the task visits"
            )
        if status == K.TASK_COINCIDE:
            raise ModelError(
                f"frames '{names[0]}' and '{names[1]}' coincide: the distance "
                "constraint has no gradient there"
            )
        raise ModelError(f"compiled controller step failed with code {code}")
