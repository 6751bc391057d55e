"""Compiled kernels of the Panda worlds' closed loop (:mod:`.multibody`).

What :class:`~slidingmodes.sim.multibody_world.MultibodyWorld` does per right-hand side after
Pinocchio's ``computeAllTerms`` (called by the driver on the loop's own Data at the stage point):
the contact frame's (and the push frame's) placement and LOCAL_WORLD_ALIGNED Jacobian (the
engine's frame block, :func:`.constrained_kernels.frames`' call, reading the Data in place), the
table's unilateral spring-damper with its tangential damping (``table_force``), the push
(``Push.value``), tau = u + J_c^T F_c + J_p^T F_push - friction v, q'' = M^-1 (tau - nle) (M
from Pinocchio's upper triangle by :func:`.linalg.cholesky`, read at its address) and the RK4
stage bookkeeping (:func:`.constrained_kernels.rk4_stage`, the five-bar integrator's). Around it
the sampled-data loop of ``sim/simulate.py``: the sensors (the 1-DOF loop's
:func:`~.loop_kernels.sensor_value` and :func:`~.loop_kernels.read_sensors` on every scalar
component of the vector signals), the controller's measurement, the step kernel called by
address (:func:`.memory.call_step`), its outcome (fault hold, rank report stop) and the records.

Flat arrays (few arguments per call: numba's dispatch costs per argument):

* ``pi`` (int64, ``P_*``): nv, the addresses of the Data's M and nle, the frame block's
  address, flags (table, push, same frame), the frame rows, the RK4 stage counter;
* ``ws`` (float64): the five-bar integrator's layout (:func:`.constrained_kernels.ws_offsets`:
  y, the stage point yt, k_1..k_4, q''), then :func:`offsets`: scalars (``W_*``), the table's
  normal and point, the push force, friction, the held command, M, its factor, scratch and the
  interaction's outputs (F_e, p_ee, F_push, the generalized force J^T F).
"""

from __future__ import annotations

import math

from numba import njit

from .constrained_kernels import frame_out, rk4_stage, ws_offsets
from .jit_options import CALLEE
from .layout import (
    FAULT_COMMAND,
    FAULT_MEASUREMENT,
    H_CH_FAULT,
    H_F_CH,
    H_F_U_PREV,
    H_NCH,
    LOOP_DONE,
    LOOP_FAULT_AT_FIRST_STEP,
    LOOP_STOPPED,
    OK,
    S_CODE,
    S_FAULT1_T,
    S_FAULT2_T,
    S_HAS_LAST,
    S_STOP_K,
)
from .linalg import cholesky, cholesky_solve
from .loop_kernels import read_sensors, sensor_value
from .memory import F1, F2, I1, I2, call_part, call_step, peek

#: the argument types of this module's kernels called from Python, as
#: :class:`~.multibody.CompiledMultibodyLoop` passes them (all arrays new, C-contiguous): what
#: the first run's helper compiles (:mod:`.precompile`)
SIGNATURES: dict[str, tuple[str, ...]] = {
    "signals": ("float64", "boolean", I1, F1, I1, F1, F1),
    "stage": (I1, F1, I1, F1),
    "free_stage": (I1, F1),
    "sample": ("int64", "float64", "boolean", "boolean", I1, F1, I1, F1, F1, I1, F2, F2, F1, I1,
               F2, I1, I2, F1, I1, F1, F1, F1),
    "control": ("int64", "float64", "int64", "int64", I1, F1, F1, F1, F1, F1, F1, F1, "int64",
                F1, I1, F1, I1, F1, F1, F1, F2, F2, F2, F2),
}

