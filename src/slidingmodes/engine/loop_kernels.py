"""Compiled kernels of the 1-DOF closed loop: plant RK4 substeps, sensors, and the engine's one
controller step (:func:`~.kernels.step_body`, here on a ConstantInertiaModel's program).

Everything the Python reference loop of :func:`slidingmodes.sim.simulate.simulate` does per
control period -- the controller step on the measurement (fault handling, held command), RK4
substeps of the plant, sensor samples (noise, quantization, averaging, faults) -- runs here,
operation for operation in the reference's order, so that the compiled and the reference
trajectories agree to rounding (in practice bit for bit).

The loop's configuration is passed as flat arrays indexed by the ``CI_*``, ``CP_*``, ``S_*``,
``SP_*`` and ``SS_*`` constants of :mod:`.layout`; the controller is its program ``iw`` / ``fw``
(the same tables as the rigid-body step); the noise is pre-drawn from the same generators as
:class:`~slidingmodes.sim.sensors.SensorBank`.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from ..sim.integrators import rk4_steps
from .layout import (
    CI_CONTACT,
    CI_FINE,
    CI_FORCE,
    CI_NFAULT,
    CI_NSENS,
    CI_NSUB,
    CI_NTICKS,
    CI_POS,
    CI_RHS,
    CI_VEL,
    CP_CE,
    CP_H,
    CP_KE,
    CP_TC,
    CP_TON,
    CP_V0,
    CP_XE,
    F_T,
    F_T_PREV,
    FAULT_COMMAND,
    FAULT_MEASUREMENT,
    H_CH_FAULT,
    H_F_CH,
    H_F_U_PREV,
    H_HAS_TPREV,
    H_NCH,
    LOOP_DONE,
    LOOP_FAULT_AT_FIRST_STEP,
    LOOP_STOPPED,
    OK,
    S_CODE,
    S_FAULT1_T,
    S_FAULT2_T,
    S_HAS_LAST,
    S_HAS_Q_PREV,
    S_Q_PREV,
    S_STOP_K,
    SIG_FE,
    SIG_UP,
    SIG_V,
    SIG_X,
    SP_AVG,
    SP_NOISE,
    SP_QUANT,
    SS_COUNT,
    SS_LAST,
    SS_POS,
    SS_SUM,
)
from .memory import borrow, call_step, kept


@nb.njit(cache=True, inline="always")
def _true_signal(code, t, y, cp, has_contact):
    """The world's true scalar signal (OneDofWorld.sample)."""
    if code == SIG_X:
        return y[0]
    if code == SIG_V:
        return y[1]
    if code == SIG_FE:
        x = y[0]
        fe = 0.0
        if has_contact and t >= cp[CP_TON] and x > cp[CP_XE]:
            a = cp[CP_KE] * (x - cp[CP_XE]) + cp[CP_CE] * y[1]
            fe = 0.0 if 0.0 > a else a  # Python's max(a, 0.0)
        return fe
    if code == SIG_UP:
        return y[2]
    return y[3]


@nb.njit(cache=True, inline="always")
def sample_sensor(i, t, y, ci, cp, sens_sig, sens_par, faults, noise, noise_off, ss):
    """One sample of sensor i at time t (SensorBank.sample)."""
    val = _true_signal(sens_sig[i], t, y, cp, ci[CI_CONTACT] != 0)
    sensor_value(i, t, val, ci, sens_par, faults, noise, noise_off, ss)


@nb.njit(cache=True, inline="always")
def sensor_value(i, t, val, ci, sens_par, faults, noise, noise_off, ss):
    """Sensor i reads the true value ``val`` at time t: noise, quantization, faults, the
    averaging window (SensorBank.sample; the world loop of world_kernels calls it too)."""
    std = sens_par[i, SP_NOISE]
    if std > 0:
        pos = int(ss[i, SS_POS])
        val = val + std * noise[noise_off[i] + pos]
        ss[i, SS_POS] = pos + 1
    q = sens_par[i, SP_QUANT]
    if q > 0:
        # kept: the division stays inside the branch (if-converted, it was computed for every
        # sample and selected: its latency on the loop's chain even with q = 0; ~1 % of a step)
        val = np.rint(kept(val) / q) * q
    for f in range(ci[CI_NFAULT]):
        if int(faults[f, 0]) == i and faults[f, 1] <= t and t < faults[f, 2]:
            val = np.nan
    ss[i, SS_LAST] = val
    if sens_par[i, SP_AVG] != 0:
        if ss[i, SS_COUNT] == 0:
            ss[i, SS_SUM] = val
        else:
            ss[i, SS_SUM] = ss[i, SS_SUM] + val
        ss[i, SS_COUNT] += 1


