"""The x-y teleoperator's sensor ticks compiled: bilateral-xy's control period in the Python
sites' loop (:func:`slidingmodes.sim.link.simulate_sites`) without its per-tick Python.

In the sites' loop a control period of a
:class:`~slidingmodes.sim.bilateral_world.TeleoperatorWorld` is ``_advance``: the world's
``integrate_ticks`` (its master by the compiled integrator of :mod:`.constrained`, its stages by
``coupled_rk4``), ``sample_many`` (a dict of every signal at every tick: the handle state and the
operator's force after a Pinocchio call, the stages' positions, velocities and wall forces) and
:class:`~slidingmodes.sim.sensors.SensorBank` sampling the due sensors at each tick, then its
``read``. :class:`CompiledTicks` is the same period with the same integrator, and at each tick
with a due sensor one compiled tick (:func:`tick`) on the integrator's Pinocchio Data at the
tick's master state: the next tick's first evaluation's Pinocchio calls, the tick made in the same
compiled call as that evaluation's stage (:func:`tick_stage`), the last tick's after one more
(:func:`tick_at`; ``CompiledConstrainedDynamics._steps``' ``ticks``), every array bound once by
address in an int64 table (``TT_*``): the handle state and the operator's force
(``constrained_kernels.handle_state``, what the Python ``_master_tick`` calls), the tick's signals
(the master's encoders q_a1 = q_0, q_a2 = q_2, F_h, x_m = P - P_0, v_m = P', each stage's x, v
and wall force ``environment.contact.contact_force``: the arithmetic of
``UnilateralSpring.force``) and the due sensors (``loop_kernels.sensor_value``: noise,
quantization, faults, the averaging window, the noise pre-drawn from SensorBank's own streams by
``multibody.vector_noise``); then ``loop_kernels.read_sensors``. The measurements, and so the
whole run, are the Python period's to the bit (tests/test_engine_constrained_compound.py).

Installed by :func:`.constrained.install` on a ``TeleoperatorWorld`` whose master has the
compiled integrator (``world.compiled_ticks``); :meth:`CompiledTicks.start` takes over a
SensorBank after its first sample and read, or returns None (the Python ``_advance`` runs) when
a sensor reads a signal outside the tick's (``unsupported_reason``).

Sizes passed to a jitted callee are run-time integers (``np.int64(TT_SIZE)``, ``np.int64(2)``,
...), and :func:`tick_stage` calls ``stage_at(np.int64(0), ...)``: a literal argument is typed
``Literal[int](...)`` and numba compiles the callee once more for it (``stage_at``, with
``stage`` inlined, a second time for ``Literal[int](0)``: 5 602 LLVM IR instructions;
docs/performance.md). :func:`tick` is inlined into :func:`tick_at`, its one caller.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numba as nb
import numpy as np

from ..core.types import FloatArray
from ..environment.contact import contact_force
from ..environment.operator import OPERATOR_PARAMS
from ..sim.bilateral_world import DEVICE_PARAMS
from ..sim.sensors import Sensor, SensorBank
from . import constrained_kernels as ck
from . import layout as K
from .loop_kernels import read_sensors, sensor_value
from .memory import F1, F2, I1, f64_at, f64_at_c, i64_at
from .multibody import vector_noise

#: the argument types of this module's kernels called from Python, as :class:`CompiledTicks`
#: passes them (the ticks' arrays by address, from a table): what the first run's helper
#: compiles (:mod:`.precompile`)
SIGNATURES: dict[str, tuple[str, ...]] = {
    "tick_stage": ("float64", "float64", "int64", "int64", "int64"),
    "read": (I1, F2, F2, F1),
}

#: the master's tick signals, in the order of the tick's signal vector (the stages' follow:
#: x, v, F_e of each)
MASTER_SIGNALS = ("q_a1", "q_a2", "F_h_x", "F_h_y", "x_m_x", "x_m_y", "v_m_x", "v_m_y")


@nb.njit(cache=True, error_model="numpy", inline="always")
def tick(t, ym, ys, faddr, iwf, fwf, pw, hmode, ws, home, sp, n_dev, ci, sens_par, faults,
         noise, noise_off, ss, src, due, sv):  # pragma: no cover - compiled
    """One sensor tick at (t, [ym, ys]) with Pinocchio's Data at ym (module docstring): the
    tick's signals into ``sv``, then every sensor i with ``due[i]``."""
    oh = ck.handle_state(t, faddr, iwf, fwf, pw, hmode, ws)
    nv = ym.size // 2
    _, _, _, _, _, o_pd, o_f, _ = ck.ws_offsets(nv)
    sv[0] = ym[0]
    sv[1] = ym[2]
    for r in range(2):
        sv[2 + r] = ws[o_f + r]
        sv[4 + r] = fwf[oh + r] - home[r]
        sv[6 + r] = ws[o_pd + r]
    for i in range(n_dev):
        x = ys[i]
        v = ys[n_dev + i]
        sv[8 + 3 * i] = x
        sv[9 + 3 * i] = v
        o = 1 + i * DEVICE_PARAMS + 5 + OPERATOR_PARAMS  # the contact's (coupled_axes_rhs)
        sv[10 + 3 * i] = contact_force(x, v, t, sp, o)
    for i in range(ci[K.CI_NSENS]):
        if due[i] != 0:
            sensor_value(i, t, sv[src[i]], ci, sens_par, faults, noise, noise_off, ss)


