"""Compiled kernels of the sites' loop over a compound world of axes (:mod:`.world_loop`).

Everything :func:`slidingmodes.sim.link.simulate_sites` does per control period on a
:class:`~slidingmodes.sim.bilateral_world.CoupledAxesWorld` -- the running integrals, the link
(delay FIFO, losses with held values), each site's view, its controller step (the engine's one
step kernel, called by address, on the site's own program), the held commands, the world's RK4
(:func:`~slidingmodes.sim.bilateral_world.coupled_rk4`, the reference's own integrator) and the
sensor samples (:func:`~.loop_kernels.sensor_value`, the 1-DOF loop's) -- runs here, in the
reference's order.

Tables (built by :mod:`.world_loop`): ``wi`` the integer configuration (``W_*`` below), ``ci``
the 1-DOF loop's sensor configuration (``CI_NSENS``, ``CI_NFAULT``, ``CI_NTICKS``, ``CI_NSUB``),
``sens_dev`` the kind and device of each sensor's signal (``SK_*``), ``iw_all`` / ``fw_all``
the sites' programs end to end (``prog_off``: each program's [iw start, iw end, fw start, fw
end]), ``q_idx`` the sensor of each generalized position, ``sc_idx`` / ``sc_int`` each site's
scalar signals (sensor index; 1: its running integral), ``colmap`` each site's channel -> column.
"""

from __future__ import annotations

import math

import numba as nb

from ..environment.contact import contact_force
from ..environment.operator import OPERATOR_PARAMS, operator_force
from ..sim.bilateral_world import DEVICE_PARAMS, coupled_rk4
from .jit_options import CALLEE
from .layout import (
    CI_NSENS,
    CI_NSUB,
    CI_NTICKS,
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
)
from .loop_kernels import read_sensors, sensor_value
from .memory import F1, F2, I1, I2, borrow, call_step

#: the argument types of this module's kernels called from Python, as
#: :class:`~.world_loop.CompiledWorldLoop` passes them (all arrays new, C-contiguous): what the
#: first run's helper compiles (:mod:`.precompile`)
SIGNATURES: dict[str, tuple[str, ...]] = {
    "world_init": (I1, I2, F2, F2, F1, I1, F1, F1, F2, F1),
    "world_run": (
        "int64", "int64", "int64", "float64", "float64", I1, I1, I2, I1, F2, F2, F1, I1, I2,
        F1, I1, F1, I2, I1, I2, I2, I1, F2, I1, I2, I1, I1, I1, F2, "float64", F1, F1,
        F2, F2, F1, F1, F2, "float64[:, :, :, ::1]", "float64[:, :, ::1]", F1, F2, F2, F2,
        F2, F2, F2, F1, F1, F1, F1, F1, F2, F2, F2, "int64"),
}

# ---- sensor signal kinds -------------------------------------------------------------------------
SK_X = 0
SK_V = 1
SK_FH = 2
SK_FE = 3
# ---- wi: integer configuration -------------------------------------------------------------------
W_NDEV = 0
W_NSITES = 1
W_MULTI = 2
W_DELAY = 3  # d control periods
W_NPAIRS = 4
W_NV = 5
W_SIZE = 6
# ---- per-site state (rows of ``ss_site``) --------------------------------------------------------
SS_HAS_QPREV = 0
SS_HAS_LAST = 1
SS_FAULT1_T = 2
SS_FAULT2_T = 3
SS_SIZE_SITE = 4
# ---- loop state ``lst`` -----------------------------------------------------------------------
L_STOP_K = 0
L_STOP_SITE = 1
L_CODE = 2
L_SIZE = 3


@nb.njit(cache=True, inline="always")
def true_signal(kind, dev, t, y, wp):
    """A scalar signal of the world (CoupledAxesWorld.signals): x, v, F_h or F_e of ``dev``."""
    n = int(wp[0])
    x = y[dev]
    v = y[n + dev]
    if kind == SK_X:
        return x
    if kind == SK_V:
        return v
    o = 1 + dev * DEVICE_PARAMS
    if kind == SK_FH:
        if wp[o + 4] != 0.0:
            return operator_force(t, x, v, wp, o + 5)
        return 0.0
    return contact_force(x, v, t, wp, o + 5 + OPERATOR_PARAMS)


@nb.njit(cache=True)
def world_init(ci, sens_dev, sens_par, faults, noise, noise_off, wp, y, ss, meas):
    """Every sensor samples the world at t = 0; the first measurement."""
    for i in range(ci[CI_NSENS]):
        val = true_signal(sens_dev[i, 0], sens_dev[i, 1], 0.0, y, wp)
        sensor_value(i, 0.0, val, ci, sens_par, faults, noise, noise_off, ss)
    read_sensors(ci, sens_par, ss, meas)