@nb.njit(cache=True, inline="always")
def read_sensors(ci, sens_par, ss, meas):
    """The measurement for the controller; resets the averaging windows (SensorBank.read)."""
    for i in range(ci[CI_NSENS]):
        if sens_par[i, SP_AVG] != 0 and ss[i, SS_COUNT] > 0:
            meas[i] = ss[i, SS_SUM] / ss[i, SS_COUNT]
            ss[i, SS_SUM] = 0.0
            ss[i, SS_COUNT] = 0
        else:
            meas[i] = ss[i, SS_LAST]


@nb.njit(cache=True, inline="always")
def _control(t, meas, ci, cp, iw, fw, st, q, v, F, step):
    """The controller's measurement (all signals checked, the velocity measured or the backward
    difference of the position, as SlidingModeController.step forms it) and the step kernel.
    Returns the kernel's code (FAULT_MEASUREMENT for a non-finite signal)."""
    for i in range(ci[CI_NSENS]):
        if not math.isfinite(meas[i]):
            return FAULT_MEASUREMENT
    q[0] = meas[ci[CI_POS]]
    if ci[CI_VEL] >= 0:
        v[0] = meas[ci[CI_VEL]]
    elif st[S_HAS_Q_PREV] == 0:
        v[0] = cp[CP_V0]
    else:
        T = fw[F_T]
        if iw[H_HAS_TPREV] == 0:
            dt = T
        else:
            dt = t - fw[F_T_PREV]
            if T > dt:
                dt = T
        v[0] = (q[0] - st[S_Q_PREV]) / dt
    if ci[CI_FORCE] >= 0:
        F[0] = meas[ci[CI_FORCE]]
    return call_step(step, t, q, v, F, iw, fw)


@nb.njit(cache=True, inline="always")
def _outcome(code, t, iw, fw, st, q, row, last_row):
    """The channel row of a step: the kernel's channels after a success (then the last valid
    row), the held row with ``fault`` set after a fault (SlidingModeController._fault). Returns
    False when Python must handle the code (a rank report or a task error)."""
    nch = iw[H_NCH]
    if code == OK:
        ch = iw[H_F_CH]
        for c in range(nch):
            row[c] = fw[ch + c]
            last_row[c] = row[c]
        st[S_Q_PREV] = q[0]
        st[S_HAS_Q_PREV] = 1.0
        st[S_HAS_LAST] = 1.0
        return True
    if code == FAULT_MEASUREMENT or code == FAULT_COMMAND:
        slot = S_FAULT1_T if code == FAULT_MEASUREMENT else S_FAULT2_T
        if math.isnan(st[slot]):
            st[slot] = t
        for c in range(nch):
            row[c] = last_row[c]
        row[iw[H_CH_FAULT]] = float(code)
        return True
    return False


@nb.njit(cache=True)
def loop_init(ci, cp, sens_sig, sens_par, faults, noise, noise_off, y, st, ss, meas, T, Y):
    """Sample every sensor at t = 0 and read; the loop state of a new run."""
    for i in range(ci[CI_NSENS]):
        sample_sensor(i, 0.0, y, ci, cp, sens_sig, sens_par, faults, noise, noise_off, ss)
    read_sensors(ci, sens_par, ss, meas)
    st[S_FAULT1_T] = np.nan
    st[S_FAULT2_T] = np.nan
    if ci[CI_FINE] != 0:
        for j in range(y.size):
            Y[0, j] = y[j]
        T[0] = 0.0


@nb.njit(cache=True, inline="always")
def _plant(k, t, ci, cp, sens_sig, sens_par, faults, noise, noise_off, due, rhs_p, y, ss, work,
           ua, T, Y):
    """The plant over one control period (RK4 substeps, ZOH command ua) and the sensor samples
    due at each tick; the rows of T, Y for record = "integration"."""
    h = cp[CP_H]
    n_ticks = ci[CI_NTICKS]
    n_sub = ci[CI_NSUB]
    fine = ci[CI_FINE] != 0
    kind = ci[CI_RHS]
    per_ctrl = n_ticks * n_sub
    tj = t
    for j in range(n_ticks):
        r0 = 1 + k * per_ctrl + j * n_sub if fine else 0
        rk4_steps(kind, y, tj, ua, h, n_sub, rhs_p, work, Y, r0, fine)
        if fine:
            for i in range(n_sub):
                T[r0 + i] = tj + h * float(i + 1)
        tj = t + (j + 1) * n_sub * h
        for i in range(ci[CI_NSENS]):
            if due[j, i] != 0:
                sample_sensor(i, tj, y, ci, cp, sens_sig, sens_par, faults, noise, noise_off, ss)


