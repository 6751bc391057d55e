"""The program builder: a controller encoded into the integer program and the float workspace.

:func:`encode` walks the controller's model, levels, manifolds, reaching laws, estimator and
actuation and hands each part to the encoder its class registered (:mod:`.registry`; the
encoders are in the ``encode_*`` modules, one per family), which writes the part's parameters
into the tables of :mod:`.layout`. :func:`unsupported_reason` asks the same registries whether
every part is supported and names the first that is not. Channel slots follow the reference's
insertion order into the channel dict (a key written twice keeps its first place and its last
value), so the compiled step returns the same keys in the same order. Nothing here is compiled;
the program is built once per run, in about a millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import (
    encode_couplings,
    encode_laws,
    encode_limits,
    encode_manifolds,
    encode_parts,
    encode_references,
    encode_tasks,
)
from . import layout as K
from .registry import (
    ACTUATIONS,
    CONTROLLERS,
    ESTIMATORS,
    LAWS,
    MANIFOLDS,
    MODELS,
    SATURATIONS,
    Encoding,
)

if TYPE_CHECKING:
    from ..control.controller import SlidingModeController

#: the encoder modules (importing them registers their classes)
ENCODERS = (encode_couplings, encode_laws, encode_limits, encode_manifolds, encode_parts,
            encode_references, encode_tasks)


@dataclass
class Program:
    """An encoded controller.

    Attributes:
        iw: the integer program and int state (int64), ``fw``: the float workspace (float64).
        keys: channel names in the order of the reference's channel dict.
        frames: Pinocchio frame ids of the frame rows; ``joints``: their parent joints (the
            rows of the address table, :mod:`.step` binds them). ``task_names``: per task
            row, the frame names for error messages. ``force_signal``: the force signal the
            manifolds read, or None; ``force_size``: its components (3 or 1). ``scalars``:
            the scalar signals the bilateral couplings read (value and presence of each in F,
            :mod:`.couplings`; only the world loop of :mod:`.world_loop` passes them).
    """

    iw: NDArray[np.int64]
    fw: NDArray[np.float64]
    keys: list[str]
    frames: list[int]
    joints: list[int]
    task_names: list[tuple[str, ...]]
    force_signal: str | None
    force_size: int
    scalars: tuple[str, ...] = ()

    def copy(self) -> Program:
        """The same program with its own run state (iw, fw copied)."""
        return Program(self.iw.copy(), self.fw.copy(), list(self.keys), list(self.frames),
                       list(self.joints), list(self.task_names), self.force_signal, self.force_size,
                       self.scalars)


def unsupported_reason(controller: SlidingModeController) -> str | None:
    """Why the engine cannot encode ``controller`` (None: it can); every loop adds its own
    conditions on the model and the world (:mod:`.step`, :mod:`.loop`)."""
    if controller.period is None:
        return "a continuous-time controller (the compiled step is eq. (8), discrete time)"
    why = (CONTROLLERS.reason(controller, "controller", controller)
           or MODELS.reason(controller.model, "model", controller)
           or ESTIMATORS.reason(controller.estimator, "estimator", controller)
           or ACTUATIONS.reason(controller.actuation, "actuation", controller)
           or SATURATIONS.reason(controller.actuation.saturation, "actuation.saturation",
                                 controller))
    if why:
        return why
    signals: set[tuple[str, int]] = set()
    for li, (lv, law) in enumerate(zip(controller.levels, controller.laws)):
        why = LAWS.reason(law, f"levels[{li}].law", controller, lv.dim)
        if why:
            return why
        for mi, m in enumerate(lv.manifolds):
            why = MANIFOLDS.reason(m, f"levels[{li}].manifolds[{mi}]", controller)
            if why:
                return why
            probe = Encoding(controller)  # which force signal the manifold's encoding reads
            MANIFOLDS.encode(m, probe, 0)
            if probe.force_signal is not None:
                signals.add((probe.force_signal, probe.force_size))
    if len(signals) > 1:
        return f"manifolds reading several force signals {sorted(signals)}"
    return None


def _levels(enc: Encoding, controller: SlidingModeController) -> tuple[list[list[int]], int]:
    """The level rows (manifold rows into ``man_rows``, laws, state) and the largest dim."""
    level_rows: list[list[int]] = []
    man_rows: list[list[int]] = []
    kmax = 1
    nv = enc.nv
    for lv, law, sig_names in zip(controller.levels, controller.laws, controller.sigma_names):
        k = lv.dim
        kmax = max(kmax, k)
        lrow = [0] * K.LV_W
        lrow[K.LV_DIM] = k
        lrow[K.LV_MAN0] = len(man_rows)
        lrow[K.LV_NMAN] = len(lv.manifolds)
        row0 = 0
        manifolds: list[Any] = list(lv.manifolds)
        for m in manifolds:
            man_rows.append(MANIFOLDS.encode(m, enc, row0))
            row0 += m.dim
        if all(type(getattr(m, "task", None)).__name__ == "JointTask" for m in manifolds):
            lrow[K.LV_SEL] = 1  # J selects joints: J P and P N^T J^T without products
            lrow[K.LV_I_SEL] = enc.ints(np.concatenate([m.task.indices for m in manifolds]))
        lrow[K.LV_CH_SIGMA] = enc.slots(sig_names)
        lrow[K.LV_LAW], lrow[K.LV_F_LAW] = LAWS.encode(law, enc, k)
        for col, size in ((K.LV_F_SIGMA, k), (K.LV_F_J, k * nv), (K.LV_F_DRIFT, k),
                          (K.LV_F_JP, k * nv), (K.LV_F_D, k), (K.LV_F_SPREV, k),
                          (K.LV_F_OVR, k), (K.LV_F_EST, 5 * k), (K.LV_F_RATIO, 1),
                          (K.LV_F_ASTORE, k * k + 1)):
            lrow[col] = enc.zeros(size)
        level_rows.append(lrow)
    # the controller's own part (a LimitedController's limits), slots before the rank losses
    kmax = max(kmax, CONTROLLERS.encode(controller, enc, level_rows))
    for lrow, lv in zip(level_rows, controller.levels):
        lrow[K.LV_CH_RANK] = enc.slot(f"rank_loss_{lv.name}")
    enc.i[K.H_O_LEVELS] = enc.table(level_rows)
    enc.i[K.H_O_MANS] = enc.table(man_rows)
    enc.i[K.H_NLEV] = len(level_rows)
    return level_rows, kmax


def frame_table(enc: Encoding, model: Any, a_gf: bool = False) -> list[int]:
    """Frame rows (placement in the parent joint, support columns) and the joint rows.
    ``a_gf``: the joints' JA_A will be bound to ``data.a_gf`` (the rigid-body step's rnea: the
    model's gravity is written with each placement, a = a_gf + R^T g); else to ``data.a``
    (after computeAllTerms: zeros, a + R^T 0 = a)."""
    frame_rows = []
    joints: dict[int, int] = {}
    if enc.frames:
        pm = model.pin_model
        for fid in enc.frames:
            fr = pm.frames[fid]
            jid = int(fr.parentJoint)
            joints.setdefault(jid, len(joints))
            cols = np.zeros(enc.nv, dtype=int)
            for j in pm.supports[jid]:
                if int(j) > 0:
                    a = int(pm.idx_vs[int(j)])
                    cols[a:a + int(pm.nvs[int(j)])] = 1
            row = [0] * K.FR_W
            row[K.FR_JOINT] = joints[jid]
            row[K.FR_COLS] = enc.ints(cols)
            row[K.FR_PLACE] = enc.floats(np.concatenate(
                [np.asarray(fr.placement.rotation).ravel(), np.asarray(fr.placement.translation),
                 np.asarray(pm.gravity.linear, dtype=float) if a_gf else np.zeros(3)]))
            row[K.FR_OUT] = enc.zeros(18 + 6 * enc.nv)  # p, R, J6, a6
            frame_rows.append(row)
    enc.i[K.H_NFRAMES] = len(frame_rows)
    enc.i[K.H_O_FRAMES] = enc.table(frame_rows)
    enc.i[K.H_O_JOINTS] = enc.table([[0] * K.JA_W for _ in joints])
    return list(joints)


def _commands(enc: Encoding, controller: SlidingModeController, n_u: int) -> None:
    """The command, torque, saturated and fault channel slots, in the reference's order."""
    cmd: list[int] = []
    for nm, _ in zip(controller.command_names(n_u), range(n_u)):
        cmd += [enc.slot(nm), enc.slot(f"{nm}_req")]
    enc.i[K.H_CH_CMD] = enc.ints([len(cmd) // 2, *cmd])
    taus = [enc.slot(nm) for nm, _ in zip(controller.torque_names, range(enc.nv))]
    enc.i[K.H_CH_TAU] = enc.ints([len(taus), *taus])
    enc.i[K.H_CH_SAT] = enc.slot("saturated")
    enc.i[K.H_CH_FAULT] = enc.slot("fault")


def encode(controller: SlidingModeController) -> Program:
    """The program of a supported controller (module docstring); run state zeroed."""
    nv = int(controller.nv)
    n_u = nv
    enc = Encoding(controller)
    hi = enc.i
    MODELS.encode(controller.model, enc)
    _, kmax = _levels(enc, controller)
    _commands(enc, controller, n_u)
    joints = frame_table(enc, controller.model, a_gf=True)  # bound by step.FastStep._bind
    hi[K.H_O_TASKS] = enc.table(enc.task_rows)
    hi[K.H_O_TERMS] = enc.table(enc.term_rows)
    hi[K.H_NV] = nv
    hi[K.H_KMAX] = kmax
    hi[K.H_NCH] = len(enc.keys)
    hi[K.H_NU] = n_u
    hi[K.H_VEL_MEASURED] = int(controller.velocity_signal is not None)
    hi[K.H_FORCE_USED] = int(enc.force_signal is not None)
    hi[K.H_NF_SIG] = enc.force_size
    ESTIMATORS.encode(controller.estimator, enc)
    ACTUATIONS.encode(controller.actuation, enc)
    SATURATIONS.encode(controller.actuation.saturation, enc, n_u)
    enc.f[K.F_T] = float(controller.period)  # type: ignore[arg-type]
    enc.f[K.F_RANK_TOL] = float(controller.rank_tol)
    enc.f[K.F_DAMPING] = float(controller.damping)
    for slot_col, size in ((K.H_F_M, nv * nv), (K.H_F_P, nv * nv), (K.H_F_N, nv),
                           (K.H_F_L, nv * nv), (K.H_F_W, nv * nv), (K.H_F_V, nv),
                           (K.H_F_TAU_PREV, nv), (K.H_F_U_PREV, n_u), (K.H_F_TAU, nv),
                           (K.H_F_NT, nv * nv), (K.H_F_C, kmax * nv), (K.H_F_X, nv),
                           (K.H_F_Y, kmax * nv), (K.H_F_A, 4 * kmax * kmax),
                           (K.H_F_VK, 12 * kmax), (K.H_F_U, n_u), (K.H_F_UREQ, n_u),
                           (K.H_F_TAU_APP, nv), (K.H_F_CH, len(enc.keys)), (K.H_F_SC, 64),
                           (K.H_F_DOB, 6 * nv), (K.H_F_AINV, kmax * kmax)):
        hi[slot_col] = enc.zeros(size)
    return Program(
        np.asarray(enc.i, dtype=np.int64), np.asarray(enc.f, dtype=np.float64), list(enc.keys),
        list(enc.frames), joints, enc.task_names, enc.force_signal, enc.force_size,
        tuple(enc.scalars),
    )