#: ``pi`` slots
P_NV = 0
P_ADDR_M = 1
P_ADDR_NLE = 2
P_FADDR = 3  # the frame block's address
P_TABLE = 4  # 1: the world has a table
P_PUSH = 5  # 1: the world has a push
P_ROW_C = 6  # frame row of the contact frame
P_ROW_P = 7  # frame row of the push frame
P_SAME = 8  # 1: the push acts on the contact frame
P_STAGE = 9  # the next evaluation's RK4 stage (0..3)
P_ADDR_DDQ = 10  # the Data's ddq (Pinocchio's aba)
P_SIZE = 11
#: scalar slots of ``ws`` (after the five-bar layout)
W_T = 0  # start time of the current RK4 step
W_H = 1  # integration step
W_PUSH_START = 2
W_PUSH_DURATION = 3
W_PUSH_SINE = 4  # 1: half-sine profile, 0: constant
W_K = 5  # table stiffness
W_D = 6  # table damping
W_CT = 7  # tangential damping
W_SIZE = 8
#: the signal vector's slots after q (nv), v (nv): F_e (3), p_ee (3), F_n, F_push (3)
SIG_FE = 0
SIG_P = 3
SIG_FN = 6
SIG_FP = 7
SIG_SIZE = 10


@njit(cache=True, error_model="numpy", **CALLEE)
def offsets(nv):  # pragma: no cover - compiled
    """Offsets in ``ws``: (scalars, normal, point, push force, friction, command, M, factor L,
    rhs b, solution x, F_e, p_ee, F_push, J^T F, size); the generalized force of the free
    evaluation, u - friction v at yt (``aba``'s argument), follows at ``size``."""
    o_s = ws_offsets(nv)[7]
    o_n = o_s + W_SIZE
    o_c = o_n + 3
    o_pf = o_c + 3
    o_fr = o_pf + 3
    o_u = o_fr + nv
    o_m = o_u + nv
    o_l = o_m + nv * nv
    o_b = o_l + nv * nv
    o_x = o_b + nv
    o_fe = o_x + nv
    o_p = o_fe + 3
    o_fp = o_p + 3
    o_tx = o_fp + 3
    return o_s, o_n, o_c, o_pf, o_fr, o_u, o_m, o_l, o_b, o_x, o_fe, o_p, o_fp, o_tx, o_tx + nv


@njit(cache=True, error_model="numpy", **CALLEE)
def free_tau(pi, ws):  # pragma: no cover - compiled
    """u - friction v at yt into the free evaluation's tau (the world's ``aba`` argument
    without an interaction, element by element as there)."""
    nv = pi[P_NV]
    o = offsets(nv)
    o_fr, o_u, o_t = o[4], o[5], o[14]
    o_v = 3 * nv
    for i in range(nv):
        ws[o_t + i] = ws[o_u + i] - ws[o_fr + i] * ws[o_v + i]


@njit(cache=True, error_model="numpy", **CALLEE)
def _advance(s, t0, h, pi, ws):  # pragma: no cover - compiled
    """The RK4 stage bookkeeping after q'' at yt (``rk4_stage``) and the stage counter."""
    nv = pi[P_NV]
    rk4_stage(s, h, ws, nv)
    if s == 3:
        ws[offsets(nv)[0] + W_T] = t0 + h
        pi[P_STAGE] = 0
    else:
        pi[P_STAGE] = s + 1
    free_tau(pi, ws)


@njit(cache=True, error_model="numpy")
def free_stage(pi, ws):  # pragma: no cover - compiled
    """One evaluation without an interaction (no table, no push then): the q'' Pinocchio's
    ``aba(q, v, u - friction v)`` just wrote at yt (the world's own call, so the same numbers),
    then the RK4 stage as :func:`stage`. Returns True when q'' is finite."""
    nv = pi[P_NV]
    o_s = offsets(nv)[0]
    o_qdd = ws_offsets(nv)[3]
    a = pi[P_ADDR_DDQ]
    ok = True
    for i in range(nv):
        x = peek(a, i)
        ws[o_qdd + i] = x
        if not math.isfinite(x):
            ok = False
    _advance(pi[P_STAGE], ws[o_s + W_T], ws[o_s + W_H], pi, ws)
    return ok