@nb.njit(cache=True, **CALLEE)
def _link(k, wi, Tc, sens_site, meas, integ, ring, fifo, last, pair_src, pair_dst, lost, vval,
          vint):
    """The running integrals, the packets over the link and every site's view (simulate_sites)."""
    n_s = meas.size
    d = wi[W_DELAY]
    for i in range(n_s):  # integ[n_s + i]: the last finite sample (simulate_sites' held)
        if math.isfinite(meas[i]):
            integ[n_s + i] = meas[i]
        integ[i] = integ[i] + Tc * integ[n_s + i]
    slot = k % (d + 1)
    for i in range(n_s):
        ring[slot, i] = integ[i]
    old = (k + 1) % (d + 1)  # the integrals of k - d (zero before)
    for i in range(n_s):
        a = sens_site[i]
        vval[a, i] = meas[i]
        vint[a, i] = ring[old, i]
    for p in range(wi[W_NPAIRS]):
        a = pair_src[p]
        b = pair_dst[p]
        if d > 0:
            fs = k % d
            for i in range(n_s):
                if sens_site[i] == a:
                    av = fifo[p, fs, 0, i]
                    ai = fifo[p, fs, 1, i]
                    fifo[p, fs, 0, i] = meas[i]
                    fifo[p, fs, 1, i] = integ[i]
                    if lost[p] == 0.0:
                        last[p, 0, i] = av
                        last[p, 1, i] = ai
                    else:
                        last[p, 1, i] = last[p, 1, i] + Tc * last[p, 0, i]
        else:
            for i in range(n_s):
                if sens_site[i] == a:
                    if lost[p] == 0.0:
                        last[p, 0, i] = meas[i]
                        last[p, 1, i] = integ[i]
                    else:
                        last[p, 1, i] = last[p, 1, i] + Tc * last[p, 0, i]
        for i in range(n_s):
            if sens_site[i] == a:
                vval[b, i] = last[p, 0, i]
                vint[b, i] = last[p, 1, i]


@nb.njit(cache=True, **CALLEE)
def _site_step(si, t, wi, iw, fw, multi, vval, vint, q_idx, sc_idx, sc_int, n_sc, v0, q_prev,
               ss_site, q, v, F, step):
    """The site's measurement (all signals finite, q, the backward-difference velocity, the
    scalar signals) and its step kernel; returns the kernel's code."""
    n_s = vval.shape[1]
    for i in range(n_s):
        if not math.isfinite(vval[si, i]):
            return FAULT_MEASUREMENT
        if multi and not math.isfinite(vint[si, i]):
            return FAULT_MEASUREMENT
    nv = wi[W_NV]
    for c in range(nv):
        q[c] = vval[si, q_idx[c]]
    if ss_site[si, SS_HAS_QPREV] == 0:
        for c in range(nv):
            v[c] = v0[si, c]
    else:
        T = fw[F_T]
        if iw[H_HAS_TPREV] == 0:
            dt = T
        else:
            dt = t - fw[F_T_PREV]
            if T > dt:
                dt = T
        for c in range(nv):
            v[c] = (q[c] - q_prev[si, c]) / dt
    for j in range(n_sc[si]):
        i = sc_idx[si, j]
        if sc_int[si, j] == 0:
            F[2 * j] = vval[si, i]
            F[2 * j + 1] = 1.0
        elif multi:
            F[2 * j] = vint[si, i]
            F[2 * j + 1] = 1.0
        else:
            F[2 * j] = 0.0
            F[2 * j + 1] = 0.0
    return call_step(step, t, q, v, F, iw, fw)


@nb.njit(cache=True, **CALLEE)
def _site_outcome(code, si, t, iw, fw, q, q_prev, ss_site, row, last_row):
    """The site's channel row after its step (as _outcome of the 1-DOF loop); False when
    Python must handle the code."""
    nch = iw[H_NCH]
    if code == OK:
        ch = iw[H_F_CH]
        for c in range(nch):
            row[si, c] = fw[ch + c]
            last_row[si, c] = row[si, c]
        for c in range(q.size):
            q_prev[si, c] = q[c]
        ss_site[si, SS_HAS_QPREV] = 1.0
        ss_site[si, SS_HAS_LAST] = 1.0
        return True
    if code == FAULT_MEASUREMENT or code == FAULT_COMMAND:
        slot = SS_FAULT1_T if code == FAULT_MEASUREMENT else SS_FAULT2_T
        if math.isnan(ss_site[si, slot]):
            ss_site[si, slot] = t
        for c in range(nch):
            row[si, c] = last_row[si, c]
        row[si, iw[H_CH_FAULT]] = float(code)
        return True
    return False


@nb.njit(cache=True, **CALLEE)
def _advance(t, h, ci, sens_dev, sens_par, faults, noise, noise_off, due, wp, y, u, out, ss,
             meas):
    """One control period of the world under the held command u, the sensors' samples at their
    ticks, the next measurement (link._advance)."""
    n_ticks = ci[CI_NTICKS]
    n_sub = ci[CI_NSUB]
    yn = coupled_rk4(y, t, u, h, n_sub * n_ticks, n_sub, wp, out)
    hs = h * n_sub
    for j in range(n_ticks):
        tj = t + hs * float(j + 1)
        for i in range(ci[CI_NSENS]):
            if due[j, i] != 0:
                val = true_signal(sens_dev[i, 0], sens_dev[i, 1], tj, out[j], wp)
                sensor_value(i, tj, val, ci, sens_par, faults, noise, noise_off, ss)
    for j in range(y.size):
        y[j] = yn[j]
    read_sensors(ci, sens_par, ss, meas)