#: :func:`tick_at`'s table (int64): the tick's arrays by address (and their sizes), bound once
TT_STAGE = 0  # the master integrator's stage table (constrained_kernels.T_*): its Data, ws
TT_T = 1  # the ticks' times (n_ticks)
TT_NT = 2  # n_ticks
TT_STATES = 3  # the period's states (n_ticks x n_state, row-major)
TT_NSTATE = 4
TT_M = 5  # the master's share of a state (2 nv)
TT_HOME = 6  # the handle's home (2)
TT_SP = 7  # the stages' parameters
TT_NSP = 8
TT_NDEV = 9
TT_CI = 10
TT_NCI = 11
TT_PAR = 12  # the sensors' parameters (n_sensors x SP_SIZE)
TT_NSENS = 13
TT_FAULTS = 14  # (n_faults x 3)
TT_NFAULT = 15
TT_NOISE = 16
TT_NNOISE = 17
TT_NOISE_OFF = 18  # int64 (n_sensors)
TT_SS = 19  # the sensors' state (n_sensors x SS_SIZE)
TT_SRC = 20  # int64 (n_sensors)
TT_DUE = 21  # int64 (n_ticks x n_sensors)
TT_SV = 22  # the tick's signals
TT_NSV = 23
TT_SIZE = 24


@nb.njit(cache=True, error_model="numpy")
def tick_at(j, ttab):  # pragma: no cover - compiled
    """Tick j of the period (:func:`tick`) with every array read from the int64 table at the
    address ``ttab`` (``TT_*``): two scalar arguments to dispatch instead of 21."""
    tb = i64_at(ttab, np.int64(TT_SIZE))
    ns = tb[TT_NSENS]
    due = i64_at(tb[TT_DUE] + 8 * j * ns, ns)
    any_due = False
    for i in range(ns):
        if due[i] != 0:
            any_due = True
    if not any_due:
        return  # no sensor due at this tick: nothing to sample
    st = i64_at(tb[TT_STAGE], np.int64(ck.T_SIZE))
    nv = st[ck.T_NV]
    n_ws = st[ck.T_NWS]
    ws = f64_at(st[ck.T_WS], n_ws)
    n_state = tb[TT_NSTATE]
    nt = tb[TT_NT]
    ys = f64_at(tb[TT_STATES] + 8 * (j * n_state + tb[TT_M]), n_state - tb[TT_M])
    ym = f64_at(st[ck.T_WS] + 8 * ck.ws_offsets(nv)[1], 2 * nv)  # the stage point yt
    tick(f64_at(tb[TT_T], nt)[j], ym, ys, st[ck.T_FADDR],
         i64_at(st[ck.T_IW], st[ck.T_NIW]), f64_at(st[ck.T_FW], st[ck.T_NFW]),
         f64_at(st[ck.T_PW], st[ck.T_NPW]), st[ck.T_MODE], ws, f64_at(tb[TT_HOME], np.int64(2)),
         f64_at(tb[TT_SP], tb[TT_NSP]), tb[TT_NDEV], i64_at(tb[TT_CI], tb[TT_NCI]),
         f64_at_c(tb[TT_PAR], ns, np.int64(K.SP_SIZE)), f64_at_c(tb[TT_FAULTS], tb[TT_NFAULT], np.int64(3)),
         f64_at(tb[TT_NOISE], tb[TT_NNOISE]), i64_at(tb[TT_NOISE_OFF], ns),
         f64_at_c(tb[TT_SS], ns, np.int64(K.SS_SIZE)), i64_at(tb[TT_SRC], ns),
         due, f64_at(tb[TT_SV], tb[TT_NSV]))


@nb.njit(cache=True, error_model="numpy")
def tick_stage(t, h, tab, j, ttab):  # pragma: no cover - compiled
    """Tick j (:func:`tick_at`), then the master's RK4 stage 0 at t on the same Data
    (:func:`.constrained_kernels.stage_at` on the table ``tab``): the two calls the
    integrator makes at the first evaluation of tick j + 1, in one."""
    tick_at(j, ttab)
    return ck.stage_at(np.int64(0), t, h, tab)


@nb.njit(cache=True, error_model="numpy")
def read(ci, sens_par, ss, meas):  # pragma: no cover - compiled
    """SensorBank.read: the period's measurements (averaged or the latest)."""
    read_sensors(ci, sens_par, ss, meas)


def signal_names(world: Any) -> list[str]:
    """The tick's signals of ``world`` (a TeleoperatorWorld), in the order of ``sv``."""
    names = list(MASTER_SIGNALS)
    for d in world.slaves.devices:
        names += [f"x_{d.name}", f"v_{d.name}", d.force_signal]
    return names


