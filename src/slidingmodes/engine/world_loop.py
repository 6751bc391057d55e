"""The compiled sites' loop of the compound worlds (same trajectory as the reference loop).

:func:`slidingmodes.sim.link.simulate_sites` runs the split (or centralized) controllers of a
compound world in Python: some 300 us per control step for the bilateral pair. For the
configurations below the whole loop -- the world's RK4, the sensors, the link with its delay and
losses, and each site's controller (the engine's one step kernel, called by address, on its own
program) -- runs in the kernels of :mod:`.world_kernels`, and :meth:`CompiledWorldLoop.run`
returns the same :class:`~slidingmodes.core.trajectory.Trajectory` (same channels, specs and
meta; values equal to rounding).

Supported (exact types; anything else gives ``None`` from :func:`compile_world_loop`, and
:func:`unsupported_reason` names it):

* world: :class:`~slidingmodes.sim.bilateral_world.CoupledAxesWorld` (axes and geared stages
  with operators and walls: bilateral-1dof, bilateral-delay, multilateral);
* sensors: :class:`~slidingmodes.sim.sensors.Sensor` on ``x_<device>``, ``v_<device>`` and the
  force signals ``F_h<sfx>``, ``F_e<sfx>``, as in the 1-DOF loop (noise, quantization,
  averaging, faults except an interval containing t = 0);
* every site's controller: a discrete
  :class:`~slidingmodes.control.controller.SlidingModeController` on the compound
  :class:`~slidingmodes.plants.models.ConstantInertiaModel` whose parts the engine supports --
  the set of the rigid-body step plus the bilateral couplings
  (:class:`~slidingmodes.manifolds.bilateral.PositionCoupling`,
  :class:`~slidingmodes.manifolds.bilateral.ForceCoupling` on rows over q: :mod:`.couplings`),
  the disturbance observer with a finite bandwidth included; no measured velocity signal;
* the link: any delay (a multiple of T) and loss.

Not covered (the Python sites' loop runs): the x-y teleoperator
(:class:`~slidingmodes.sim.bilateral_world.TeleoperatorWorld`: this loop's kernels have no code
for its five-bar master's constrained dynamics and its operator; the Python sites' loop
integrates the master with the compiled integrator of :mod:`.constrained`, samples the sensors
at each tick with the compiled ticks of :mod:`.teleop_ticks` and steps each site's controller --
the compound ``TeleoperatorModel``, ``HandleTask`` and ``TeleoperatorActuation`` -- with the
compiled step of :mod:`.constrained_step`; the per-period Python left is the loop itself: the
controllers' measurements and channels, the link), the paper's literal force manifold.

Defined differences (as the 1-DOF loop's): the controllers' Python workspaces are not advanced;
FaultWarnings are issued after the run, once per kind and site; if a site's very first step
faults, :meth:`CompiledWorldLoop.run` returns None and the caller runs the reference.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..core.types import FloatArray
from ..errors import FaultWarning
from ..manifolds.bilateral import INTEGRAL_SUFFIX
from ..plants.models import ConstantInertiaModel
from ..sim import link as sim_link
from ..sim.sampling import Timing, control_steps, sensor_schedule
from ..sim.sensors import Sensor, SensorBank
from ..sim.stability import check_integration_step
from . import layout as K
from . import program
from .loop import ProgressFn, presampled_noise
from .reports import Reports, fault_message

if TYPE_CHECKING:  # the world module compiles its rhs with numba: imported when a run is planned
    from ..sim.bilateral_world import CoupledAxesWorld

# the sensor kinds of world_kernels (SK_X, SK_V, SK_FH, SK_FE)
_KINDS = {"x_": 0, "v_": 1, "F_h": 2, "F_e": 3}


class _Unsupported(Exception):
    """Internal: the configuration is outside the compiled world loop (message: why)."""


@dataclass
class _Plan:
    """Everything the kernels need, packed (see :mod:`.world_kernels`)."""

    progs: list[program.Program]
    wi: NDArray[np.int64]
    ci: NDArray[np.int64]
    sens_dev: NDArray[np.int64]
    sens_site: NDArray[np.int64]
    sens_par: FloatArray
    faults: FloatArray
    due: NDArray[np.int64]
    q_idx: NDArray[np.int64]
    sc_idx: NDArray[np.int64]
    sc_int: NDArray[np.int64]
    n_sc: NDArray[np.int64]
    v0: FloatArray
    cmd_site: NDArray[np.int64]
    colmap: NDArray[np.int64]
    lost_col: NDArray[np.int64]
    pairs: list[tuple[int, int]]
    keys: list[str]
    dev_cmd: dict[str, int]
    lost_names: dict[tuple[int, int], str]
    n_ctrl: int
    d: int


def _sensor_tables(world: CoupledAxesWorld, sensors: Sequence[Sensor], owner_site: dict[int, int],
                   ci: NDArray[np.int64]) -> tuple[Any, ...]:
    SensorBank(sensors, 0)  # the reference's validation (distinct names)
    n = len(sensors)
    sens_dev = np.zeros((n, 2), dtype=np.int64)
    sens_site = np.zeros(n, dtype=np.int64)
    sens_par = np.zeros((n, K.SP_SIZE))
    rows: list[list[float]] = []
    for i, s in enumerate(sensors):
        if type(s) is not Sensor:
            raise _Unsupported(f"sensor '{s.label}' is a {type(s).__name__}")
        kind = next((c for p, c in _KINDS.items() if s.signal.startswith(p)), None)
        if kind is None or s.signal.startswith("x_h"):
            raise _Unsupported(f"sensor '{s.label}' reads '{s.signal}' (x_, v_, F_h, F_e "
                               "signals only)")
        dev = world.signal_owner(s.signal)
        sens_dev[i] = (kind, dev)
        sens_site[i] = owner_site[dev]
        sens_par[i] = (s.noise_std, s.quantization, 1.0 if s.average else 0.0)
        for t0, t1 in s.faults:
            if t0 <= 0.0 < t1:
                raise _Unsupported(f"sensor '{s.label}' has a fault interval containing t = 0")
            rows.append([float(i), float(t0), float(t1)])
    ci[K.CI_NSENS] = n
    ci[K.CI_NFAULT] = len(rows)
    return sens_dev, sens_site, sens_par, np.array(rows, dtype=float).reshape(len(rows), 3)


def _programs(world: CoupledAxesWorld, sites: Sequence[sim_link.Site], labels: list[str]
              ) -> tuple[list[program.Program], Any, Any, Any, FloatArray]:
    """Each site's program, its scalar signals (sensor, integral flag) and initial velocity."""
    progs = []
    scal: list[list[tuple[int, int]]] = []
    v0 = np.zeros((len(sites), world.n))
    for si, s in enumerate(sites):
        c = s.controller
        if type(c) is not SlidingModeController:
            raise _Unsupported(f"sites[{s.name}].controller is a {type(c).__name__}")
        if type(c.model) is not ConstantInertiaModel or c.nv != world.n:
            raise _Unsupported(f"sites[{s.name}]: model {type(c.model).__name__} (a compound "
                               "ConstantInertiaModel over the devices needed)")
        if c.velocity_signal is not None or c.position_signal != "q":
            raise _Unsupported(f"sites[{s.name}]: positions other than the world's q")
        why = program.unsupported_reason(c)
        if why:
            raise _Unsupported(f"sites[{s.name}]: {why}")
        prog = program.encode(c)
        if prog.force_signal is not None:
            raise _Unsupported(f"sites[{s.name}]: a manifold reads the force '{prog.force_signal}'")
        row = []
        for name in prog.scalars:
            base = name[: -len(INTEGRAL_SUFFIX)] if name.endswith(INTEGRAL_SUFFIX) else name
            if base not in labels:
                raise _Unsupported(f"sites[{s.name}]: the signal '{base}' is not a sensor")
            row.append((labels.index(base), int(name != base)))
        scal.append(row)
        v0[si] = np.asarray(c.initial_velocity, dtype=float).reshape(world.n)
        progs.append(prog)
    m = max(1, max(len(r) for r in scal))
    sc_idx = np.zeros((len(sites), m), dtype=np.int64)
    sc_int = np.zeros((len(sites), m), dtype=np.int64)
    for si, r in enumerate(scal):
        for j, (i, f) in enumerate(r):
            sc_idx[si, j], sc_int[si, j] = i, f
    return progs, sc_idx, sc_int, np.array([len(r) for r in scal], dtype=np.int64), v0