@nb.njit(cache=True)
def world_run(k0, k1, resume_site, Tc, h, wi, ci, sens_dev, sens_site, sens_par, faults, noise,
              noise_off, due, wp, iw_all, fw_all, prog_off, q_idx, sc_idx, sc_int, n_sc, v0,
              cmd_site, colmap, lost_col, pair_src, pair_dst, draws, loss, y, u, out, ss, meas,
              integ, ring, fifo, last, lost, vval, vint, q_prev, ss_site, row, last_row, q, v, F,
              lst, T, Y, C, MEAS, step):
    """Control periods k0 <= k < k1 of simulate_sites (module docstring).

    ``resume_site`` >= 0: at step k0 the link and the sites before it are done and that site's
    step was handled by Python (a rank report and its commit); it goes on from its outcome.
    Returns LOOP_DONE, LOOP_FAULT_AT_FIRST_STEP (a site's very first step faulted: the caller
    runs the reference) or LOOP_STOPPED (a site's step returned a code Python handles: L_CODE
    of site L_STOP_SITE at step L_STOP_K).
    """
    # every array borrowed (memory.borrow): the helpers take no atomic reference counts
    wi, ci, sens_dev, sens_site, sens_par = (borrow(wi), borrow(ci), borrow(sens_dev),
                                             borrow(sens_site), borrow(sens_par))
    faults, noise, noise_off, due, wp = (borrow(faults), borrow(noise), borrow(noise_off),
                                         borrow(due), borrow(wp))
    iw_all, fw_all, prog_off, q_idx = borrow(iw_all), borrow(fw_all), borrow(prog_off), borrow(q_idx)
    sc_idx, sc_int, n_sc, v0, cmd_site = (borrow(sc_idx), borrow(sc_int), borrow(n_sc), borrow(v0),
                                          borrow(cmd_site))
    colmap, lost_col, pair_src, pair_dst, draws = (borrow(colmap), borrow(lost_col),
                                                   borrow(pair_src), borrow(pair_dst), borrow(draws))
    y, u, out, ss, meas, integ = borrow(y), borrow(u), borrow(out), borrow(ss), borrow(meas), borrow(integ)
    ring, fifo, last, lost, vval = borrow(ring), borrow(fifo), borrow(last), borrow(lost), borrow(vval)
    vint, q_prev, ss_site, row, last_row = (borrow(vint), borrow(q_prev), borrow(ss_site),
                                            borrow(row), borrow(last_row))
    q, v, F, lst, T, Y, C, MEAS = (borrow(q), borrow(v), borrow(F), borrow(lst), borrow(T), borrow(Y),
                                   borrow(C), borrow(MEAS))
    n_sites = wi[W_NSITES]
    multi = wi[W_MULTI] != 0
    for k in range(k0, k1):
        t = k * Tc
        s_first = 0
        if resume_site >= 0 and k == k0:
            s_first = resume_site
        elif multi:
            for p in range(wi[W_NPAIRS]):
                lost[p] = 1.0 if loss > 0.0 and draws[k, p] < loss else 0.0
            _link(k, wi, Tc, sens_site, meas, integ, ring, fifo, last, pair_src, pair_dst, lost,
                  vval, vint)
        else:
            for i in range(meas.size):
                vval[0, i] = meas[i]
        for si in range(s_first, n_sites):
            iw = iw_all[prog_off[si, 0]:prog_off[si, 1]]
            fw = fw_all[prog_off[si, 2]:prog_off[si, 3]]
            if resume_site >= 0 and k == k0 and si == resume_site:
                code = OK
            else:
                code = _site_step(si, t, wi, iw, fw, multi, vval, vint, q_idx, sc_idx, sc_int,
                                  n_sc, v0, q_prev, ss_site, q, v, F, step)
            if not _site_outcome(code, si, t, iw, fw, q, q_prev, ss_site, row, last_row):
                lst[L_STOP_K] = k
                lst[L_STOP_SITE] = si
                lst[L_CODE] = code
                return LOOP_STOPPED
            if ss_site[si, SS_HAS_LAST] == 0:
                return LOOP_FAULT_AT_FIRST_STEP
            for c in range(iw[H_NCH]):
                col = colmap[si, c]
                if col >= 0:
                    C[k, col] = row[si, c]
            for c in range(u.size):
                if cmd_site[c] == si:
                    u[c] = fw[iw[H_F_U_PREV] + c]
        if multi:
            for p in range(wi[W_NPAIRS]):
                C[k, lost_col[p]] = lost[p]
        for i in range(meas.size):
            MEAS[k, i] = meas[i]
        for j in range(y.size):
            Y[k, j] = y[j]
        T[k] = t
        _advance(t, h, ci, sens_dev, sens_par, faults, noise, noise_off, due, wp, y, u, out, ss,
                 meas)
    return LOOP_DONE
