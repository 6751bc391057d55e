"""The compiled 1-DOF closed loop (same trajectory as the reference loop).

:func:`~slidingmodes.sim.simulate.simulate` runs a generic Python loop around the generic
controller: about 60 us per control step. For the 1-DOF configurations below the whole closed
loop -- plant RK4 substeps, sensors, and the engine's one controller-step kernel (the same as the
rigid-body step's, on a constant-inertia model) -- runs in the numba kernels of
:mod:`.loop_kernels` instead, and :meth:`CompiledLoop.run` returns the same
:class:`~slidingmodes.core.trajectory.Trajectory` (same channels, specs and meta; the values
agree to rounding, in practice bit for bit, because every operation is done in the reference's
order).

Supported (recognized by the exact type of each constant object; anything else, including a
subclass, gives ``None`` from :func:`compile_loop` and the caller uses the Python loop):

* world: :class:`~slidingmodes.sim.world.OneDofWorld` with a compiled plant
  (:class:`~slidingmodes.plants.piezo.PiezoStack`, or :class:`~slidingmodes.plants.axis.Axis1D`
  without a Python ``n``), with or without its
  :class:`~slidingmodes.environment.contact.UnilateralSpring`;
* sensors: :class:`~slidingmodes.sim.sensors.Sensor` on the scalar signals x, v, F_e (and u_p,
  h of the PZT), any period dividing the control period, noise (the same generator streams
  ``default_rng([seed, i])`` and draw order as :class:`~slidingmodes.sim.sensors.SensorBank`),
  quantization, averaging, fault intervals (except one containing t = 0);
* controller: a discrete :class:`~slidingmodes.control.controller.SlidingModeController` on a
  1-DOF :class:`~slidingmodes.plants.models.ConstantInertiaModel` (no known force or a
  ``LinearForce``) whose parts the engine supports -- the same set as the rigid-body step
  (:mod:`.step`), the force-limited and the interaction manifolds included (an interaction
  manifold reads a 3-D force, which the scalar signals of a OneDofWorld do not give);
* record "control" and "integration".

Defined differences: the compiled run does not advance the controller's Python workspace
(``controller.workspace`` is left as it was), and its FaultWarnings are issued after the run,
once per kind, with the time of the first occurrence. If the very first control step faults
(the reference then records only the ``fault`` channel), :meth:`CompiledLoop.run` returns None
and the caller runs the reference.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..core.types import FloatArray
from ..errors import FaultWarning, SlidingModesError
from ..plants.models import ConstantInertiaModel
from ..plants.piezo import PiezoStack
from ..sim.sensors import Sensor, SensorBank
from ..sim.simulate import assemble_trajectory, check_run
from ..sim.world import OneDofWorld, World
from . import layout as K
from . import program
from .reports import Reports, fault_message

ProgressFn = Callable[[float], None]

#: the fewest control steps of one call of the loop kernel when progress is reported (a chunk
#: takes ~10 ms; the interrupt of Ctrl-C is seen between chunks)
MIN_CHUNK = 20000

_SIGNALS = {"x": K.SIG_X, "v": K.SIG_V, "F_e": K.SIG_FE}
_PZT_SIGNALS = {"u_p": K.SIG_UP, "h": K.SIG_H}


class _Unsupported(Exception):
    """Internal: the configuration is outside the compiled loop (message: why)."""


@dataclass
class _Plan:
    """Everything the kernels need, packed (layouts in :mod:`.layout`)."""

    ci: NDArray[np.int64]
    cp: FloatArray
    prog: program.Program
    sens_sig: NDArray[np.int64]
    sens_par: FloatArray
    faults: FloatArray
    due: NDArray[np.int64]
    samples_per_period: NDArray[np.int64]
    rhs_p: FloatArray
    keys: list[str]
    n_ctrl: int


def _world(world: World, ci: NDArray[np.int64], cp: FloatArray) -> tuple[dict[str, int], FloatArray]:
    """The plant's compiled rhs and the contact; the signals a sensor may read."""
    if type(world) is not OneDofWorld:
        raise _Unsupported(f"the world is a {type(world).__name__} (a OneDofWorld needed)")
    kernel = world.compiled_kernel()
    if kernel is None:
        raise _Unsupported("the plant is not compiled (an Axis1D with a Python n(x, v, t))")
    rhs_kind, rhs_p = kernel
    ci[K.CI_RHS] = rhs_kind
    signals = dict(_SIGNALS)
    if isinstance(world.plant, PiezoStack):
        signals.update(_PZT_SIGNALS)
    contact = world.contact
    if contact is not None:
        ci[K.CI_CONTACT] = 1
        cp[K.CP_XE] = contact.x_e
        cp[K.CP_KE] = contact.k_e
        cp[K.CP_CE] = contact.c_e
        cp[K.CP_TON] = contact.t_on
    return signals, np.ascontiguousarray(rhs_p, dtype=float)