@njit(cache=True, error_model="numpy", **CALLEE)
def _frames(iwf, fwf, pi, ws):  # pragma: no cover - compiled
    """The frame block on the Data ``computeAllTerms`` just filled at yt."""
    nv = pi[P_NV]
    o = 2 * nv
    call_part(pi[P_FADDR], iwf, fwf, ws[o:o + nv], ws[o + nv:o + 2 * nv],
              ws[o + nv:o + 2 * nv], 0.0, nv, nv, nv, nv)


@njit(cache=True, error_model="numpy", inline="always")
def _row_dot(a, o, x, ox, n):  # pragma: no cover - compiled
    """sum_i a[o + i] x[ox + i] over n terms, in order (a Jacobian row times v)."""
    s = 0.0
    for i in range(n):
        s += a[o + i] * x[ox + i]
    return s


@njit(cache=True, error_model="numpy", **CALLEE)
def interaction(t, iwf, fwf, pi, ws):  # pragma: no cover - compiled
    """``MultibodyWorld._interaction`` at (t, yt): F_e, p_ee, F_push and tau_ext = J_c^T F_c +
    J_p^T F_push into ``ws`` (the frames are computed here, at yt)."""
    nv = pi[P_NV]
    o_s, o_n, o_c, o_pf, _, _, _, _, _, _, o_fe, o_p, o_fp, o_tx, _ = offsets(nv)
    o_v = 3 * nv  # yt's velocity
    _frames(iwf, fwf, pi, ws)
    oc = frame_out(iwf, pi[P_ROW_C])
    jc = oc + 12
    for r in range(3):
        ws[o_p + r] = fwf[oc + r]
    pd0 = _row_dot(fwf, jc, ws, o_v, nv)  # the contact point's velocity J_c v
    pd1 = _row_dot(fwf, jc + nv, ws, o_v, nv)
    pd2 = _row_dot(fwf, jc + 2 * nv, ws, o_v, nv)
    for i in range(nv):
        ws[o_tx + i] = 0.0
    f0 = f1 = f2 = 0.0  # the contact force F_c
    if pi[P_TABLE] != 0:  # table_force
        n0, n1, n2 = ws[o_n], ws[o_n + 1], ws[o_n + 2]
        delta = -(n0 * (ws[o_p] - ws[o_c]) + n1 * (ws[o_p + 1] - ws[o_c + 1])
                  + n2 * (ws[o_p + 2] - ws[o_c + 2]))
        if delta > 0.0:
            vn = n0 * pd0 + n1 * pd1 + n2 * pd2
            fn = ws[o_s + W_K] * delta - ws[o_s + W_D] * vn
            if fn > 0.0:
                ct = ws[o_s + W_CT]
                f0, f1, f2 = fn * n0, fn * n1, fn * n2
                if ct > 0.0:
                    f0 -= ct * (pd0 - vn * n0)
                    f1 -= ct * (pd1 - vn * n1)
                    f2 -= ct * (pd2 - vn * n2)
    any_c = f0 != 0.0 or f1 != 0.0 or f2 != 0.0
    ws[o_fe] = -f0 if any_c else 0.0
    ws[o_fe + 1] = -f1 if any_c else 0.0
    ws[o_fe + 2] = -f2 if any_c else 0.0
    for r in range(3):
        ws[o_fp + r] = 0.0
    if any_c:
        for i in range(nv):
            ws[o_tx + i] = (fwf[jc + i] * f0 + fwf[jc + nv + i] * f1
                            + fwf[jc + 2 * nv + i] * f2)
    if pi[P_PUSH] != 0:  # Push.value
        s = (t - ws[o_s + W_PUSH_START]) / ws[o_s + W_PUSH_DURATION]
        if s >= 0.0 and s < 1.0:
            scale = math.sin(math.pi * s) if ws[o_s + W_PUSH_SINE] != 0.0 else 1.0
            for r in range(3):
                ws[o_fp + r] = scale * ws[o_pf + r]
            if ws[o_fp] != 0.0 or ws[o_fp + 1] != 0.0 or ws[o_fp + 2] != 0.0:
                jp = jc if pi[P_SAME] != 0 else frame_out(iwf, pi[P_ROW_P]) + 12
                for i in range(nv):
                    ws[o_tx + i] = ws[o_tx + i] + (fwf[jp + i] * ws[o_fp]
                                                   + fwf[jp + nv + i] * ws[o_fp + 1]
                                                   + fwf[jp + 2 * nv + i] * ws[o_fp + 2])


