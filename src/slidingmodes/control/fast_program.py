"""Encoding a controller for the compiled step: the integer program and the float workspace.

:func:`encode` walks the controller's levels, manifolds, task maps, references, reaching laws,
estimator and actuation (all of types :func:`~.fast_support.unsupported_reason` accepts) and
writes each one's parameters into the tables of :mod:`.fast_layout`: a task map becomes a task
row (its kind, frame rows and parameters), a reference a list of terms, a manifold a manifold row
with its gains, its per-run state and the slots of its channels. Channel slots follow the
reference's insertion order into the channel dict (a key written twice keeps its first place and
its last value), so the compiled step returns the same keys in the same order. Nothing here is
compiled; the program is built once per run (``reset``), in about a millisecond.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import fast_layout as K
from .fast_support import reference_terms

if TYPE_CHECKING:
    from .controller import SlidingModeController


class _Buffers:
    """The int and float lists under construction; each ``add`` returns the offset."""

    def __init__(self) -> None:
        self.i: list[int] = [0] * K.H_SIZE_ALL
        self.f: list[float] = [0.0] * K.F_SIZE

    def floats(self, values: Any) -> int:
        off = len(self.f)
        self.f.extend(float(x) for x in np.asarray(values, dtype=float).ravel())
        return off

    def zeros(self, n: int) -> int:
        off = len(self.f)
        self.f.extend([0.0] * int(n))
        return off

    def ints(self, values: Sequence[int] | NDArray[Any]) -> int:
        off = len(self.i)
        self.i.extend(int(x) for x in values)
        return off

    def table(self, rows: list[list[int]]) -> int:
        return self.ints([x for r in rows for x in r]) if rows else len(self.i)


@dataclass
class Program:
    """An encoded controller.

    Attributes:
        iw: the integer program and int state (int64), ``fw``: the float workspace (float64).
        keys: channel names in the order of the reference's channel dict.
        frames: Pinocchio frame ids of the frame rows; ``joints``: their parent joints (the
            rows of the address table). ``task_names``: per task row, the frame names for
            error messages. ``force_signal``: the interaction force signal read, or None.
    """

    iw: NDArray[np.int64]
    fw: NDArray[np.float64]
    keys: list[str]
    frames: list[int]
    joints: list[int]
    task_names: list[tuple[str, ...]]
    force_signal: str | None


def _term(b: _Buffers, term: Any) -> list[int]:
    row = [0] * K.RT_W
    row[K.RT_DIM] = term.dim
    name = type(term).__name__
    if name == "Constant":
        row[K.RT_TYPE] = K.R_CONSTANT
        row[K.RT_PF] = b.floats(term.value)
    elif name == "Sinusoid":
        row[K.RT_TYPE] = K.R_SINUSOID
        row[K.RT_PF] = b.floats(np.concatenate(
            [term.offset, term.amplitude, term.omega, term.phase]))
    elif name == "Circle":
        row[K.RT_TYPE] = K.R_CIRCLE
        row[K.RT_PF] = b.floats(np.concatenate(
            [term.center, [term.radius, term.omega, term.phase], term.u, term.w]))
    elif name == "Ramp":
        row[K.RT_TYPE] = K.R_RAMP
        row[K.RT_PF] = b.floats(np.concatenate([term.start, term.end, [term.t0, term.duration]]))
    else:  # Waypoints: the cubic spline's breakpoints and coefficients (4, m - 1, dim)
        row[K.RT_TYPE] = K.R_SPLINE
        row[K.RT_N] = term.times.size
        row[K.RT_PF] = b.floats(np.concatenate(
            [term.times, term.points[0], term.points[-1], np.asarray(term._spline.c).ravel()]))
    return row


def _task(b: _Buffers, task: Any, frame_row: Callable[[int], int]) -> tuple[list[int], tuple]:
    row = [0] * K.TK_W
    row[K.TK_DIM] = task.dim
    row[K.TK_FA] = -1
    row[K.TK_FB] = -1
    name = type(task).__name__
    if name == "JointTask":
        row[K.TK_TYPE] = K.T_JOINT
        row[K.TK_PI] = b.ints(task.indices)
        return row, ()
    if name == "FramePosition":
        row[K.TK_TYPE] = K.T_POSITION
        row[K.TK_FA] = frame_row(task.fid)
        row[K.TK_PF] = b.floats(np.eye(3) if task.directions is None else task.directions)
    elif name == "FrameOrientation":
        row[K.TK_TYPE] = K.T_ORIENTATION
        row[K.TK_FA] = frame_row(task.fid)
        row[K.TK_PF] = b.floats(task.base_rotation)
    elif name == "FramePose":
        row[K.TK_TYPE] = K.T_POSE
        row[K.TK_FA] = frame_row(task.position.fid)
        row[K.TK_PF] = b.floats(task.orientation.base_rotation)
    elif name == "PointOnPlane":
        row[K.TK_TYPE] = K.T_PLANE
        row[K.TK_FA] = frame_row(task.fid)
        row[K.TK_PF] = b.floats(np.concatenate([task.normal, task.point]))
    elif name == "FrameDistance":
        row[K.TK_TYPE] = K.T_DISTANCE
        row[K.TK_FA] = frame_row(task.fids[0])
        row[K.TK_FB] = frame_row(task.fids[1])
        row[K.TK_PF] = b.floats([task.distance])
        return row, tuple(task.frames)
    else:  # AxisAlignment
        row[K.TK_TYPE] = K.T_AXIS
        row[K.TK_FA] = frame_row(task.fid)
        row[K.TK_PF] = b.floats(np.concatenate([task.axis, task.B.ravel()]))
    return row, (task.frame,)


def _law(b: _Buffers, law: Any, k: int) -> tuple[int, int]:
    name = type(law).__name__
    if name == "Linear":
        return K.LAW_LINEAR, b.floats(np.broadcast_to(law.D, (k,)))
    if name == "Relay":
        return K.LAW_RELAY, b.floats(np.broadcast_to(law.K, (k,)))
    if name == "BoundaryLayerRelay":
        return K.LAW_BOUNDARY, b.floats(np.concatenate(
            [np.broadcast_to(law.K, (k,)), np.broadcast_to(law.phi, (k,))]))
    return K.LAW_FINITE, b.floats([law.rho, law.delta])


def encode(controller: SlidingModeController) -> Program:
    """The program of a supported controller (module docstring); run state zeroed."""
    model: Any = controller.model  # a RigidBodyModel (checked by unsupported_reason)
    nv, nq = model.nv, model.nq
    n_u = nv
    b = _Buffers()
    hi = b.i
    keys: dict[str, int] = {}

    def slot(key: str) -> int:
        if key not in keys:
            keys[key] = len(keys)
        return keys[key]

    frames: dict[int, int] = {}

    def frame_row(fid: int) -> int:
        return frames.setdefault(fid, len(frames))

    task_rows: list[list[int]] = []
    task_names: list[tuple[str, ...]] = []
    term_rows: list[list[int]] = []

    def reference(ref: Any) -> tuple[int, int]:
        terms = reference_terms(ref, "reference")
        if isinstance(terms, str):  # pragma: no cover - refused by unsupported_reason
            raise TypeError(terms)
        start = len(term_rows)
        term_rows.extend(_term(b, term) for term in terms)
        return start, len(terms)

    def manifold(m: Any, row0: int) -> list[int]:
        k = m.dim
        row = [0] * K.MN_W
        row[K.MN_DIM] = k
        row[K.MN_ROW] = row0
        trow, tnames = _task(b, m.task, frame_row)
        task_rows.append(trow)
        task_names.append(tnames)
        row[K.MN_TASK] = len(task_rows) - 1
        row[K.MN_REF0], row[K.MN_NREF] = reference(m.reference)
        row[K.MN_F_G] = b.floats(m.G)
        row[K.MN_RATE] = K.RATE_DIFFERENCE if m.error_rate == "difference" else K.RATE_VELOCITY
        tracking = type(m).__name__ == "TrackingManifold"
        nf = 0 if tracking else int(m.force_axes.size)
        row[K.MN_F_S] = b.zeros(K.manifold_scratch_size(k, nf))
        row[K.MN_CH_E] = b.ints([slot(f"e_{m.name}_{i}") for i in range(k)])
        row[K.MN_CH_REF] = b.ints([slot(f"ref_{m.name}_{i}") for i in range(k)])
        if tracking:
            row[K.MN_KIND] = K.MK_TRACKING
            return row
        row[K.MN_KIND] = K.MK_INTERACTION
        row[K.MN_CH_G] = b.ints([slot(f"g_{m.name}_{i}") for i in range(k)])
        row[K.MN_F_FMAP] = b.floats(m.force_map)
        row[K.MN_F_COMPL] = b.floats(m.compliance)
        row[K.MN_HAS_KS] = int(m.contact_stiffness is not None)
        row[K.MN_F_KS] = b.floats(np.zeros(k) if m.contact_stiffness is None
                                  else m.contact_stiffness)
        sw = m.switch
        row[K.MN_F_SW] = b.floats([sw.f_on, sw.f_off, sw.lost_time])
        if nf and m.force_reference is not None:
            row[K.MN_NF] = nf
            row[K.MN_I_FAXES] = b.ints(m.force_axes)
            row[K.MN_FREF0], row[K.MN_NFREF] = reference(m.force_reference)
            row[K.MN_F_ADM] = b.floats(m.admittance)
            row[K.MN_CH_FREF] = b.ints([slot(f"f_ref_{m.name}_{j}") for j in range(nf)])
            row[K.MN_CH_CONTACT] = slot(f"contact_{m.name}")
        return row

    # ---- levels, in the reference's channel order --------------------------------------------
    level_rows: list[list[int]] = []
    man_rows: list[list[int]] = []
    kmax = 1
    force_signal = None
    for lv, law, sig_names in zip(controller.levels, controller.laws, controller._sigma_names):
        k = lv.dim
        kmax = max(kmax, k)
        lrow = [0] * K.LV_W
        lrow[K.LV_DIM] = k
        lrow[K.LV_MAN0] = len(man_rows)
        lrow[K.LV_NMAN] = len(lv.manifolds)
        row0 = 0
        manifolds: list[Any] = list(lv.manifolds)
        for m in manifolds:
            man_rows.append(manifold(m, row0))
            if type(m).__name__ != "TrackingManifold":
                force_signal = m.force_signal
            row0 += m.dim
        if all(type(m.task).__name__ == "JointTask" for m in manifolds):
            lrow[K.LV_SEL] = 1  # J selects joints: J P and P N^T J^T without products
            lrow[K.LV_I_SEL] = b.ints(np.concatenate([m.task.indices for m in manifolds]))
        lrow[K.LV_CH_SIGMA] = b.ints([slot(nm) for nm in sig_names])
        lrow[K.LV_LAW], lrow[K.LV_F_LAW] = _law(b, law, k)
        for col, size in ((K.LV_F_SIGMA, k), (K.LV_F_J, k * nv), (K.LV_F_DRIFT, k),
                          (K.LV_F_JP, k * nv), (K.LV_F_D, k), (K.LV_F_SPREV, k),
                          (K.LV_F_OVR, k), (K.LV_F_EST, 5 * k), (K.LV_F_RATIO, 1),
                          (K.LV_F_ASTORE, k * k + 1)):
            lrow[col] = b.zeros(size)
        level_rows.append(lrow)
    for lrow, lv in zip(level_rows, controller.levels):
        lrow[K.LV_CH_RANK] = slot(f"rank_loss_{lv.name}")
    cmd: list[int] = []
    for nm, _ in zip(controller.command_names(n_u), range(n_u)):
        cmd += [slot(nm), slot(f"{nm}_req")]
    hi[K.H_CH_CMD] = b.ints([len(cmd) // 2, *cmd])
    taus = [slot(nm) for nm, _ in zip(controller.torque_names, range(nv))]
    hi[K.H_CH_TAU] = b.ints([len(taus), *taus])
    hi[K.H_CH_SAT] = slot("saturated")
    hi[K.H_CH_FAULT] = slot("fault")
    # ---- frames (placement in the parent joint, support columns) and joints -----------------
    pm = model.pin_model
    joints: dict[int, int] = {}
    frame_rows = []
    for fid in frames:
        fr = pm.frames[fid]
        jid = int(fr.parentJoint)
        joints.setdefault(jid, len(joints))
        cols = np.zeros(nv, dtype=int)
        for j in pm.supports[jid]:
            if int(j) > 0:
                a = int(pm.idx_vs[int(j)])
                cols[a:a + int(pm.nvs[int(j)])] = 1
        row = [0] * K.FR_W
        row[K.FR_JOINT] = joints[jid]
        row[K.FR_COLS] = b.ints(cols)
        row[K.FR_PLACE] = b.floats(np.concatenate([np.asarray(fr.placement.rotation).ravel(),
                                                   np.asarray(fr.placement.translation)]))
        row[K.FR_OUT] = b.zeros(18 + 6 * nv)  # p, R, J6, a6
        frame_rows.append(row)
    hi[K.H_NFRAMES] = len(frame_rows)
    hi[K.H_O_FRAMES] = b.table(frame_rows)
    hi[K.H_O_JOINTS] = b.table([[0] * K.JA_W for _ in joints])
    hi[K.H_O_TASKS] = b.table(task_rows)
    hi[K.H_O_TERMS] = b.table(term_rows)
    hi[K.H_O_LEVELS] = b.table(level_rows)
    hi[K.H_O_MANS] = b.table(man_rows)
    # ---- header ------------------------------------------------------------------------------
    hi[K.H_NV] = nv
    hi[K.H_NQ] = nq
    hi[K.H_NLEV] = len(level_rows)
    hi[K.H_KMAX] = kmax
    hi[K.H_NCH] = len(keys)
    hi[K.H_FF] = {"full": K.FF_FULL, "gravity": K.FF_GRAVITY, "none": K.FF_NONE}[
        model.feedforward]
    hi[K.H_VEL_MEASURED] = int(controller.velocity_signal is not None)
    est = controller.estimator
    hi[K.H_EST] = {"ExactModel": K.EST_EXACT, "NoEstimate": K.EST_NONE,
                   "EquivalentControlEstimate": K.EST_EQUIVALENT,
                   "DisturbanceObserver": K.EST_DOB}[type(est).__name__]
    hi[K.H_EST_FF] = int(bool(getattr(est, "feedforward", False)))
    hi[K.H_EST_DRIFT] = int(bool(getattr(est, "include_drift", False)))
    b.f[K.F_EST_G] = float(getattr(est, "g", math.inf))
    act: Any = controller.actuation
    hi[K.H_ACT] = K.ACT_GAIN if type(act).__name__ == "GainActuation" else K.ACT_DIRECT
    hi[K.H_F_GAIN] = b.floats(np.broadcast_to(getattr(act, "gain", np.ones(1)), (nv,)))
    sat: Any = act.saturation
    sname = type(sat).__name__
    hi[K.H_SAT] = {"NoSaturation": K.SAT_NONE, "NormSaturation": K.SAT_NORM,
                   "ClipSaturation": K.SAT_CLIP}[sname]
    if sname == "NormSaturation":
        b.f[K.F_NORM_BOUND] = float(sat.bound)
    if sname == "ClipSaturation":
        hi[K.H_F_CLIP] = b.floats(np.concatenate([np.broadcast_to(sat.lower, (n_u,)),
                                                  np.broadcast_to(sat.upper, (n_u,))]))
    else:
        hi[K.H_F_CLIP] = b.zeros(2 * n_u)
    hi[K.H_NU] = n_u
    hi[K.H_FORCE_USED] = int(force_signal is not None)
    b.f[K.F_T] = float(controller.period)  # type: ignore[arg-type]
    b.f[K.F_RANK_TOL] = float(controller.rank_tol)
    b.f[K.F_DAMPING] = float(controller.damping)
    for slot_col, size in ((K.H_F_M, nv * nv), (K.H_F_P, nv * nv), (K.H_F_N, nv),
                           (K.H_F_L, nv * nv), (K.H_F_W, nv * nv), (K.H_F_V, nv),
                           (K.H_F_TAU_PREV, nv), (K.H_F_U_PREV, n_u), (K.H_F_TAU, nv),
                           (K.H_F_NT, nv * nv), (K.H_F_C, kmax * nv), (K.H_F_X, nv),
                           (K.H_F_Y, kmax * nv), (K.H_F_A, 4 * kmax * kmax),
                           (K.H_F_VK, 12 * kmax), (K.H_F_U, n_u), (K.H_F_UREQ, n_u),
                           (K.H_F_TAU_APP, nv), (K.H_F_CH, len(keys)), (K.H_F_SC, 64),
                           (K.H_F_DOB, 6 * nv), (K.H_F_AINV, kmax * kmax)):
        hi[slot_col] = b.zeros(size)
    return Program(
        np.asarray(b.i, dtype=np.int64), np.asarray(b.f, dtype=np.float64), list(keys),
        list(frames), list(joints), task_names, force_signal,
    )