def _sensors(sensors: Sequence[Sensor], signals: dict[str, int], ci: NDArray[np.int64]
             ) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
    """The sensor tables and the fault intervals."""
    SensorBank(sensors, 0)  # the reference's validation (distinct names)
    sens_sig = np.zeros(len(sensors), dtype=np.int64)
    sens_par = np.zeros((len(sensors), K.SP_SIZE))
    fault_rows: list[list[float]] = []
    for i, s in enumerate(sensors):
        if type(s) is not Sensor:
            raise _Unsupported(f"sensor '{s.label}' is a {type(s).__name__}")
        if s.signal not in signals:
            raise _Unsupported(f"sensor '{s.label}' reads '{s.signal}' (not one of {sorted(signals)})")
        sens_sig[i] = signals[s.signal]
        sens_par[i] = (s.noise_std, s.quantization, 1.0 if s.average else 0.0)
        for t0, t1 in s.faults:
            if t0 <= 0.0 < t1:
                raise _Unsupported(f"sensor '{s.label}' has a fault interval containing t = 0")
            fault_rows.append([float(i), float(t0), float(t1)])
    ci[K.CI_NSENS] = len(sensors)
    ci[K.CI_NFAULT] = len(fault_rows)
    return sens_sig, sens_par, np.array(fault_rows, dtype=float).reshape(len(fault_rows), 3)


def _controller(controller: SlidingModeController, world: World, labels: list[str],
                ci: NDArray[np.int64], cp: FloatArray, tau_init: ArrayLike | None
                ) -> program.Program:
    """The controller's program (run state: tau_{-1} and u_{-1}) and its signals' sensors."""
    if type(controller) is not SlidingModeController:
        raise _Unsupported(f"the controller is a {type(controller).__name__}")
    model = controller.model
    if type(model) is not ConstantInertiaModel or model.nv != 1 or world.n_u != 1:
        raise _Unsupported(f"the model is a {type(model).__name__} (a 1-DOF ConstantInertiaModel "
                           "needed)")
    why = program.unsupported_reason(controller)
    if why:
        raise _Unsupported(why)

    def index_of(name: str | None, what: str) -> int:
        if name not in labels:
            raise _Unsupported(f"{what} '{name}' is not a sensor (sensors: {labels})")
        return labels.index(name)

    prog = program.encode(controller)
    if prog.force_signal is not None and prog.force_size != 1:
        raise _Unsupported(f"a manifold reads the {prog.force_size}-D force '{prog.force_signal}' "
                           "(the signals of a OneDofWorld are scalar)")
    ci[K.CI_POS] = index_of(controller.position_signal, "position_signal")
    vel = controller.velocity_signal
    ci[K.CI_VEL] = -1 if vel is None else index_of(vel, "velocity_signal")
    ci[K.CI_FORCE] = (-1 if prog.force_signal is None
                      else index_of(prog.force_signal, "force_signal"))
    v0 = np.asarray(controller.initial_velocity, dtype=float)
    cp[K.CP_V0] = float(v0.reshape(-1)[0])
    tau0 = np.zeros(1) if tau_init is None else np.asarray(tau_init, dtype=float)
    if tau0.size != 1:
        raise _Unsupported(f"tau_init has {tau0.size} components (1 needed)")
    iw, fw = prog.iw, prog.fw
    fw[iw[K.H_F_TAU_PREV]] = float(tau0.reshape(-1)[0])
    fw[iw[K.H_F_U_PREV]] = float(np.asarray(controller.actuation.command(tau0.reshape(1)))[0])
    iw[K.H_FIRST] = 1
    return prog


def _plan(world: World, controller: SlidingModeController, sensors: Sequence[Sensor],
          timing: Any, record: str, tau_init: ArrayLike | None) -> _Plan:
    """Check the configuration and pack it; raises _Unsupported with the reason."""
    n_ctrl, n_sub, due_lists = check_run(controller, sensors, timing, record)
    ci = np.zeros(K.CI_SIZE, dtype=np.int64)
    cp = np.zeros(K.CP_SIZE)
    signals, rhs_p = _world(world, ci, cp)
    sens_sig, sens_par, faults = _sensors(sensors, signals, ci)
    due = np.zeros((len(due_lists), len(sensors)), dtype=np.int64)
    for j, which in enumerate(due_lists):
        due[j, which] = 1
    ci[K.CI_NTICKS] = len(due_lists)
    ci[K.CI_NSUB] = n_sub
    ci[K.CI_FINE] = 1 if record == "integration" else 0
    cp[K.CP_TC] = timing.control_period
    cp[K.CP_H] = timing.integration_step
    prog = _controller(controller, world, [s.label for s in sensors], ci, cp, tau_init)
    # every documented channel: the step's, then those it never writes (NaN, as the reference)
    keys = list(prog.keys)
    keys += [c for c in controller.channel_specs(world.n_u) if c not in prog.keys]
    return _Plan(ci=ci, cp=cp, prog=prog, sens_sig=sens_sig, sens_par=sens_par, faults=faults,
                 due=due, samples_per_period=due.sum(axis=0).astype(np.int64), rhs_p=rhs_p,
                 keys=keys, n_ctrl=n_ctrl)


