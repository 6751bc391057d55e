"""Compiled (numba) kernels of the 1-DOF closed loop; see :mod:`.fastloop` for what they cover.

Everything the Python reference does per control period -- RK4 substeps of the plant, sensor
samples (noise, quantization, averaging, faults), the controller step of eq. (8) and its fault
handling -- is written here once more, operation for operation in the same order, so that the
compiled and the reference trajectories agree to rounding (in practice bit for bit).

The configuration is passed as flat arrays indexed by the module-level constants below
(numba caches module-level functions only and compiles the constants in):

* ``ci`` (int64): codes of the manifold, reaching law, estimator, actuation, bound, signals,
* ``cp`` (float64): gains and model numbers,
* ``st`` (float64): the run-time state (controller workspace, manifold state, fault record),
* references as ``(kind, par)`` term tables (a sum of constants and sinusoids, summed in order),
* sensors as per-sensor tables, the noise pre-drawn from the same generators as
  :class:`~slidingmodes.sim.sensors.SensorBank`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .integrators import rk4_steps

# ---- ci: integer configuration ---------------------------------------------------------
CI_MANIFOLD = 0  # MAN_TRACKING or MAN_FORCE_LIMIT
CI_RATE = 1  # RATE_VELOCITY or RATE_DIFFERENCE
CI_POS = 2  # sensor index of the position
CI_VEL = 3  # sensor index of the velocity, -1: backward difference of the position
CI_FORCE = 4  # sensor index of the force (force-limited manifold)
CI_LAW = 5
CI_EST = 6
CI_EST_FF = 7  # estimator feedforward flag
CI_EST_DRIFT = 8  # EquivalentControlEstimate.include_drift
CI_EST_INF = 9  # estimator gain g = inf
CI_ACT = 10
CI_SAT = 11
CI_KNOWN = 12  # model has a known force n = K q + B v
CI_NREF = 13  # terms of the position reference
CI_NFR = 14  # terms of the force limit F_r
CI_RHS = 15  # identifier of the plant rhs (integrators.compiled_rhs)
CI_NSENS = 16
CI_NTICKS = 17  # sensor ticks per control period
CI_NSUB = 18  # RK4 steps per tick
CI_FINE = 19  # record every integration step
CI_CONTACT = 20  # the world has a contact
CI_NFAULT = 21  # rows of the fault table
CI_SIZE = 22

MAN_TRACKING = 0
MAN_FORCE_LIMIT = 1
RATE_VELOCITY = 0
RATE_DIFFERENCE = 1
LAW_LINEAR = 0
LAW_RELAY = 1
LAW_FINITE_TIME = 2
LAW_BOUNDARY_LAYER = 3
EST_EXACT = 0
EST_NONE = 1
EST_EQUIVALENT = 2
EST_DOB = 3
ACT_DIRECT = 0
ACT_GAIN = 1
SAT_NONE = 0
SAT_CLIP = 1
SAT_NORM = 2
REF_CONSTANT = 0
REF_SINUSOID = 1
#: signals of a OneDofWorld a sensor may read
SIG_X = 0
SIG_V = 1
SIG_FE = 2
SIG_UP = 3
SIG_H = 4

# ---- cp: float configuration -----------------------------------------------------------
CP_T = 0  # controller period T [s]
CP_TC = 1  # simulator control period [s] (t_k = k T_c)
CP_H = 2  # integration step [s]
CP_M = 3  # nominal inertia M_n [kg]
CP_P = 4  # its inverse as the model stores it [1/kg]
CP_K = 5  # known stiffness [N/m]
CP_B = 6  # known damping [N s/m]
CP_G = 7  # manifold slope G [1/s]
CP_KF = 8  # eta_F D_F [m/(N s)]
CP_DX = 9  # mode hysteresis delta_x [m]
CP_L1 = 10  # law: D | K | rho | K
CP_L2 = 11  # law: - | - | delta | phi
CP_EST_G = 12  # estimator bandwidth g [rad/s]
CP_GAIN = 13  # actuation gain
CP_LO = 14  # clip lower bound
CP_HI = 15  # clip upper bound
CP_BOUND = 16  # norm bound
CP_V0 = 17  # controller's initial velocity
CP_TAU0 = 18  # tau_init
CP_XE = 19  # contact x_e [m]
CP_KE = 20  # contact k_e [N/m]
CP_CE = 21  # contact c_e [N s/m]
CP_TON = 22  # contact t_on [s]
CP_SIZE = 23

# ---- st: run-time state ----------------------------------------------------------------
S_TAU_PREV = 0
S_U_PREV = 1
S_Q_PREV = 2
S_HAS_Q_PREV = 3
S_T_PREV = 4
S_HAS_T_PREV = 5
S_SIG_PREV = 6
S_HAS_SIG_PREV = 7
S_FIRST = 8
S_FF = 9  # EquivalentControlEstimate ("ff", 0)
S_HAS_FF = 10
S_DU = 11  # ("du", 0)
S_HAS_DU = 12
S_Z = 13  # DisturbanceObserver "z"
S_HAS_Z = 14
S_VDOB = 15  # "v_prev"
S_HAS_VDOB = 16
S_NPREV = 17  # "n_prev"
S_HAS_NPREV = 18
S_E_PREV = 19  # manifold e_prev
S_HAS_E_PREV = 20
S_MODE = 21
S_SPOS = 22  # sigma_pos_prev
S_HAS_SPOS = 23
S_SFORCE = 24  # sigma_force_prev
S_HAS_SFORCE = 25
S_HAS_LAST = 26  # a step has succeeded (last channels exist)
S_FAULT1_T = 27  # time of the first non-finite measurement (NaN: none)
S_FAULT2_T = 28  # time of the first non-finite command (NaN: none)
S_SIZE = 29

# ---- channel slots of a controller row ---------------------------------------------------
CH_FORCE_MODE = 0
CH_E = 1
CH_SIGMA_F = 2
CH_F_R = 3
CH_REF = 4
CH_SIGMA = 5
CH_RANK = 6
CH_U = 7
CH_U_REQ = 8
CH_TAU = 9
CH_SAT = 10
CH_FAULT = 11
CH_SIZE = 12

# ---- sensor tables ------------------------------------------------------------------------
SP_NOISE = 0  # noise RMS
SP_QUANT = 1  # quantization step
SP_AVG = 2  # 1: average over the control period
SP_SIZE = 3
SS_LAST = 0  # latest sample
SS_SUM = 1  # running sum of the averaging window
SS_COUNT = 2  # samples in the window
SS_POS = 3  # next noise value
SS_SIZE = 4

#: kernel return codes
OK = 0
FAULT_AT_FIRST_STEP = 1


@nb.njit(cache=True)
def reference_eval(kind, par, n, t):
    """(r, r', r'') of a sum of constants and scalar sinusoids, summed term by term like
    :class:`~slidingmodes.references.SumReference` (the Sinusoid's scalar formulas)."""
    r = 0.0
    rd = 0.0
    rdd = 0.0
    for i in range(n):
        if kind[i] == REF_CONSTANT:
            a = par[i, 0]
            b = 0.0
            c = 0.0
        else:
            w1 = par[i, 2]
            a1 = par[i, 1]
            arg1 = w1 * t + par[i, 3]
            c1 = math.cos(arg1)
            s1 = math.sin(arg1)
            a = par[i, 0] + a1 * c1
            b = -a1 * w1 * s1
            c = -a1 * w1 * w1 * c1
        if i == 0:
            r = a
            rd = b
            rdd = c
        else:
            r += a
            rd += b
            rdd += c
    return r, rd, rdd


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def sample_sensor(i, t, y, ci, cp, sens_sig, sens_par, faults, noise, noise_off, ss):
    """One sample of sensor i at time t (SensorBank.sample)."""
    val = _true_signal(sens_sig[i], t, y, cp, ci[CI_CONTACT] != 0)
    std = sens_par[i, SP_NOISE]
    if std > 0:
        pos = int(ss[i, SS_POS])
        val = val + std * noise[noise_off[i] + pos]
        ss[i, SS_POS] = pos + 1
    q = sens_par[i, SP_QUANT]
    if q > 0:
        val = np.rint(val / q) * q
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


@nb.njit(cache=True)
def read_sensors(ci, sens_par, ss, meas):
    """The measurement for the controller; resets the averaging windows (SensorBank.read)."""
    for i in range(ci[CI_NSENS]):
        if sens_par[i, SP_AVG] != 0 and ss[i, SS_COUNT] > 0:
            meas[i] = ss[i, SS_SUM] / ss[i, SS_COUNT]
            ss[i, SS_SUM] = 0.0
            ss[i, SS_COUNT] = 0
        else:
            meas[i] = ss[i, SS_LAST]


@nb.njit(cache=True)
def _psi(ci, cp, s):
    """Reaching law Psi(sigma) for a scalar sigma (control.reaching)."""
    law = ci[CI_LAW]
    if law == LAW_LINEAR:
        return cp[CP_L1] * s
    if law == LAW_RELAY:
        if s > 0:
            sg = 1.0
        elif s < 0:
            sg = -1.0
        elif s == 0:
            sg = 0.0
        else:
            sg = np.nan
        return cp[CP_L1] * sg
    if law == LAW_FINITE_TIME:
        ss = s * s
        if ss == 0.0:
            return 0.0
        v = 0.5 * ss
        return (cp[CP_L1] * v ** cp[CP_L2] / ss) * s
    x = s / cp[CP_L2]
    if x < -1.0:
        x = -1.0
    elif x > 1.0:
        x = 1.0
    return cp[CP_L1] * x


@nb.njit(cache=True)
def command_of(ci, cp, tau):
    """Unbounded actuator command for a generalized force (Actuation.command)."""
    if ci[CI_ACT] == ACT_GAIN:
        return tau / cp[CP_GAIN]
    return tau


@nb.njit(cache=True)
def _fault(kind, t, st, row, last_row):
    """Hold the last valid command and channels (SlidingModeController._fault)."""
    slot = S_FAULT1_T if kind == 1 else S_FAULT2_T
    if math.isnan(st[slot]):
        st[slot] = t
    for c in range(CH_SIZE):
        row[c] = last_row[c]
    row[CH_FAULT] = float(kind)
    return st[S_U_PREV]


@nb.njit(cache=True)
def control_step(t, meas, ci, cp, ref_kind, ref_par, fr_kind, fr_par, st, row, last_row):
    """One step of SlidingModeController.step for the supported 1-DOF configurations.

    Fills ``row`` (the channel slots) and returns the command u to hold; ``st`` is updated as
    the controller's workspace, manifold state and estimator state would be.
    """
    for i in range(ci[CI_NSENS]):
        if not math.isfinite(meas[i]):
            return _fault(1, t, st, row, last_row)
    T = cp[CP_T]
    if st[S_HAS_T_PREV] == 0:
        dt = T
    else:
        dt = t - st[S_T_PREV]
        if T > dt:
            dt = T
    q = meas[ci[CI_POS]]
    if ci[CI_VEL] >= 0:
        v = meas[ci[CI_VEL]]
    elif st[S_HAS_Q_PREV] == 0:
        v = cp[CP_V0]
    else:
        v = (q - st[S_Q_PREV]) / dt
    # model (ConstantInertiaModel): n = K q + B v (LinearForce)
    if ci[CI_KNOWN] != 0:
        n = cp[CP_K] * q + cp[CP_B] * v
    else:
        n = 0.0
    M = cp[CP_M]
    P = cp[CP_P]
    # manifold (TrackingManifold or ForceLimitedTracking over x = q[0], J = 1, J' v = 0)
    r, rd, rdd = reference_eval(ref_kind, ref_par, ci[CI_NREF], t)
    e = q - r
    if ci[CI_RATE] == RATE_DIFFERENCE:
        ed = 0.0 if st[S_HAS_E_PREV] == 0 else (e - st[S_E_PREV]) / dt
    else:
        ed = 1.0 * v - rd
    st[S_E_PREV] = e
    st[S_HAS_E_PREV] = 1.0
    G = cp[CP_G]
    has_override = False
    override = 0.0
    F = 0.0
    Fr = 0.0
    if ci[CI_MANIFOLD] == MAN_TRACKING:
        sigma = G * e + ed
        drift = G * ed + 0.0 - rdd
    else:
        F = meas[ci[CI_FORCE]]
        Fr, Frd, _ = reference_eval(fr_kind, fr_par, ci[CI_NFR], t)
        if st[S_MODE] == 0:
            if F >= Fr and r >= q - 0.5 * cp[CP_DX]:
                st[S_MODE] = 1.0
        elif r <= q - cp[CP_DX]:
            st[S_MODE] = 0.0
        k = cp[CP_KF]
        sigma_pos = G * e + ed
        sigma_force = ed + rd + k * (F - Fr)
        if st[S_MODE] == 1:
            sigma = sigma_force
            drift = -k * Frd
            has_override = st[S_HAS_SFORCE] != 0
            override = st[S_SFORCE]
        else:
            sigma = sigma_pos
            drift = G * ed + 0.0 - rdd
            has_override = st[S_HAS_SPOS] != 0
            override = st[S_SPOS]
        st[S_SPOS] = sigma_pos
        st[S_HAS_SPOS] = 1.0
        st[S_SFORCE] = sigma_force
        st[S_HAS_SFORCE] = 1.0
    if has_override:
        has_sprev = True
        sprev = override
    else:
        has_sprev = st[S_HAS_SIG_PREV] != 0
        sprev = st[S_SIG_PREV]
    JPn = P * n
    tau_prev = st[S_TAU_PREV]
    # estimator (control.estimators)
    est = ci[CI_EST]
    inf_g = ci[CI_EST_INF] != 0
    ff = 0.0
    du = 0.0
    z = 0.0
    n_ff = 0.0
    if est == EST_EXACT:
        d = -JPn + 0.0 + drift
    elif est == EST_NONE:
        d = 0.0
    elif est == EST_EQUIVALENT:
        ff = -JPn if ci[CI_EST_FF] != 0 else 0.0
        if ci[CI_EST_DRIFT] != 0:
            ff = ff + 0.0 + drift
        ff_prev = st[S_FF] if st[S_HAS_FF] != 0 else ff
        dsig = 0.0 if not has_sprev else (sigma - sprev) / dt
        raw = dsig - P * tau_prev - ff_prev
        if st[S_HAS_DU] == 0 or inf_g:
            du = raw
        else:
            du = st[S_DU] + (1.0 - math.exp(-cp[CP_EST_G] * dt)) * (raw - st[S_DU])
        d = ff + du
    else:
        n_ff = n if ci[CI_EST_FF] != 0 else 0.0
        n_prev = st[S_NPREV] if st[S_HAS_NPREV] != 0 else n_ff
        if st[S_FIRST] != 0 or st[S_HAS_VDOB] == 0:
            acc = 0.0
        else:
            acc = (v - st[S_VDOB]) / dt
        raw = tau_prev - n_prev - M * acc
        if st[S_HAS_Z] == 0 or inf_g:
            z = raw
        else:
            z = st[S_Z] + (1.0 - math.exp(-cp[CP_EST_G] * dt)) * (raw - st[S_Z])
        tau_dis = n_ff + z
        d = -P * tau_dis + 0.0 + drift
    # one level, J = 1: solve_hierarchy reduces to tau = (target - J P 0) / (J P J^T)
    target = -d - _psi(ci, cp, sigma)
    rr = target - P * 0.0
    tau = 0.0 + 1.0 * (rr / P)
    # actuation and bound
    u_req = command_of(ci, cp, tau)
    u = command_of(ci, cp, tau)
    sat = 0.0
    sk = ci[CI_SAT]
    if sk == SAT_CLIP:
        if u < cp[CP_LO]:
            u = cp[CP_LO]
            sat = 1.0
        elif u > cp[CP_HI]:
            u = cp[CP_HI]
            sat = 1.0
    elif sk == SAT_NORM:
        nrm = math.sqrt(u * u)
        if not (nrm <= cp[CP_BOUND]):
            u = u * (cp[CP_BOUND] / nrm)
            sat = 1.0
    tau_applied = u * cp[CP_GAIN] if ci[CI_ACT] == ACT_GAIN else u
    if not (math.isfinite(u) and math.isfinite(tau_applied)):
        return _fault(2, t, st, row, last_row)
    row[CH_FORCE_MODE] = st[S_MODE]
    row[CH_E] = e
    row[CH_SIGMA_F] = F - Fr
    row[CH_F_R] = Fr
    row[CH_REF] = r
    row[CH_SIGMA] = sigma
    row[CH_RANK] = 0.0
    row[CH_U] = u
    row[CH_U_REQ] = u_req
    row[CH_TAU] = tau_applied
    row[CH_SAT] = sat
    row[CH_FAULT] = 0.0
    # commit
    if est == EST_EQUIVALENT:
        st[S_FF] = ff
        st[S_HAS_FF] = 1.0
        st[S_DU] = du
        st[S_HAS_DU] = 1.0
    elif est == EST_DOB:
        st[S_Z] = z
        st[S_HAS_Z] = 1.0
        st[S_VDOB] = v
        st[S_HAS_VDOB] = 1.0
        st[S_NPREV] = n_ff
        st[S_HAS_NPREV] = 1.0
    st[S_TAU_PREV] = tau_applied
    st[S_U_PREV] = u
    st[S_Q_PREV] = q
    st[S_HAS_Q_PREV] = 1.0
    st[S_T_PREV] = t
    st[S_HAS_T_PREV] = 1.0
    st[S_SIG_PREV] = sigma
    st[S_HAS_SIG_PREV] = 1.0
    st[S_FIRST] = 0.0
    st[S_HAS_LAST] = 1.0
    for c in range(CH_SIZE):
        last_row[c] = row[c]
    return u


@nb.njit(cache=True)
def loop_init(ci, cp, sens_sig, sens_par, faults, noise, noise_off, y, st, ss, meas, T, Y):
    """Sample every sensor at t = 0, read, and reset the controller (SlidingModeController.reset)."""
    for i in range(ci[CI_NSENS]):
        sample_sensor(i, 0.0, y, ci, cp, sens_sig, sens_par, faults, noise, noise_off, ss)
    read_sensors(ci, sens_par, ss, meas)
    st[S_TAU_PREV] = cp[CP_TAU0]
    st[S_U_PREV] = command_of(ci, cp, cp[CP_TAU0])
    st[S_FIRST] = 1.0
    st[S_FAULT1_T] = np.nan
    st[S_FAULT2_T] = np.nan
    if ci[CI_FINE] != 0:
        for j in range(y.size):
            Y[0, j] = y[j]
        T[0] = 0.0


@nb.njit(cache=True)
def loop_run(
    k0, k1, ci, cp, ref_kind, ref_par, fr_kind, fr_par, sens_sig, sens_par, faults, noise,
    noise_off, due, rhs_p, y, st, ss, meas, last_row, work, cols, T, Y, C, MEAS,
):
    """Control periods k0 <= k < k1 of simulate(): controller, RK4 substeps, sensor samples.

    Channel slot c of a step goes to column ``cols[c]`` of C (-1: not recorded).

    Returns OK, or FAULT_AT_FIRST_STEP when the very first step faulted (the reference then
    records only the fault channel; the caller falls back to it).
    """
    Tc = cp[CP_TC]
    h = cp[CP_H]
    n_ticks = ci[CI_NTICKS]
    n_sub = ci[CI_NSUB]
    n_sens = ci[CI_NSENS]
    fine = ci[CI_FINE] != 0
    kind = ci[CI_RHS]
    per_ctrl = n_ticks * n_sub
    row = np.empty(CH_SIZE)
    ua = np.empty(1)
    for k in range(k0, k1):
        t = k * Tc
        u = control_step(t, meas, ci, cp, ref_kind, ref_par, fr_kind, fr_par, st, row, last_row)
        if st[S_HAS_LAST] == 0:
            return FAULT_AT_FIRST_STEP
        for c in range(CH_SIZE):
            if cols[c] >= 0:
                C[k, cols[c]] = row[c]
        for i in range(n_sens):
            MEAS[k, i] = meas[i]
        if not fine:
            for j in range(y.size):
                Y[k, j] = y[j]
            T[k] = t
        ua[0] = u
        tj = t
        for j in range(n_ticks):
            if fine:
                r0 = 1 + k * per_ctrl + j * n_sub
                rk4_steps(kind, y, tj, ua, h, n_sub, rhs_p, work, Y, r0, True)
                for i in range(n_sub):
                    T[r0 + i] = tj + h * float(i + 1)
            else:
                rk4_steps(kind, y, tj, ua, h, n_sub, rhs_p, work, Y, 0, False)
            tj = t + (j + 1) * n_sub * h
            for i in range(n_sens):
                if due[j, i] != 0:
                    sample_sensor(i, tj, y, ci, cp, sens_sig, sens_par, faults, noise,
                                  noise_off, ss)
        read_sensors(ci, sens_par, ss, meas)
    return OK