def _columns(world: CoupledAxesWorld, sites: Sequence[sim_link.Site],
             progs: list[program.Program], owner_site: dict[int, int], pairs: list[tuple[int, int]]
             ) -> tuple[list[str], NDArray[np.int64], NDArray[np.int64], dict[str, int],
                        dict[tuple[int, int], str]]:
    """The recorded channel keys in the reference's order and each site channel's column."""
    multi = len(sites) > 1
    lost_names = {(a, b): f"lost_{sites[a].name}_{sites[b].name}" for a, b in pairs}
    cmd_names = sites[0].controller.command_names(world.n_u)
    dev_cmd = {cmd_names[c]: owner_site[i] for i in range(world.n_devices)
               for c in world.command_indices(i)}
    channels: dict[str, float] = {nm: -1.0 for nm in lost_names.values()} if multi else {}
    for si, (s, prog) in enumerate(zip(sites, progs)):
        sim_link.merge_site_channels(channels, {k: float(si * 100000 + c)
                                                for c, k in enumerate(prog.keys)},
                                     si, s.name, multi, dev_cmd)
    keys = list(channels)
    colmap = np.full((len(sites), max(len(p.keys) for p in progs)), -1, dtype=np.int64)
    for col, key in enumerate(keys):
        code = int(channels[key])
        if code >= 0:
            colmap[code // 100000, code % 100000] = col
    lost_col = np.array([keys.index(lost_names[p]) for p in pairs] if multi else [0],
                        dtype=np.int64)
    return keys, colmap, lost_col, dev_cmd, lost_names


def _plan(world: Any, sites: Sequence[sim_link.Site], sensors: Sequence[Sensor], timing: Timing,
          link: sim_link.Link) -> _Plan:
    """Check the configuration and pack it; raises _Unsupported with the reason."""
    from ..sim.bilateral_world import CoupledAxesWorld, TeleoperatorWorld

    if type(world) is TeleoperatorWorld:
        why = "; ".join(f"sites[{st.name}]: {r}" for st in sites
                        if (r := program.unsupported_reason(st.controller)))
        raise _Unsupported(
            "the world is a TeleoperatorWorld: the Python sites' loop runs it, its five-bar "
            "master integrated compiled (engine.constrained), its sensor ticks compiled "
            "(engine.teleop_ticks), each site's controller stepped compiled "
            "(engine.constrained_step); the compiled world loop has no kernels for the "
            "five-bar's constrained dynamics and the operator"
            + (f" ({why})" if why else ""))
    if type(world) is not CoupledAxesWorld:
        raise _Unsupported(f"the world is a {type(world).__name__} (a CoupledAxesWorld needed)")
    Tc = timing.control_period
    owner_site = sim_link.site_owners(world, sites, sensors, Tc)
    d = link.delay_steps(Tc)
    n_sub, due_lists = sensor_schedule(sensors, timing)
    check_integration_step(world, Tc, timing.integration_step)
    n_ctrl = control_steps(timing)
    ci = np.zeros(K.CI_SIZE, dtype=np.int64)
    sens_dev, sens_site, sens_par, faults = _sensor_tables(world, sensors, owner_site, ci)
    labels = [s.label for s in sensors]
    q_idx = np.array([labels.index(lb) for lb in world.position_labels()], dtype=np.int64)
    progs, sc_idx, sc_int, n_sc, v0 = _programs(world, sites, labels)
    due = np.zeros((len(due_lists), len(sensors)), dtype=np.int64)
    for j, which in enumerate(due_lists):
        due[j, which] = 1
    ci[K.CI_NTICKS] = len(due_lists)
    ci[K.CI_NSUB] = n_sub
    multi = len(sites) > 1
    pairs = [(a, b) for a in range(len(sites)) for b in range(len(sites)) if a != b]
    keys, colmap, lost_col, dev_cmd, lost_names = _columns(world, sites, progs, owner_site, pairs)
    cmd_site = np.zeros(world.n_u, dtype=np.int64)
    for i in range(world.n_devices):
        for c in world.command_indices(i):
            cmd_site[c] = owner_site[i]
    wi = np.zeros(6, dtype=np.int64)
    wi[:] = (world.n, len(sites), int(multi), d, len(pairs) if multi else 0, world.n)
    return _Plan(progs=progs, wi=wi, ci=ci, sens_dev=sens_dev, sens_site=sens_site,
                 sens_par=sens_par, faults=faults, due=due, q_idx=q_idx, sc_idx=sc_idx,
                 sc_int=sc_int, n_sc=n_sc, v0=v0, cmd_site=cmd_site, colmap=colmap,
                 lost_col=lost_col, pairs=pairs, keys=keys, dev_cmd=dev_cmd,
                 lost_names=lost_names, n_ctrl=n_ctrl, d=d)


def unsupported_reason(world: Any, sites: Sequence[sim_link.Site], sensors: Sequence[Sensor],
                       timing: Timing, *, link: sim_link.Link | None = None) -> str | None:
    """Why the compiled world loop does not cover this configuration (None: it does)."""
    try:
        _plan(world, sites, sensors, timing, link or sim_link.Link())
    except _Unsupported as exc:
        return str(exc)
    return None


def compile_world_loop(world: Any, sites: Sequence[sim_link.Site], sensors: Sequence[Sensor],
                       timing: Timing, *, link: sim_link.Link | None = None, seed: int = 0,
                       tau_init: Any = None) -> CompiledWorldLoop | None:
    """The compiled sites' loop, or None when not supported (arguments as for
    :func:`~slidingmodes.sim.link.simulate_sites`; invalid input raises its ParameterError)."""
    lk = link or sim_link.Link()
    try:
        plan = _plan(world, sites, sensors, timing, lk)
    except _Unsupported:
        return None
    return CompiledWorldLoop(plan, world, sites, sensors, timing, lk, seed, tau_init)


class CompiledWorldLoop:
    """A sites' loop packed for the kernels; :meth:`run` simulates it (module docstring)."""

    def __init__(self, plan: _Plan, world: CoupledAxesWorld, sites: Sequence[sim_link.Site],
                 sensors: Sequence[Sensor], timing: Timing, link: sim_link.Link, seed: int,
                 tau_init: Any) -> None:
        self._plan = plan
        self.world = world
        self.sites = list(sites)
        self.sensors = list(sensors)
        self.timing = timing
        self.link = link
        self.seed = int(seed)
        self.tau_init = tau_init

    @property
    def n_steps(self) -> int:
        """Number of control steps of a run."""
        return self._plan.n_ctrl

    def _programs(self) -> tuple[list[program.Program], NDArray[np.int64], FloatArray,
                                 NDArray[np.int64]]:
        """This run's programs (state as after the reference's reset: tau_{-1} = tau_init,
        u_{-1} its command) end to end, and each one's [iw, iw end, fw, fw end]."""
        from . import parts

        progs = [p.copy() for p in self._plan.progs]
        n = self.world.n
        tau0 = np.zeros(n) if self.tau_init is None else np.asarray(self.tau_init, dtype=float)
        for prog, s in zip(progs, self.sites):
            iw, fw = prog.iw, prog.fw
            fw[iw[K.H_F_TAU_PREV]:iw[K.H_F_TAU_PREV] + n] = tau0
            u0 = np.asarray(s.controller.actuation.command(tau0), dtype=float)
            fw[iw[K.H_F_U_PREV]:iw[K.H_F_U_PREV] + u0.size] = u0
            iw[K.H_FIRST] = 1
            parts.bind_parts(iw)
        iw_all = np.concatenate([p.iw for p in progs])
        fw_all = np.concatenate([p.fw for p in progs])
        off = np.zeros((len(progs), 4), dtype=np.int64)
        a = b = 0
        for r, p in enumerate(progs):
            off[r] = (a, a + p.iw.size, b, b + p.fw.size)
            p.iw = iw_all[a:a + p.iw.size]  # views: Python's reports read the run's state
            p.fw = fw_all[b:b + p.fw.size]
            a += p.iw.size
            b += p.fw.size
        return progs, iw_all, fw_all, off

    def _link_state(self, meas: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The integral ring (d + 1 rows), each channel's FIFO of d packets and its last packet,
        all starting as the t = 0 measurement with zero integrals (simulate_sites)."""
        p = self._plan
        n_s = meas.size
        npairs = max(1, len(p.pairs))
        ring = np.zeros((p.d + 1, n_s))
        fifo = np.zeros((npairs, max(1, p.d), 2, n_s))
        fifo[:, :, 0, :] = meas
        last = np.zeros((npairs, 2, n_s))
        last[:, 0, :] = meas
        return ring, fifo, last

    def run(self, progress: ProgressFn | None = None,
            meta: dict[str, Any] | None = None) -> Trajectory | None:
        """Simulate: the Trajectory of :func:`~slidingmodes.sim.link.simulate_sites` (None when a
        site's very first step faulted: run the reference instead)."""
        from . import kernels, parts, precompile
        from . import world_kernels as W

        p = self._plan
        # the sites' blocks compile in a helper process while this one compiles the step kernel
        blocks = ["part:" + name for pr in p.progs for name in parts.blocks_bound(pr.iw)]
        helper = precompile.start(["step", *blocks], here=["step"])
        kernels.step_address()
        helper.compile_others(blocks)
        helper.wait()
        progs, iw_all, fw_all, off = self._programs()
        n_ctrl, n_s, n_sites = p.n_ctrl, len(self.sensors), len(self.sites)
        y = np.array(self.world.initial_state(), dtype=float)
        ss = np.zeros((n_s, K.SS_SIZE))
        meas = np.empty(n_s)
        noise, noise_off = presampled_noise(self.sensors, self.seed, n_ctrl,
                                            p.due.sum(axis=0).astype(np.int64))
        wp = np.ascontiguousarray(self.world.kernel_params(), dtype=float)
        W.world_init(p.ci, p.sens_dev, p.sens_par, p.faults, noise, noise_off, wp, y, ss, meas)
        ring, fifo, last = self._link_state(meas)
        npairs = max(1, len(p.pairs))
        loss = float(self.link.loss) if n_sites > 1 else 0.0
        draws = (np.random.default_rng([int(self.link.seed), 104729]).random((n_ctrl, npairs))
                 if loss > 0 else np.ones((1, npairs)))
        pair_src = np.array([a for a, _ in p.pairs] or [0], dtype=np.int64)
        pair_dst = np.array([b for _, b in p.pairs] or [0], dtype=np.int64)
        nchm = p.colmap.shape[1]
        ss_site = np.zeros((n_sites, W.SS_SIZE_SITE))
        ss_site[:, W.SS_FAULT1_T:W.SS_FAULT2_T + 1] = np.nan
        T, Y = np.empty(n_ctrl), np.empty((n_ctrl, y.size))
        C = np.full((n_ctrl, len(p.keys)), np.nan)
        MEAS = np.empty((n_ctrl, n_s))
        work = [np.zeros(2 * n_s), np.zeros(npairs), np.zeros((n_sites, n_s)), np.zeros((n_sites, n_s)),
                np.zeros((n_sites, self.world.n)), np.full((n_sites, nchm), np.nan),
                np.full((n_sites, nchm), np.nan), np.zeros(self.world.n), np.zeros(self.world.n),
                np.zeros(2 * max(1, p.sc_idx.shape[1]))]
        integ, lost, vval, vint, q_prev, row, last_row, q, v, F = work
        integ[n_s:] = np.where(np.isfinite(meas), meas, 0.0)  # the integrals' held samples
        u = np.zeros(self.world.n_u)
        out = np.empty((int(p.ci[K.CI_NTICKS]), y.size))
        lst = np.zeros(W.L_SIZE)
        step = kernels.step_address()
        reports = [Reports(s.controller, pr.iw, pr.task_names) for s, pr in zip(self.sites, progs)]
        Tc, h = self.timing.control_period, self.timing.integration_step
        chunk = n_ctrl if progress is None else max(1, n_ctrl // 200)
        k, resume = 0, -1
        while k < n_ctrl:
            k1 = min(n_ctrl, k + chunk)
            status = W.world_run(
                k, k1, resume, Tc, h, p.wi, p.ci, p.sens_dev, p.sens_site, p.sens_par, p.faults,
                noise, noise_off, p.due, wp, iw_all, fw_all, off, p.q_idx, p.sc_idx, p.sc_int,
                p.n_sc, p.v0, p.cmd_site, p.colmap, p.lost_col, pair_src, pair_dst, draws, loss,
                y, u, out, ss, meas, integ, ring, fifo, last, lost, vval, vint, q_prev, ss_site,
                row, last_row, q, v, F, lst, T, Y, C, MEAS, step)
            if status == K.LOOP_FAULT_AT_FIRST_STEP:
                return None
            resume = -1
            if status == K.LOOP_STOPPED:  # a site's step returned a code Python handles
                k, si, code = int(lst[W.L_STOP_K]), int(lst[W.L_STOP_SITE]), int(lst[W.L_CODE])
                pr = progs[si]
                if code != K.RANK_CHANGED:
                    reports[si].raise_task_error(code, pr.iw, pr.fw)
                reports[si].rank(pr.iw, pr.fw, stacklevel=3)
                kernels.commit_kernel(k * Tc, pr.iw, pr.fw)
                resume = si
                continue
            k = k1
            if progress is not None:
                progress(k / n_ctrl)
        self._warn(ss_site)
        return self._trajectory(T, Y, C, MEAS, meta)

    def _trajectory(self, T: FloatArray, Y: FloatArray, C: FloatArray, MEAS: FloatArray,
                    meta: dict[str, Any] | None) -> Trajectory:
        p = self._plan
        labels = [s.label for s in self.sensors]
        multi = len(self.sites) > 1
        recorded = dict(zip(p.keys, C.T))
        return Trajectory(
            sim_link.trajectory_channels(self.world, T, Y, labels, MEAS, recorded),
            sim_link.site_specs(self.world, self.sites, self.sensors, multi, p.dev_cmd,
                                p.lost_names),
            sim_link.site_meta(meta, self.timing, p.n_ctrl, self.seed, self.link, self.sites))

    @staticmethod
    def _warn(ss_site: FloatArray) -> None:
        """Each site's FaultWarnings (once per kind), in the order they first occurred."""
        from . import world_kernels as W

        found = sorted((float(r[slot]), kind) for r in ss_site
                       for slot, kind in ((W.SS_FAULT1_T, 1), (W.SS_FAULT2_T, 2))
                       if not math.isnan(float(r[slot])))
        for t, kind in found:
            warnings.warn(fault_message(kind, t), FaultWarning, stacklevel=3)
