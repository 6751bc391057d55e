"""The step kernel's large blocks, each compiled on its own as a C function on first use.

numba links the whole code of a callee into its caller's library and compiles it again, so a
kernel that calls every block compiles every block, used or not. The blocks below are called by
address instead (:func:`~.memory.call_part`; the addresses live in the program's header slots
``H_ADDR_*``), and :func:`bind_parts` compiles (or loads from numba's cache) only those a
program uses: a 1-DOF controller on a joint (``pzt-force-limit``) never compiles the frame
kinematics, the Cartesian task maps, the interaction manifolds or the n x n hierarchy.

| block | body | used when |
|---|---|---|
| ``frames`` | :func:`~.kinematics.eval_frames` | the program has frames |
| ``task`` | :func:`~.kinematics.task_c` | a task map other than ``JointTask`` (of a manifold or a limit) |
| ``interaction`` | :func:`~.manifolds.eval_interaction` | an ``InteractionManifold`` |
| ``hierarchy`` | :func:`~.hierarchy.hierarchy_c` | anything but one scalar joint level, or limits |
| ``model`` | :func:`~.kernels.model_terms` | a ``RigidBodyModel`` (Pinocchio's M, nle, g) |
| ``terms`` | :func:`~.kinematics._other_term` | a ``Circle``, ``Ramp`` or ``Waypoints`` reference |
| ``limited`` | :func:`~.limited.limited_c` | a ``LimitedController`` (limits, torque box) |
| ``limited_box`` | :func:`~.limited_box.box_c` | with ``limited`` (its bounded solve, at ``LM_ADDR_BOX``) |
| ``constrained_*`` | :mod:`.constrained_model` | a ``ConstrainedRigidBodyModel`` (and its actuation) |
| ``compound_frames`` | :func:`~.constrained_model.frames_c` | a ``TeleoperatorModel`` (around ``frames``) |
| ``dob`` | :func:`~.estimators.dob_c` | a ``DisturbanceObserver`` (at ``H_ADDR_EST``) |
| ``equivalent`` | :func:`~.estimators.equivalent_c` | an ``EquivalentControlEstimate`` (``H_ADDR_EST``) |

Each block keeps its body in its module, and the body *is* the C function (``_other_term`` is
inlined into its wrapper ``terms_c``): it reads its arrays from (pointer, size) pairs itself, so
its code goes through LLVM once (a jitted body under a C wrapper is compiled as its own library
and then again, linked, in the wrapper's, and in every other caller that links it). The jitted
``kinematics.eval_task`` and ``hierarchy.hierarchy`` that :mod:`.limited` calls are calls of
the ``task`` and ``hierarchy`` blocks by address, so a program with limits binds them too.
Every manifold is evaluated by one more C function, :func:`~.manifolds.eval_manifold` (``ALWAYS``:
bound for every program, called by address from the step kernel's ``_levels``), so that its code
is not linked into ``_levels`` and again into the step kernel's C function.
The addresses are those of this process: :func:`bind_parts` writes
them into a program before each run (the rigid-body step's binding, the 1-DOF loop's run).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import cfunc

from . import layout as K
from .constrained_model import frames_c, manifold_c, model_c
from .estimators import dob_c, equivalent_c
from .hierarchy import hierarchy_c
from .kernels import model_terms
from .kinematics import eval_frames, task_c, terms_c
from .limited import limited_c
from .limited_box import box_c
from .manifolds import eval_interaction, eval_manifold

#: the C signature of every block: (iw*, niw, fw*, nfw, q*, v*, F*, nF, t, a, b, c, d) -> int64
PART_C_SIGNATURE = ("int64(CPointer(int64), int64, CPointer(float64), int64, CPointer(float64),"
                    " CPointer(float64), CPointer(float64), int64, float64, int64, int64, int64,"
                    " int64)")
#: block name -> (its C wrapper, the header slot of its address)
PARTS: dict[str, tuple[Callable[..., Any], int]] = {
    "frames": (eval_frames, K.H_ADDR_FRAMES),
    "task": (task_c, K.H_ADDR_TASK),
    "interaction": (eval_interaction, K.H_ADDR_INTER),
    "hierarchy": (hierarchy_c, K.H_ADDR_HIER),
    "model": (model_terms, K.H_ADDR_MODEL),
    "terms": (terms_c, K.H_ADDR_TERMS),
    "limited": (limited_c, K.H_ADDR_LIMITS),
}
#: the ``limited`` block's bounded solve (:func:`~.limited_box.in_box` calls it by address): a
#: block of its own so that the two compile side by side (panda-limits' one ``limited`` kernel was
#: the longest compile of any built-in); its slot is in the limit block (``iw[H_LIMITS] + slot``)
LIMITED: dict[str, tuple[Callable[..., Any], int]] = {
    "limited_box": (box_c, K.LM_ADDR_BOX),
}
#: compiled like the blocks but bound for every program (:func:`bind_parts`)
ALWAYS: dict[str, tuple[Callable[..., Any], int]] = {
    "manifold": (eval_manifold, K.H_ADDR_MANIFOLD),
}
#: a constrained model's blocks (:mod:`.constrained_model`): its model block takes the header's
#: ``H_ADDR_MODEL`` and calls the rigid-body ``model`` block by address (``CB_ADDR_RIGID``), its
#: manifold block ``H_ADDR_MANIFOLD`` around the manifolds' (``CB_ADDR_MANIFOLD``)
CONSTRAINED: dict[str, tuple[Callable[..., Any], int]] = {
    "constrained_model": (model_c, K.H_ADDR_MODEL),
    "constrained_manifold": (manifold_c, K.H_ADDR_MANIFOLD),
}
#: a compound constrained model's frame block (TeleoperatorModel): at ``H_ADDR_FRAMES`` around the
#: frames block (``CB_ADDR_FRAMES``); its couplings' task terms call the ``task`` block
COMPOUND: dict[str, tuple[Callable[..., Any], int]] = {
    "compound_frames": (frames_c, K.H_ADDR_FRAMES),
}
#: the estimators with a state (:mod:`.estimators`), by the program's ``H_EST``: its block at
#: ``H_ADDR_EST`` (the exact model and no estimate have none: 0)
ESTIMATES: dict[int, tuple[str, Callable[..., Any]]] = {
    K.EST_DOB: ("dob", dob_c),
    K.EST_EQUIVALENT: ("equivalent", equivalent_c),
}
_compiled: dict[str, Any] = {}


def part_address(name: str) -> int:
    """The address of block ``name`` (:data:`PARTS`), compiled on the first call of this process
    (or loaded from numba's cache)."""
    if name not in _compiled:
        _compiled[name] = cfunc(PART_C_SIGNATURE, cache=True, error_model="numpy")(body(name))
    return int(_compiled[name].address)


def body(name: str) -> Callable[..., Any]:
    """The Python function block ``name`` compiles (its numba cache holds the block)."""
    estimates = {n: (fn, K.H_ADDR_EST) for n, fn in ESTIMATES.values()}
    return (PARTS | LIMITED | ALWAYS | CONSTRAINED | COMPOUND | estimates)[name][0]


def estimate_block(iw: np.ndarray) -> list[str]:
    """The estimator's block of the program ``iw`` (:data:`ESTIMATES`), or none."""
    est = ESTIMATES.get(int(iw[K.H_EST]))
    return [est[0]] if est else []


def blocks_bound(iw: np.ndarray) -> list[str]:
    """Every block :func:`bind_parts` binds for the program ``iw``: :func:`parts_used`, the
    always-bound ones, the estimator's (:func:`estimate_block`) and a constrained model's (a
    compound one's frames and task blocks too); what a run's precompile helper can compile
    ahead."""
    names = [*parts_used(iw), *ALWAYS, *estimate_block(iw)]
    if int(iw[K.H_LIMITS]) != 0:
        names += list(LIMITED)
    if int(iw[K.H_MODEL]) == K.MODEL_CONSTRAINED:
        names += list(CONSTRAINED)
        if int(iw[int(iw[K.H_CONSTRAINED]) + K.CB_NM]) < int(iw[K.H_NV]):
            names += [*COMPOUND, "task"]
    return list(dict.fromkeys(names))


def parts_used(iw: np.ndarray) -> list[str]:
    """The blocks the program ``iw`` calls (:data:`PARTS`), read from its tables."""
    used = []
    if int(iw[K.H_NFRAMES]) > 0:
        used.append("frames")
    kinds, tasks, terms = set(), set(), set()
    o_lv, o_mn, o_tk = int(iw[K.H_O_LEVELS]), int(iw[K.H_O_MANS]), int(iw[K.H_O_TASKS])
    nlev = int(iw[K.H_NLEV])
    for li in range(nlev):
        lrow = o_lv + li * K.LV_W
        m0 = int(iw[lrow + K.LV_MAN0])
        for mi in range(m0, m0 + int(iw[lrow + K.LV_NMAN])):
            mrow = o_mn + mi * K.MN_W
            kind = int(iw[mrow + K.MN_KIND])
            kinds.add(kind)
            if kind >= K.MK_POSITION_COUPLING:  # the bilateral couplings: no task map, no reference
                continue
            terms |= _term_kinds(iw, mrow)
            tasks.add(int(iw[o_tk + int(iw[mrow + K.MN_TASK]) * K.TK_W + K.TK_TYPE]))
    limited = int(iw[K.H_LIMITS]) != 0
    if limited:  # engine.limited calls eval_task on its limits' tasks (by address)
        blk = int(iw[K.H_LIMITS])
        o_rows = int(iw[blk + K.LM_O_ROWS])
        for i in range(int(iw[blk + K.LM_N])):
            trow = o_tk + int(iw[o_rows + i * K.LR_W + K.LR_TASK]) * K.TK_W
            tasks.add(int(iw[trow + K.TK_TYPE]))
    if tasks - {K.T_JOINT}:
        used.append("task")
    if K.MK_INTERACTION in kinds:
        used.append("interaction")
    scalar = (nlev == 1 and int(iw[o_lv + K.LV_DIM]) == 1 and int(iw[o_lv + K.LV_SEL]) == 1)
    if not scalar or limited:  # engine.limited calls the hierarchy (by address)
        used.append("hierarchy")
    if int(iw[K.H_MODEL]) != K.MODEL_CONSTANT:
        used.append("model")
    if terms - {K.R_CONSTANT, K.R_SINUSOID}:
        used.append("terms")
    if limited:
        used.append("limited")
    return used


def _term_kinds(iw: np.ndarray, mrow: int) -> set[int]:
    """The kinds of the reference terms (position and force references) of the manifold at
    ``mrow``."""
    o_rt = int(iw[K.H_O_TERMS])
    kinds = set()
    for first, count in ((K.MN_REF0, K.MN_NREF), (K.MN_FREF0, K.MN_NFREF)):
        start = int(iw[mrow + first])
        for term in range(start, start + int(iw[mrow + count])):
            kinds.add(int(iw[o_rt + term * K.RT_W + K.RT_TYPE]))
    return kinds


def bind_parts(iw: np.ndarray) -> None:
    """Write into ``iw`` the addresses of the blocks it uses (compiling them on first use) and
    0 for the others (never called), and the address of the manifolds' C function (every
    program's)."""
    used = parts_used(iw)
    for name, (_, slot) in PARTS.items():
        iw[slot] = part_address(name) if name in used else 0
    iw[K.H_ADDR_MANIFOLD] = part_address("manifold")
    if int(iw[K.H_LIMITS]) != 0:
        for name, (_, slot) in LIMITED.items():
            iw[int(iw[K.H_LIMITS]) + slot] = part_address(name)
    est = estimate_block(iw)  # the estimator's block, or 0 (none: the exact model, no estimate)
    iw[K.H_ADDR_EST] = part_address(est[0]) if est else 0
    if int(iw[K.H_MODEL]) == K.MODEL_CONSTRAINED:  # its blocks around the rigid-body ones
        cb = int(iw[K.H_CONSTRAINED])
        iw[cb + K.CB_ADDR_RIGID] = iw[K.H_ADDR_MODEL]
        iw[cb + K.CB_ADDR_MANIFOLD] = iw[K.H_ADDR_MANIFOLD]
        for name, (_, slot) in CONSTRAINED.items():
            iw[slot] = part_address(name)
        if int(iw[cb + K.CB_NM]) < int(iw[K.H_NV]):  # compound: the five-bar's first nm velocities
            iw[cb + K.CB_ADDR_FRAMES] = iw[K.H_ADDR_FRAMES]
            for name, (_, slot) in COMPOUND.items():
                iw[slot] = part_address(name)
            iw[K.H_ADDR_TASK] = part_address("task")


def run_part(name: str, iw: np.ndarray, fw: np.ndarray, q: np.ndarray, v: np.ndarray) -> int:
    """Block ``name`` called from Python (through ctypes) on the program ``iw``, workspace
    ``fw`` and the contiguous float64 ``q``, ``v``, with the arguments the step kernel gives it
    (for the blocks that read only the program: ``frames``, ``model``); returns its code."""
    part_address(name)
    fn = _compiled[name].ctypes
    i64p, f64p = ctypes.POINTER(ctypes.c_int64), ctypes.POINTER(ctypes.c_double)
    nv = int(iw[K.H_NV])
    return int(fn(iw.ctypes.data_as(i64p), iw.size, fw.ctypes.data_as(f64p), fw.size,
                  q.ctypes.data_as(f64p), v.ctypes.data_as(f64p), v.ctypes.data_as(f64p), v.size,
                  0.0, nv, nv, nv, nv))