def unsupported_reason(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Any,
    *,
    record: str = "control",
    tau_init: ArrayLike | None = None,
) -> str | None:
    """Why the compiled loop does not cover this configuration (None: it does)."""
    try:
        _plan(world, controller, sensors, timing, record, tau_init)
    except _Unsupported as exc:
        return str(exc)
    return None


def compile_loop(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Any,
    *,
    record: str = "control",
    tau_init: ArrayLike | None = None,
    seed: int = 0,
) -> CompiledLoop | None:
    """The compiled closed loop for this configuration, or None when it is not supported.

    Arguments as for :func:`~slidingmodes.sim.simulate.simulate`. Invalid input (a period that
    does not divide, duplicate sensor names ...) raises the reference's ParameterError.
    """
    try:
        plan = _plan(world, controller, sensors, timing, record, tau_init)
    except _Unsupported:
        return None
    return CompiledLoop(plan, world, controller, sensors, timing, record, seed)


def _kernels(plan: _Plan) -> list[str]:
    """The kernels a run of this plan uses (:mod:`.precompile`'s names)."""
    from . import parts

    blocks = ["part:" + name for name in parts.blocks_bound(plan.prog.iw)]
    return ["loop", "loop_init", "step", *blocks]


#: what a run compiles itself while the first run's helper compiles the rest (:mod:`.precompile`)
_HERE = ["step"]


def start_compiling(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Any,
    *,
    record: str = "control",
    tau_init: ArrayLike | None = None,
) -> bool:
    """Start the first run's helper process for this loop's kernels now, before the run gets
    to them (:func:`.precompile.start_early`: the command line calls it before the design check,
    whose seconds then overlap the helper's compile); the run waits for it. Nothing happens when
    the configuration is not the compiled loop's or its kernels are cached. Returns whether the
    configuration is the compiled loop's."""
    from . import precompile

    try:
        plan = _plan(world, controller, sensors, timing, record, tau_init)
    except (_Unsupported, SlidingModesError):
        return False
    precompile.start_early(_kernels(plan), here=_HERE)
    return True


def presampled_noise(sensors: Sequence[Sensor], seed: int, n_ctrl: int,
                     samples_per_period: NDArray[np.int64]) -> tuple[FloatArray, NDArray[np.int64]]:
    """Every noise value each sensor will draw, from SensorBank's streams
    ``default_rng([seed, i])`` in its order: one sample at t = 0, then ``samples_per_period[i]``
    per control period; returns the values and each sensor's first offset. (numpy's Generator
    gives the same numbers in one call as in the bank's 4096-blocks: it keeps no buffered normal
    between calls.) Each stream is drawn in place into its slice of the one array (no
    concatenation: a Monte Carlo seed's two streams are 2 x 628 319 values)."""
    off = np.zeros(len(sensors), dtype=np.int64)
    counts = [1 + n_ctrl * int(samples_per_period[i]) if s.noise_std > 0 else 0
              for i, s in enumerate(sensors)]
    noise = np.empty(sum(counts))
    o = 0
    for i, n in enumerate(counts):
        off[i] = o
        if n:
            np.random.default_rng([seed, i]).standard_normal(out=noise[o:o + n])
            o += n
    return noise, off