@nb.njit(cache=True, error_model="numpy", nogil=True)
def loop_run(
    k0, k1, resume, ci, cp, iw, fw, sens_sig, sens_par, faults, noise, noise_off, due, rhs_p,
    y, st, ss, meas, row, last_row, work, T, Y, C, MEAS, q, v, F, step,
):
    """Control periods k0 <= k < k1 of simulate(): controller, RK4 substeps, sensor samples.

    ``resume`` = 1: the step k0 was handled by Python (its rank report and commit) and goes on
    from its outcome. Returns LOOP_DONE; LOOP_FAULT_AT_FIRST_STEP when the very first step
    faulted (the reference then records only the fault channel: the caller reruns it there);
    LOOP_STOPPED when the step returned a code Python handles (S_CODE, at step S_STOP_K).
    ``step`` is the address of the step kernel (:func:`~.kernels.step_address`).

    The controller's channels and the measurements are recorded channel-major: ``C[c, k]`` and
    ``MEAS[i, k]`` (each channel one contiguous row, the trajectory's channel without a copy).

    Every array is borrowed (:data:`~.memory.borrow`): the helpers it is passed to, some 50 calls
    per control period, then take no atomic reference counts. ``error_model="numpy"``: no
    zero-divisor test before each float division (every divisor here is a positive period, step,
    resolution or sample count; the quotients are the same). ``nogil``: another thread (the
    CLI's warm-up of matplotlib) runs meanwhile.
    """
    ci, cp, iw, fw, sens_sig = borrow(ci), borrow(cp), borrow(iw), borrow(fw), borrow(sens_sig)
    sens_par, faults, noise, noise_off = borrow(sens_par), borrow(faults), borrow(noise), borrow(noise_off)
    due, rhs_p, y, st, ss, meas = borrow(due), borrow(rhs_p), borrow(y), borrow(st), borrow(ss), borrow(meas)
    row, last_row, work, T, Y = borrow(row), borrow(last_row), borrow(work), borrow(T), borrow(Y)
    C, MEAS, q, v, F = borrow(C), borrow(MEAS), borrow(q), borrow(v), borrow(F)
    Tc = cp[CP_TC]
    fine = ci[CI_FINE] != 0
    nch = iw[H_NCH]
    ua = work[5, 0:1]  # the held command (a row of work: borrowed like it)
    for k in range(k0, k1):
        t = k * Tc
        if resume == 1 and k == k0:
            code = OK
        else:
            code = _control(t, meas, ci, cp, iw, fw, st, q, v, F, step)
        if not _outcome(code, t, iw, fw, st, q, row, last_row):
            st[S_STOP_K] = k
            st[S_CODE] = code
            return LOOP_STOPPED
        if st[S_HAS_LAST] == 0:
            return LOOP_FAULT_AT_FIRST_STEP
        for c in range(nch):
            C[c, k] = row[c]
        for i in range(ci[CI_NSENS]):
            MEAS[i, k] = meas[i]
        if not fine:
            for j in range(y.size):
                Y[k, j] = y[j]
            T[k] = t
        ua[0] = fw[iw[H_F_U_PREV]]  # the committed command, or the held one after a fault
        _plant(k, t, ci, cp, sens_sig, sens_par, faults, noise, noise_off, due, rhs_p, y, ss,
               work, ua, T, Y)
        read_sensors(ci, sens_par, ss, meas)
    return LOOP_DONE


def loop_signatures() -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The argument types of :func:`loop_run` and :func:`loop_init` as
    :meth:`~.loop.CompiledLoop.run` passes them (its arrays are all new, C-contiguous): what the
    first run's helper process compiles (:mod:`.precompile`;
    tests/test_engine_loop_precompile.py checks that a run compiles no other)."""
    types = nb.types
    i64 = types.int64
    i1, f1 = types.Array(i64, 1, "C"), types.Array(types.float64, 1, "C")
    i2, f2 = types.Array(i64, 2, "C"), types.Array(types.float64, 2, "C")
    # ci, cp, (iw, fw,) sens_sig, sens_par, faults, noise, noise_off
    config = (i1, f1, i1, f2, f2, f1, i1)
    run = (i64, i64, i64, i1, f1, i1, f1, *config[2:], i2, f1,  # due, rhs_p
           f1, f1, f2, f1, f1, f1, f2, f1, f2, f2, f2,  # y st ss meas row last_row work T Y C MEAS
           f1, f1, f1, i64)  # q, v, F, step
    init = (*config, f1, f1, f2, f1, f1, f2)  # y, st, ss, meas, T, Y
    return run, init