@njit(cache=True, error_model="numpy")
def stage(iwf, fwf, pi, ws):  # pragma: no cover - compiled
    """One evaluation of ``MultibodyWorld.derivative`` at yt (Pinocchio's Data there) and its
    RK4 stage (``pi[P_STAGE]``, advanced; ``ws[W_T]`` advanced by h after the fourth). A state
    where M is not positive definite gives q'' = NaN, which the loop carries on with, as the
    Python world's ``aba`` would. Returns True when q'' is finite."""
    nv = pi[P_NV]
    o_s, _, _, _, o_fr, o_u, o_m, o_l, o_b, o_x, _, _, _, o_tx, _ = offsets(nv)
    o_qdd = ws_offsets(nv)[3]
    s = pi[P_STAGE]
    t0 = ws[o_s + W_T]
    h = ws[o_s + W_H]
    t = t0 if s == 0 else (t0 + 0.5 * h if s < 3 else t0 + h)
    ps = ws[o_s + W_PUSH_START]
    inter = pi[P_TABLE] != 0 or (pi[P_PUSH] != 0 and ps <= t
                                 and t < ps + ws[o_s + W_PUSH_DURATION])
    if inter:
        interaction(t, iwf, fwf, pi, ws)
    am = pi[P_ADDR_M]
    an = pi[P_ADDR_NLE]
    for i in range(nv * nv):  # column-major upper triangle read row-major: the lower one
        ws[o_m + i] = peek(am, i)
    o_v = 3 * nv
    for i in range(nv):
        tau = ws[o_u + i] + ws[o_tx + i] if inter else ws[o_u + i]
        ws[o_b + i] = (tau - ws[o_fr + i] * ws[o_v + i]) - peek(an, i)
    ok = cholesky(ws, o_m, nv, 0.0, o_l)
    if ok:
        cholesky_solve(ws, o_l, nv, o_b, o_x)
    for i in range(nv):
        x = ws[o_x + i] if ok else math.nan
        ws[o_qdd + i] = x
        if not math.isfinite(x):
            ok = False
    _advance(s, t0, h, pi, ws)
    return ok


@njit(cache=True, error_model="numpy")
def signals(t, kin, iwf, fwf, pi, ws, sv):  # pragma: no cover - compiled
    """``MultibodyWorld.sample`` at (t, yt) into the signal vector ``sv`` (q, v, then
    :data:`SIG_FE` ...); ``kin``: the interaction too (the Data is at yt)."""
    nv = pi[P_NV]
    _, o_n, _, _, _, _, _, _, _, _, o_fe, o_p, o_fp, _, _ = offsets(nv)
    o_yt = 2 * nv
    for i in range(2 * nv):
        sv[i] = ws[o_yt + i]
    if not kin:
        return
    interaction(t, iwf, fwf, pi, ws)
    b = 2 * nv
    for r in range(3):
        sv[b + SIG_FE + r] = ws[o_fe + r]
        sv[b + SIG_P + r] = ws[o_p + r]
        sv[b + SIG_FP + r] = ws[o_fp + r]
    fn = 0.0
    if pi[P_TABLE] != 0:
        fn = -(ws[o_n] * ws[o_fe] + ws[o_n + 1] * ws[o_fe + 1] + ws[o_n + 2] * ws[o_fe + 2])
    sv[b + SIG_FN] = fn