class CompiledLoop:
    """A closed loop packed for the kernels; :meth:`run` simulates it (see module docstring)."""

    def __init__(self, plan: _Plan, world: World, controller: SlidingModeController,
                 sensors: Sequence[Sensor], timing: Any, record: str, seed: int) -> None:
        self._plan = plan
        self.world = world
        self.controller = controller
        self.sensors = list(sensors)
        self.timing = timing
        self.record = record
        self.seed = int(seed)
        self._reports = Reports(controller, plan.prog.iw, plan.prog.task_names)

    @property
    def n_steps(self) -> int:
        """Number of control steps of a run."""
        return self._plan.n_ctrl

    def _noise(self) -> tuple[FloatArray, NDArray[np.int64]]:
        p = self._plan
        return presampled_noise(self.sensors, self.seed, p.n_ctrl, p.samples_per_period)

    def run(self, progress: ProgressFn | None = None,
            meta: dict[str, Any] | None = None) -> Trajectory | None:
        """Simulate the loop: the same Trajectory as :func:`~slidingmodes.sim.simulate.simulate`
        (None when the very first control step faulted: run the reference instead).

        Args:
            progress: called with the fraction done, about 200 times per run (at most once
                per :data:`MIN_CHUNK` control steps).
            meta: extra metadata for the trajectory.
        """
        from . import kernels, loop_kernels, parts, precompile

        p = self._plan
        # the loop's kernels compile in a helper process while this one compiles the step
        # kernel and the blocks (each is called by address: none contains another); a helper
        # started before the run for them (start_compiling) is waited for instead
        tasks = _kernels(p)
        helper = precompile.start(tasks, here=_HERE)
        step = kernels.step_address()
        helper.compile_others([t for t in tasks if t not in ("loop", "step")])
        helper.wait()  # then the helper's kernels load from the cache
        prog = p.prog.copy()  # this run's state
        n_ctrl = p.n_ctrl
        n_sens = len(self.sensors)
        per_ctrl = int(p.ci[K.CI_NTICKS] * p.ci[K.CI_NSUB])
        n_rows = 1 + n_ctrl * per_ctrl if self.record == "integration" else n_ctrl
        y = np.array(self.world.initial_state(), dtype=float)
        T = np.empty(n_rows)
        Y = np.empty((n_rows, y.size))
        nch = len(prog.keys)
        # channel-major (a channel's samples contiguous: the trajectory's channels are its rows,
        # no copies); the kernel writes every step's first nch channels, the others stay NaN
        C = np.empty((len(p.keys), n_ctrl))
        C[nch:] = np.nan
        MEAS = np.empty((n_sens, n_ctrl))
        st = np.zeros(K.S_SIZE)
        ss = np.zeros((n_sens, K.SS_SIZE))
        meas = np.empty(n_sens)
        row = np.empty(nch)
        last_row = np.full(nch, np.nan)
        work = np.empty((6, y.size))  # RK4 stages (5 rows) and the held command
        q, v, F = np.zeros(1), np.zeros(1), np.zeros(1)
        noise, noise_off = self._noise()
        loop_kernels.loop_init(p.ci, p.cp, p.sens_sig, p.sens_par, p.faults, noise, noise_off, y,
                               st, ss, meas, T, Y)
        parts.bind_parts(prog.iw)
        # about 200 reports, but chunks of at least MIN_CHUNK steps (~10 ms): each call of the
        # kernel from Python dispatches its 29 arguments
        chunk = n_ctrl if progress is None else max(MIN_CHUNK, n_ctrl // 200)
        k, resume = 0, 0
        while k < n_ctrl:
            k1 = min(n_ctrl, k + chunk)
            status = loop_kernels.loop_run(
                k, k1, resume, p.ci, p.cp, prog.iw, prog.fw, p.sens_sig, p.sens_par, p.faults,
                noise, noise_off, p.due, p.rhs_p, y, st, ss, meas, row, last_row, work, T, Y, C,
                MEAS, q, v, F, step,
            )
            if status == K.LOOP_FAULT_AT_FIRST_STEP:
                return None
            resume = 0
            if status == K.LOOP_STOPPED:  # the step returned a code Python handles
                k = int(st[K.S_STOP_K])
                code = int(st[K.S_CODE])
                if code != K.RANK_CHANGED:
                    self._reports.raise_task_error(code, prog.iw, prog.fw)
                self._reports.rank(prog.iw, prog.fw, stacklevel=3)
                kernels.commit_kernel(k * float(p.cp[K.CP_TC]), prog.iw, prog.fw)
                resume = 1
                continue
            k = k1
            if progress is not None:
                progress(k / n_ctrl)
        self._warn(st)
        meas_buf = {s.label: MEAS[i : i + 1] for i, s in enumerate(self.sensors)}
        return assemble_trajectory(
            self.world, self.controller, self.sensors, self.timing, T, Y, C,
            p.keys, meas_buf, seed=self.seed, record=self.record, meta=meta, channel_major=True,
        )

    @staticmethod
    def _warn(st: FloatArray) -> None:
        """The controller's FaultWarnings (once per kind), in the order they first occurred."""
        found = [(float(st[slot]), kind) for slot, kind in ((K.S_FAULT1_T, 1), (K.S_FAULT2_T, 2))
                 if not math.isnan(float(st[slot]))]
        for t, kind in sorted(found):
            warnings.warn(fault_message(kind, t), FaultWarning, stacklevel=3)
