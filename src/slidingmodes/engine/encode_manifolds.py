"""Encoders of the manifolds: one manifold row each (its task row, reference terms, gains,
per-run state and channel slots; the kernels are in :mod:`.manifolds`).

Channel slots are taken in the order the Python class writes its channel dict, so the compiled
step returns the same keys in the same order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..manifolds.force_limit import ForceLimitedTracking
from ..manifolds.interaction import (
    CompliantForceTracking,
    CompliantMotion,
    ForceTracking,
    InteractionManifold,
)
from ..manifolds.tracking import TrackingManifold
from . import layout as K
from .registry import MANIFOLDS, REFERENCES, TASKS, Encoding

INTERACTION = (InteractionManifold, CompliantMotion, ForceTracking, CompliantForceTracking)


def _check(m: Any, path: str, controller: Any) -> str | None:
    """The task map and every reference of the manifold."""
    why = TASKS.reason(m.task, f"{path}.task", controller)
    if why:
        return why
    refs = [(m.reference, f"{path}.reference")]
    if type(m) is ForceLimitedTracking:
        refs.append((m.F_r, f"{path}.F_r"))
    elif getattr(m, "force_reference", None) is not None:
        refs.append((m.force_reference, f"{path}.force_reference"))
    for ref, rpath in refs:
        why = REFERENCES.reason(ref, rpath, controller)
        if why:
            return why
    return None


def _common(m: Any, enc: Encoding, row0: int, kind: int, nf: int) -> list[int]:
    """The row's task, reference, slope G, scratch and e channels (all manifolds)."""
    k = m.dim
    row = [0] * K.MN_W
    row[K.MN_KIND] = kind
    row[K.MN_DIM] = k
    row[K.MN_ROW] = row0
    row[K.MN_TASK] = enc.task(m.task)
    row[K.MN_REF0], row[K.MN_NREF] = enc.reference(m.reference)
    row[K.MN_F_G] = enc.floats(m.G)
    row[K.MN_RATE] = K.RATE_DIFFERENCE if m.error_rate == "difference" else K.RATE_VELOCITY
    row[K.MN_F_S] = enc.zeros(K.manifold_scratch_size(k, nf))
    return row


@MANIFOLDS.encodes(TrackingManifold, check=_check)
def _tracking(m: TrackingManifold, enc: Encoding, row0: int) -> list[int]:
    row = _common(m, enc, row0, K.MK_TRACKING, 0)
    row[K.MN_CH_E] = enc.slots([f"e_{m.name}_{i}" for i in range(m.dim)])
    row[K.MN_CH_REF] = enc.slots([f"ref_{m.name}_{i}" for i in range(m.dim)])
    return row


@MANIFOLDS.encodes(*INTERACTION, check=_check)
def _interaction(m: InteractionManifold, enc: Encoding, row0: int) -> list[int]:
    k = m.dim
    nf = int(m.force_axes.size)
    row = _common(m, enc, row0, K.MK_INTERACTION, nf)
    row[K.MN_CH_E] = enc.slots([f"e_{m.name}_{i}" for i in range(k)])
    row[K.MN_CH_REF] = enc.slots([f"ref_{m.name}_{i}" for i in range(k)])
    enc.reads_force(m.force_signal, 3)
    row[K.MN_CH_G] = enc.slots([f"g_{m.name}_{i}" for i in range(k)])
    row[K.MN_F_FMAP] = enc.floats(m.force_map)
    row[K.MN_F_COMPL] = enc.floats(m.compliance)
    row[K.MN_HAS_KS] = int(m.contact_stiffness is not None)
    row[K.MN_F_KS] = enc.floats(np.zeros(k) if m.contact_stiffness is None
                                else m.contact_stiffness)
    sw = m.switch
    row[K.MN_F_SW] = enc.floats([sw.f_on, sw.f_off, sw.lost_time])
    if nf and m.force_reference is not None:
        row[K.MN_NF] = nf
        row[K.MN_I_FAXES] = enc.ints(m.force_axes)
        row[K.MN_FREF0], row[K.MN_NFREF] = enc.reference(m.force_reference)
        row[K.MN_F_ADM] = enc.floats(m.admittance)
        row[K.MN_CH_FREF] = enc.slots([f"f_ref_{m.name}_{j}" for j in range(nf)])
        row[K.MN_CH_CONTACT] = enc.slot(f"contact_{m.name}")
    return row


@MANIFOLDS.encodes(ForceLimitedTracking, check=_check)
def _force_limit(m: ForceLimitedTracking, enc: Encoding, row0: int) -> list[int]:
    row = _common(m, enc, row0, K.MK_FORCE_LIMIT, 1)
    enc.reads_force(m.force_signal, 1)
    row[K.MN_FREF0], row[K.MN_NFREF] = enc.reference(m.F_r)
    row[K.MN_F_SW] = enc.floats([m.eta_F * m.D_F, m.delta_x, m.delta_F])  # as evaluate forms
    row[K.MN_CH_CONTACT] = enc.slot("force_mode")
    row[K.MN_CH_E] = enc.slots([f"e_{m.name}_0"])
    row[K.MN_CH_G] = enc.slots(["sigma_F"])
    row[K.MN_CH_FREF] = enc.slots(["F_r"])
    return row