@njit(cache=True, error_model="numpy")
def sample(j, t, kin, last, iwf, fwf, pi, ws, sv, ci, sens_par, faults, noise, noise_off, ss,
           src, due, meas, sel, q, v, F):  # pragma: no cover - compiled
    """The sensors due at tick ``j`` (row of ``due``; j < 0: all, the t = 0 sample) read the
    world at (t, yt); with ``last`` the measurement is read (SensorBank.read) and the
    controller's q, v, F taken from it (``sel``: their components in ``meas``, -1 ends F).
    Returns OK, or FAULT_MEASUREMENT when a measured component is not finite (the reference
    step's test: nothing of it is used then)."""
    signals(t, kin, iwf, fwf, pi, ws, sv)
    m = src.size
    for c in range(m):
        if j < 0 or due[j, c] != 0:
            sensor_value(c, t, sv[src[c]], ci, sens_par, faults, noise, noise_off, ss)
    if not last:
        return OK
    read_sensors(ci, sens_par, ss, meas)
    code = OK
    for c in range(m):
        if not math.isfinite(meas[c]):
            code = FAULT_MEASUREMENT
    nv = q.size
    for i in range(nv):
        q[i] = meas[sel[i]]
        v[i] = meas[sel[nv + i]]
    for i in range(F.size):
        if sel[2 * nv + i] >= 0:
            F[i] = meas[sel[2 * nv + i]]
    return code


@njit(cache=True, error_model="numpy")
def control(k, t, code, resume, iwc, fwc, st, row, last_row, q, v, F, step, meas, iwf, fwf,
            pi, ws, sv, T, Y, S, C, MEAS):  # pragma: no cover - compiled
    """Control step k at t: the step kernel at address ``step`` (unless the measurement
    faulted, ``code``, or Python handled its rank report, ``resume``), its outcome (the
    channels, or the last ones held with ``fault`` set: SlidingModeController._fault), the
    records of the instant (the world's signals at (t, y) into ``S[k]``: the loop's Data is
    at y) and the command held over the period (the committed one, or the held one after a
    fault). Returns LOOP_DONE, LOOP_STOPPED (Python handles S_CODE) or
    LOOP_FAULT_AT_FIRST_STEP."""
    if resume != 0:
        code = OK
    elif code == OK:
        code = call_step(step, t, q, v, F, iwc, fwc)
    nch = iwc[H_NCH]
    if code == OK:
        ch = iwc[H_F_CH]
        for c in range(nch):
            row[c] = fwc[ch + c]
            last_row[c] = row[c]
        st[S_HAS_LAST] = 1.0
    elif code == FAULT_MEASUREMENT or code == FAULT_COMMAND:
        slot = S_FAULT1_T if code == FAULT_MEASUREMENT else S_FAULT2_T
        if math.isnan(st[slot]):
            st[slot] = t
        for c in range(nch):
            row[c] = last_row[c]
        row[iwc[H_CH_FAULT]] = float(code)
    else:
        st[S_STOP_K] = k
        st[S_CODE] = code
        return LOOP_STOPPED
    if st[S_HAS_LAST] == 0:
        return LOOP_FAULT_AT_FIRST_STEP
    for c in range(nch):
        C[k, c] = row[c]
    for c in range(meas.size):
        MEAS[k, c] = meas[c]
    nv = pi[P_NV]
    for i in range(2 * nv):
        Y[k, i] = ws[i]
    T[k] = t
    # kin = True as a run-time bool (k >= 0 always): a literal True would compile signals a
    # second time, for Literal[bool](True), beside the bool the Python calls and sample use
    signals(t, k >= 0, iwf, fwf, pi, ws, sv)
    for i in range(SIG_SIZE):
        S[k, i] = sv[2 * nv + i]
    o_s, _, _, _, _, o_u, _, _, _, _, _, _, _, _, _ = offsets(nv)
    u0 = iwc[H_F_U_PREV]
    for i in range(nv):
        ws[o_u + i] = fwc[u0 + i]
    ws[o_s + W_T] = t
    pi[P_STAGE] = 0
    free_tau(pi, ws)
    return LOOP_DONE