def unsupported_reason(world: Any, sensors: Sequence[Sensor]) -> str | None:
    """Why :class:`CompiledTicks` does not cover these sensors of ``world`` (None: it does)."""
    cd = world.master.compiled_dynamics
    if cd is None or cd.operator is not world.operator:
        return "the master's compiled integrator with the operator's force is not installed"
    names = signal_names(world)
    for s in sensors:
        if s.signal not in names:
            return f"a sensor on '{s.signal}' (the ticks sample {names})"
    return None


class CompiledTicks:
    """A TeleoperatorWorld's control periods for the sites' loop (module docstring)."""

    def __init__(self, world: Any) -> None:
        self.world = world

    def start(self, bank: SensorBank, sensors: Sequence[Sensor], seed: int, h: float,
              n_sub: int, due: list[list[int]], n_ctrl: int
              ) -> Callable[[FloatArray, float, FloatArray], tuple[FloatArray,
                                                                   dict[str, FloatArray]]] | None:
        """The period's ``advance(y, t, u)`` -> (the state at its end, the measurements), taking
        over ``bank`` after its first sample and read (its noise streams, last values), or None
        when :func:`unsupported_reason` names something."""
        w = self.world
        if unsupported_reason(w, sensors) is not None:
            return None
        cd = w.master.compiled_dynamics
        names = signal_names(w)
        ns = len(sensors)
        n_ticks = len(due)
        src = np.array([names.index(s.signal) for s in sensors], dtype=np.int64)
        par = np.array([(s.noise_std, s.quantization, 1.0 if s.average else 0.0)
                        for s in sensors], dtype=float).reshape(ns, K.SP_SIZE)
        faults = np.array([[float(i), float(t0), float(t1)] for i, s in enumerate(sensors)
                           for t0, t1 in s.faults], dtype=float).reshape(-1, 3)
        due_m = np.zeros((n_ticks, ns), dtype=np.int64)
        for j, which in enumerate(due):
            due_m[j, list(which)] = 1
        per_period = due_m.sum(axis=0)
        noise, noise_off = vector_noise(sensors, [1] * ns, seed, 1 + n_ctrl * per_period)
        ci = np.zeros(K.CI_SIZE, dtype=np.int64)
        ci[K.CI_NSENS] = ns
        ci[K.CI_NFAULT] = faults.shape[0]
        ss = np.zeros((ns, K.SS_SIZE))
        for i, s in enumerate(sensors):  # the bank after its first sample and read
            ss[i, K.SS_LAST] = float(np.asarray(bank._last[i]).reshape(-1)[0])
            ss[i, K.SS_POS] = 1.0 if s.noise_std > 0 else 0.0
        meas = np.zeros(ns)
        sv = np.zeros(len(names))
        labels = [s.label for s in sensors]
        ar = np.arange(1, n_ticks + 1)
        m = 2 * w.nvm
        home = np.ascontiguousarray(w.home, dtype=float)
        sp = np.ascontiguousarray(w.slaves._p, dtype=float)
        tick_t = np.zeros(n_ticks)
        states = np.empty((n_ticks, w.n_state))  # the period's, reused (advance copies its last)
        tt = np.zeros(TT_SIZE, dtype=np.int64)
        tt[TT_STAGE] = cd._tab_addr
        tt[TT_NT] = n_ticks
        tt[TT_NSTATE] = w.n_state
        tt[TT_M] = m
        tt[TT_NDEV] = len(w.slaves.devices)
        tt[TT_NSENS] = ns
        tt[TT_NFAULT] = faults.shape[0]
        for slot, arr in ((TT_T, tick_t), (TT_STATES, states), (TT_HOME, home), (TT_SP, sp),
                          (TT_CI, ci), (TT_PAR, par), (TT_FAULTS, faults), (TT_NOISE, noise),
                          (TT_NOISE_OFF, noise_off), (TT_SS, ss), (TT_SRC, src), (TT_DUE, due_m),
                          (TT_SV, sv)):
            if not arr.flags.c_contiguous:
                raise ValueError("the compiled ticks' arrays must be contiguous")
            tt[slot] = arr.ctypes.data
        tt[TT_NSP], tt[TT_NCI], tt[TT_NNOISE], tt[TT_NSV] = sp.size, ci.size, noise.size, sv.size
        # the arrays the table points into live as long as advance (its closure holds them)
        keep = (tt, tick_t, states, home, sp, ci, par, faults, noise, noise_off, ss, src, due_m,
                sv, cd)
        ticks = (tick_stage, tick_at, int(tt.ctypes.data))
        integrate_ticks = w.integrate_ticks

        def advance(y: FloatArray, t: float, u: FloatArray, _keep: Any = keep
                    ) -> tuple[FloatArray, dict[str, FloatArray]]:
            tick_t[:] = t + h * n_sub * ar  # as the Python loop's tick times
            integrate_ticks(y, t, u, h, n_sub, n_ticks, ticks, states)
            read(ci, par, ss, meas)
            mc = meas.copy()  # the period's own: each label's (1,) a view of it
            return states[-1].copy(), {lb: mc[i:i + 1] for i, lb in enumerate(labels)}

        return advance
