"""The Panda worlds' closed loop compiled: Pinocchio once per evaluation, the rest in numba.

:func:`slidingmodes.sim.simulate.simulate` steps a
:class:`~slidingmodes.sim.multibody_world.MultibodyWorld` (the definition: every right-hand side
Pinocchio's ``aba`` after ``computeFrameJacobian`` for the table contact and the push, RK4 in
NumPy) with the sensors of :class:`~slidingmodes.sim.sensors.SensorBank` and the controller's
step in Python around the compiled step kernel. :class:`CompiledMultibodyLoop` runs the same
loop as a short Python driver around compiled calls:

* per evaluation of the right-hand side, ``pin.computeAllTerms`` on the loop's own Data at the
  stage point (views of the workspace), then :func:`.multibody_kernels.stage` (the frame block
  on that Data in place, the contact and push forces, q'' = M^-1 (tau - nle) and the RK4 stage);
* per sensor tick, :func:`.multibody_kernels.sample` (the world's signals, the sensors' noise,
  quantization, faults and averaging; at the end of the period the measurement and the
  controller's q, v, F), after one ``computeAllTerms`` at the state when a sensor reads the
  contact frame (F_e, p_ee, F_n, F_push);
* per control step, the controller's Pinocchio calls on its model's Data
  (:attr:`.step.FastStep.pinocchio_calls`), then
  :func:`.multibody_kernels.control`: the engine's step kernel called by address
  (:func:`.memory.call_step`, the program of the run's :class:`~.step.FastStep`), the fault
  hold and the records.

The trajectory is :func:`~slidingmodes.sim.simulate.assemble_trajectory`'s (the world's own
``signals`` on the recorded states), so channels, specs and meta are the Python loop's; the
values agree to rounding (Cholesky of Pinocchio's M instead of ABA, the frame block instead of
``computeFrameJacobian``: tests/test_engine_multibody.py). Defined differences, as the 1-DOF
loop's: the controller's Python workspace is not advanced, FaultWarnings are issued after the
run (once per kind), and a run whose very first step faults returns None (the caller runs the
Python loop).

Not covered (:func:`unsupported_reason` names it; the Python loop runs): another world (the
MuJoCo backend's world steps MuJoCo from Python; the five-bar worlds have :mod:`.constrained`),
``record="integration"``, sensors other than :class:`~slidingmodes.sim.sensors.Sensor` or on
other signals, a fault interval containing t = 0, a controller the compiled step does not
support or whose engine is ``"reference"``, a controller without a measured velocity.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..core.types import FloatArray, Measurement
from ..errors import FaultWarning, ModelError
from ..plants.rigid_body import load_pinocchio
from ..sim import simulate as sim
from ..sim.multibody_world import MultibodyWorld
from ..sim.sampling import Timing, control_steps, sensor_schedule
from ..sim.sensors import Sensor, SensorBank
from . import layout as K
from .reports import Reports, fault_message

ProgressFn = Callable[[float], None]
#: the noise blocks of SensorBank._draw (a block's tail shorter than a sample is skipped)
NOISE_BLOCK = 4096


def signal_sizes(nv: int) -> dict[str, tuple[int, int]]:
    """(offset in the kernels' signal vector, size) of each signal of ``MultibodyWorld.sample``."""
    from . import multibody_kernels as MK

    b = 2 * nv
    return {"q": (0, nv), "v": (nv, nv), "F_e": (b + MK.SIG_FE, 3), "p_ee": (b + MK.SIG_P, 3),
            "F_n": (b + MK.SIG_FN, 1), "F_push": (b + MK.SIG_FP, 3)}


def unsupported_reason(world: Any, controller: Any, sensors: Sequence[Sensor], timing: Timing,
                       *, record: str = "control", tau_init: Any = None) -> str | None:
    """Why the compiled multibody loop does not cover this run (None: it does)."""
    from . import step

    if type(world) is not MultibodyWorld:
        name = type(world).__name__
        if "Mujoco" in name or "MuJoCo" in name:
            return (f"the world is a {name}: the MuJoCo backend steps MuJoCo from Python (the "
                    "compiled multibody loop covers the analytic MultibodyWorld)")
        return f"the world is a {name} (a MultibodyWorld needed)"
    if record != "control":
        return f"record={record!r} (the compiled multibody loop records the control instants)"
    if type(controller) is not SlidingModeController:
        return f"the controller is a {type(controller).__name__}"
    if controller.engine == "reference":
        return "the controller's engine is 'reference'"
    why = step.unsupported_reason(controller)
    if why is not None:
        return why
    if tau_init is not None and np.shape(tau_init) != (controller.nv,):
        return f"tau_init of shape {np.shape(tau_init)}"
    sizes = signal_sizes(world.nv)
    for s in sensors:
        if type(s) is not Sensor:
            return f"sensor '{s.label}' is a {type(s).__name__}"
        if s.signal not in sizes:
            return f"sensor '{s.label}' reads '{s.signal}' (one of {sorted(sizes)})"
        if any(t0 <= 0.0 < t1 for t0, t1 in s.faults):
            return f"sensor '{s.label}' has a fault interval containing t = 0"
    labels = {s.label: sizes[s.signal][1] for s in sensors}
    if controller.velocity_signal is None:
        return "a controller without a measured velocity (the backward difference of q)"
    for name in (controller.position_signal, controller.velocity_signal):
        if labels.get(name) != world.nv:
            return f"the controller's signal '{name}' is not a sensor of size nv = {world.nv}"
    return None


def compile_multibody(world: Any, controller: Any, sensors: Sequence[Sensor], timing: Timing, *,
                      record: str = "control", tau_init: Any = None, seed: int = 0
                      ) -> CompiledMultibodyLoop | None:
    """The compiled loop of this run, or None when :func:`unsupported_reason` names a reason
    (invalid input raises the Python loop's ParameterError first)."""
    sim.check_run(controller, sensors, timing, record)
    if unsupported_reason(world, controller, sensors, timing, record=record,
                          tau_init=tau_init) is not None:
        return None
    try:
        return CompiledMultibodyLoop(world, controller, sensors, timing, tau_init, seed)
    except ModelError:  # Pinocchio's buffers are not readable in place (another version)
        return None


def bind_frame_table(plant: Any, data: Any, fids: Sequence[int], a_gf: bool = False
                     ) -> tuple[NDArray[np.int64], FloatArray, list[int]]:
    """The engine's frame block's table for frames ``fids`` of a Pinocchio model with nq = nv
    (``plant.pin_model``), bound to ``data``'s buffers after ``computeAllTerms`` (the joint
    accelerations ``data.a``), or with ``a_gf`` after ``crba`` (WORLD convention: the joint
    Jacobians) and ``rnea`` (``data.a_gf``, the gravity added back per placement as the
    rigid-body step's table does: :func:`.program.frame_table`), in :mod:`.layout`: (iw, fw,
    each frame's row). The five-bar's :class:`~.constrained.CompiledConstrainedDynamics` binds
    its table the same way."""
    from . import program
    from .registry import Encoding
    from .step import buffer_address

    nv = int(plant.pin_model.nv)
    enc = Encoding(SimpleNamespace(nv=nv))  # type: ignore[arg-type]
    rows = [enc.frame_row(f) for f in fids]
    joints = program.frame_table(enc, plant, a_gf=a_gf)
    iw = np.asarray(enc.i, dtype=np.int64)
    iw[K.H_NV] = nv
    iw[K.H_NQ] = int(plant.pin_model.nq)
    iw[K.H_ADDR_J] = buffer_address(data.J, (6, nv), "J")
    for r, jid in enumerate(joints):
        base = int(iw[K.H_O_JOINTS]) + r * K.JA_W
        iw[base + K.JA_R] = buffer_address(data.oMi[jid].rotation, (3, 3), f"oMi[{jid}].rotation")
        iw[base + K.JA_P] = buffer_address(data.oMi[jid].translation, (3,),
                                           f"oMi[{jid}].translation")
        iw[base + K.JA_V] = buffer_address(data.v[jid].vector, (6,), f"v[{jid}]")
        acc = data.a_gf[jid] if a_gf else data.a[jid]
        iw[base + K.JA_A] = buffer_address(acc.vector, (6,), f"a{'_gf' if a_gf else ''}[{jid}]")
    return iw, np.asarray(enc.f, dtype=np.float64), rows


def vector_noise(sensors: Sequence[Sensor], sizes: Sequence[int], seed: int,
                 n_samples: Sequence[int]) -> tuple[FloatArray, NDArray[np.int64]]:
    """Every noise value of every scalar component, from SensorBank's streams
    ``default_rng([seed, i])`` drawn as it draws them (blocks of :data:`NOISE_BLOCK`, a block's
    tail shorter than a sample skipped), each component's values contiguous; returns them and
    each component's first offset."""
    parts: list[FloatArray] = []
    offs: list[int] = []
    o = 0
    for i, (s, size) in enumerate(zip(sensors, sizes)):
        n = int(n_samples[i])
        if s.noise_std > 0:
            per = max(NOISE_BLOCK, size) // size  # samples per block
            blocks = -(-n // per)
            width = max(NOISE_BLOCK, size)
            raw = np.random.default_rng([int(seed), i]).standard_normal(blocks * width)
            vals = raw.reshape(blocks, width)[:, :per * size].reshape(-1, size)[:n]
            for c in range(size):
                offs.append(o)
                parts.append(np.ascontiguousarray(vals[:, c]))
                o += n
        else:
            offs += [o] * size
    noise = np.concatenate(parts) if parts else np.zeros(0)
    return noise, np.array(offs, dtype=np.int64)


class CompiledMultibodyLoop:
    """A Panda run packed for the kernels; :meth:`run` simulates it (module docstring).

    Raises:
        ModelError: Pinocchio's Data buffers, read in place, disagree with the world's own
            frame answers (checked once).
    """

    def __init__(self, world: MultibodyWorld, controller: SlidingModeController,
                 sensors: Sequence[Sensor], timing: Timing, tau_init: Any, seed: int) -> None:
        from . import multibody_kernels as MK
        from . import parts
        from .step import buffer_address

        self.world, self.controller, self.timing = world, controller, timing
        self.sensors, self.tau_init, self.seed = list(sensors), tau_init, int(seed)
        self.n_ctrl = control_steps(timing)
        self._n_sub, self._due_lists = sensor_schedule(sensors, timing)
        pl = world.plant
        self._pin = load_pinocchio()
        self._pm = pl.pin_model
        self._pd = d = self._pm.createData()  # the loop's own Data: the plant's keeps its cache
        nv = self.nv = world.nv
        fids = [world.fid] + ([world.push_fid] if world.push is not None
                              and world.push_fid != world.fid else [])
        self._iwf, self._fwf, rows = bind_frame_table(pl, d, fids)
        pi = np.zeros(MK.P_SIZE, dtype=np.int64)
        pi[MK.P_NV] = nv
        pi[MK.P_ADDR_M] = buffer_address(d.M, (nv, nv), "M")
        pi[MK.P_ADDR_NLE] = buffer_address(d.nle, (nv,), "nle")
        pi[MK.P_FADDR] = parts.part_address("frames")
        pi[MK.P_TABLE] = int(world.table is not None)
        pi[MK.P_PUSH] = int(world.push is not None)
        pi[MK.P_ROW_C] = rows[0]
        pi[MK.P_ROW_P] = rows[-1]
        pi[MK.P_SAME] = int(len(rows) == 1)
        pi[MK.P_ADDR_DDQ] = buffer_address(d.ddq, (nv,), "ddq")
        self._pi = pi
        self._ws = self._workspace()
        o_yt = 2 * nv
        self._q, self._v = self._ws[o_yt:o_yt + nv], self._ws[o_yt + nv:o_yt + 2 * nv]
        self._tau = self._ws[-nv:]  # views: Pinocchio's arguments
        self._check()

    def _workspace(self) -> FloatArray:
        from . import multibody_kernels as MK

        w, nv = self.world, self.nv
        # the kernels' offsets from their Python source (no compiled function to load for it)
        o_s, o_n, o_c, o_pf, o_fr, *_, size = (int(x) for x in MK.offsets.py_func(nv))
        ws = np.zeros(size + nv)  # then the free evaluation's tau
        ws[o_s + MK.W_H] = self.timing.integration_step
        if w.table is not None:
            tb = w.table
            ws[o_n:o_n + 3] = tb.normal
            ws[o_c:o_c + 3] = tb.point
            ws[o_s + MK.W_K] = tb.stiffness
            ws[o_s + MK.W_D] = tb.damping
            ws[o_s + MK.W_CT] = tb.tangential_damping
        if w.push is not None:
            ps = w.push
            ws[o_pf:o_pf + 3] = np.asarray(ps.force, dtype=float)
            ws[o_s + MK.W_PUSH_START] = ps.start
            ws[o_s + MK.W_PUSH_DURATION] = ps.duration
            ws[o_s + MK.W_PUSH_SINE] = float(ps.profile == "half_sine")
        else:
            ws[o_s + MK.W_PUSH_DURATION] = 1.0
        ws[o_fr:o_fr + nv] = w.plant.viscous_friction
        return ws

    def _check(self) -> None:
        """What the kernels read from the Data in place against the world's own answers at a
        state the Data never held (a stale copy of a buffer would disagree): the contact
        frame's position and Jacobian (``frame_state``), q'' after ``computeAllTerms`` (M, nle)
        and after ``aba`` (ddq), against ``MultibodyWorld.derivative`` without an interaction."""
        from . import multibody_kernels as MK

        nv, ws, w = self.nv, self._ws, self.world
        y = w.initial_state()
        y[:nv] += np.linspace(0.05, -0.04, nv)
        y[nv:] = np.linspace(-0.5, 0.4, nv)
        u = np.linspace(-2.0, 3.0, nv)
        self._q[:], self._v[:] = y[:nv], y[nv:]
        self._pin.computeAllTerms(self._pm, self._pd, self._q, self._v)
        sv = np.zeros(2 * nv + MK.SIG_SIZE)
        MK.signals(0.0, True, self._iwf, self._fwf, self._pi, ws, sv)
        p, _, J = w.plant.frame_state(y[:nv].copy(), y[nv:].copy(), w.fid)
        o = int(self._iwf[int(self._iwf[K.H_O_FRAMES]) + int(self._pi[MK.P_ROW_C]) * K.FR_W
                          + K.FR_OUT])
        o_p = signal_sizes(nv)["p_ee"][0]
        errs = [float(np.max(np.abs(sv[o_p:o_p + 3] - p))),
                float(np.max(np.abs(self._fwf[o + 12:o + 12 + 3 * nv].reshape(3, nv) - J)))]
        # q'' without an interaction: the plant's acceleration, aba(q, v, u - friction v)
        ref = np.concatenate([y[nv:], w.plant.acceleration(y[:nv], y[nv:], np.zeros(0), u, 0.0)])
        pi = self._pi.copy()
        self._pi[MK.P_TABLE] = self._pi[MK.P_PUSH] = 0
        try:
            comp = self.derivative(0.0, y, u)  # computeAllTerms, then the stage kernel
            ws[:2 * nv] = y
            ws[2 * nv:4 * nv] = y
            ws[4 * nv:6 * nv] = 0.0
            self._tau[:] = u - w.plant.viscous_friction * y[nv:]
            self._pin.aba(self._pm, self._pd, self._q, self._v, self._tau)
            self._pi[MK.P_STAGE] = 0
            MK.free_stage(self._pi, ws)  # q'' read from data.ddq
            free = ws[4 * nv:6 * nv].copy()
        finally:
            self._pi[:] = pi
        scale = 1.0 + float(np.max(np.abs(ref)))
        errs += [float(np.max(np.abs(comp - ref))) / scale,
                 float(np.max(np.abs(free - ref))) / scale]
        bad = [e for e in errs if not e <= 1e-9]  # NaN (a buffer of zeros, say) included
        if bad:
            raise ModelError(f"the Pinocchio Data buffers read in place disagree with "
                             f"Pinocchio by {bad[0]:.3g} (a pin/eigenpy version that does not "
                             "expose them as views)")

    # ---- one evaluation (what the loop does per stage and per sample) ---------------------------
    def derivative(self, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
        """``MultibodyWorld.derivative(t, y, u)`` as the loop evaluates it: ``computeAllTerms``
        at y, then :func:`.multibody_kernels.stage` (its first stage)."""
        from . import multibody_kernels as MK

        nv, ws = self.nv, self._ws
        o = MK.offsets.py_func(nv)
        ws[:2 * nv] = y
        ws[2 * nv:4 * nv] = y
        ws[int(o[5]):int(o[5]) + nv] = u
        ws[int(o[0]) + MK.W_T] = t
        self._pi[MK.P_STAGE] = 0
        self._pin.computeAllTerms(self._pm, self._pd, self._q, self._v)
        MK.stage(self._iwf, self._fwf, self._pi, ws)
        o_k = 4 * nv  # k_1 (ws_offsets of the five-bar's layout)
        return ws[o_k:o_k + 2 * nv].copy()

    def sample(self, t: float, y: FloatArray) -> dict[str, FloatArray]:
        """``MultibodyWorld.sample(t, y)`` as the loop's sensors read it."""
        from . import multibody_kernels as MK

        nv = self.nv
        self._ws[2 * nv:4 * nv] = y
        self._pin.computeAllTerms(self._pm, self._pd, self._q, self._v)
        sv = np.zeros(2 * nv + MK.SIG_SIZE)
        MK.signals(t, True, self._iwf, self._fwf, self._pi, self._ws, sv)
        return {k: sv[o:o + n].copy() for k, (o, n) in signal_sizes(nv).items()}

    # ---- the sensors' tables ------------------------------------------------------------------
    def _sensor_tables(self) -> SimpleNamespace:
        """Every scalar component of every sensor as a sensor of the 1-DOF loop's kernels."""
        SensorBank(self.sensors, 0)  # the reference's validation (distinct names)
        sizes = signal_sizes(self.nv)
        src: list[int] = []
        par: list[tuple[float, float, float]] = []
        faults: list[list[float]] = []
        first: dict[str, int] = {}
        comp_sizes = []
        for s in self.sensors:
            o, size = sizes[s.signal]
            first[s.label] = len(src)
            comp_sizes.append(size)
            for c in range(size):
                for t0, t1 in s.faults:
                    faults.append([float(len(src)), float(t0), float(t1)])
                src.append(o + c)
                par.append((s.noise_std, s.quantization, 1.0 if s.average else 0.0))
        m = len(src)
        due = np.zeros((len(self._due_lists), m), dtype=np.int64)
        kin = np.zeros(len(self._due_lists), dtype=bool)
        owner = np.repeat(np.arange(len(self.sensors)), comp_sizes)
        for j, which in enumerate(self._due_lists):
            for i in which:
                due[j, owner == i] = 1
                kin[j] |= self.sensors[i].signal not in ("q", "v")
        per_period = np.array([sum(i in w for w in self._due_lists)
                               for i in range(len(self.sensors))])
        noise, noise_off = vector_noise(self.sensors, comp_sizes, self.seed,
                                        1 + self.n_ctrl * per_period)
        ci = np.zeros(K.CI_SIZE, dtype=np.int64)
        ci[K.CI_NSENS] = m
        ci[K.CI_NFAULT] = len(faults)
        ctl, nv = self.controller, self.nv
        force = np.full(3, -1, dtype=np.int64)
        sel = np.concatenate([first[ctl.position_signal] + np.arange(nv),
                              first[str(ctl.velocity_signal)] + np.arange(nv), force])
        return SimpleNamespace(
            src=np.array(src, dtype=np.int64), par=np.array(par, dtype=float).reshape(m, K.SP_SIZE),
            faults=np.array(faults, dtype=float).reshape(len(faults), 3), due=due, kin=kin,
            noise=noise, noise_off=noise_off, ci=ci, sel=sel, first=first, sizes=comp_sizes, m=m)

    # ---- run ----------------------------------------------------------------------------------
    def _start(self, tb: SimpleNamespace) -> SimpleNamespace | None:
        """The t = 0 sample (the Data left at y(0)), the reference's reset on its measurement and
        this run's compiled step and records (None: the compiled step does not cover it)."""
        from . import multibody_kernels as MK
        from .step import CompiledController

        nv, ws = self.nv, self._ws
        y0 = self.world.initial_state()
        ws[:2 * nv] = y0
        ws[2 * nv:4 * nv] = y0
        r = SimpleNamespace(ss=np.zeros((tb.m, K.SS_SIZE)), meas=np.zeros(tb.m),
                            sv=np.zeros(2 * nv + MK.SIG_SIZE), q=np.zeros(nv), v=np.zeros(nv),
                            F=np.zeros(1))
        args = (self._iwf, self._fwf, self._pi, ws, r.sv, tb.ci, tb.par, tb.faults, tb.noise,
                tb.noise_off, r.ss, tb.src, tb.due, r.meas, tb.sel)
        self._pin.computeAllTerms(self._pm, self._pd, self._q, self._v)
        r.code = MK.sample(-1, 0.0, True, True, *args, r.q, r.v, r.F)
        meas0 = {s.label: r.meas[tb.first[s.label]:tb.first[s.label] + size].copy()
                 for s, size in zip(self.sensors, tb.sizes)}
        cc = CompiledController(self.controller)
        cc.reset(Measurement(0.0, meas0), self.tau_init)
        fast = r.fast = cc.fast
        if fast is None:
            return None
        if fast.force_signal is not None:  # the force the manifolds read, from now on
            f0, nf = tb.first[fast.force_signal], len(meas0[fast.force_signal])
            tb.sel[2 * nv:2 * nv + nf] = f0 + np.arange(nf)
            r.F = r.meas[f0:f0 + nf].copy()
        keys = list(fast.keys)
        r.keys = keys + [k for k in self.controller.channel_specs(self.world.n_u)
                         if k not in keys]
        n, nch = self.n_ctrl, len(fast.keys)
        r.T, r.Y, r.S = np.empty(n), np.empty((n, 2 * nv)), np.empty((n, MK.SIG_SIZE))
        r.C = np.full((n, len(r.keys)), np.nan)
        r.MEAS = np.empty((n, tb.m))
        r.st = np.zeros(K.S_SIZE)
        r.st[K.S_FAULT1_T] = r.st[K.S_FAULT2_T] = np.nan
        r.row, r.last_row = np.full(nch, np.nan), np.full(nch, np.nan)
        return r

    def run(self, progress: ProgressFn | None = None,
            meta: dict[str, Any] | None = None) -> Trajectory | None:
        """Simulate: the Trajectory of :func:`~slidingmodes.sim.simulate.simulate` (None when
        the very first control step faulted: run the Python loop instead).

        The loop's Data is at the state y_k at each control instant (``computeAllTerms`` at
        the end of the period before): the record of the world's signals at t_k and the first
        evaluation of the period read it there."""
        from . import kernels
        from . import multibody_kernels as MK

        tb = self._sensor_tables()
        r = self._start(tb)
        if r is None:
            return None
        nv, ws, pi, iwf, fwf = self.nv, self._ws, self._pi, self._iwf, self._fwf
        m, d, qv, vv, cat = self._pm, self._pd, self._q, self._v, self._pin.computeAllTerms
        q, v, F, st, fast = r.q, r.v, r.F, r.st, r.fast
        iwc, fwc, step_addr = fast.iw, fast.fw, kernels.step_address()
        control_terms = fast.pinocchio_calls
        reports: list[Reports] = []
        stage, sample, control = MK.stage, MK.sample, MK.control
        aba, free_stage, tau = self._pin.aba, MK.free_stage, self._tau
        free, p0, p1 = self._free_window()
        Tc, h, n_sub = self.timing.control_period, self.timing.integration_step, self._n_sub
        n_ticks, per_tick = len(self._due_lists), 4 * n_sub
        o_t = int(MK.offsets.py_func(nv)[0]) + MK.W_T
        kin = [bool(x) for x in tb.kin]
        due = [bool(x.any()) for x in tb.due]
        n_ctrl = self.n_ctrl
        report_every = max(1, n_ctrl // 200)
        code = r.code
        args = (iwf, fwf, pi, ws, r.sv, tb.ci, tb.par, tb.faults, tb.noise, tb.noise_off, r.ss,
                tb.src, tb.due, r.meas, tb.sel)
        rec = (iwc, fwc, st, r.row, r.last_row, q, v, F, step_addr, r.meas, iwf, fwf, pi, ws,
               r.sv, r.T, r.Y, r.S, r.C, r.MEAS)
        for k in range(n_ctrl):
            t = k * Tc
            if code == K.OK:
                control_terms(q, v)
            status = control(k, t, code, 0, *rec)
            while status == K.LOOP_STOPPED:
                self._stopped(reports, iwc, fwc, int(st[K.S_CODE]), t)
                status = control(k, t, code, 1, *rec)
            if status == K.LOOP_FAULT_AT_FIRST_STEP:
                return None
            for j in range(n_ticks):
                ts = t + j * n_sub * h
                ws[o_t] = ts
                if free and not (p0 <= ts + (n_sub + 1) * h and ts - h < p1):  # nothing acts: the
                    for _ in range(per_tick):  # world's own aba (the same q'')
                        aba(m, d, qv, vv, tau)
                        free_stage(pi, ws)
                else:
                    if j == 0:  # the Data is at y_k
                        stage(iwf, fwf, pi, ws)
                    for _ in range(per_tick - 1 if j == 0 else per_tick):
                        cat(m, d, qv, vv)
                        stage(iwf, fwf, pi, ws)
                last = j == n_ticks - 1
                if last or (due[j] and kin[j]):
                    cat(m, d, qv, vv)  # the Data at the tick's end (the next y_k when last)
                if last or due[j]:
                    code = sample(j, t + (j + 1) * n_sub * h, kin[j], last, *args, q, v, F)
            if progress is not None and (k % report_every == 0 or k == n_ctrl - 1):
                progress((k + 1) / n_ctrl)
        self._warn(st)
        return self._trajectory(tb, r, meta)

    def _free_window(self) -> tuple[bool, float, float]:
        """(no table, the push's window [p0, p1)): a tick outside the window has no
        interaction, and its evaluations are Pinocchio's ``aba`` as in the world."""
        w = self.world
        if w.push is None:
            return w.table is None, math.inf, -math.inf
        return w.table is None, float(w.push.start), float(w.push.start + w.push.duration)

    def _trajectory(self, tb: SimpleNamespace, r: SimpleNamespace,
                    meta: dict[str, Any] | None) -> Trajectory:
        """The Python loop's trajectory from the records: the world's signals at the recorded
        states as the kernels computed them (``MultibodyWorld.signals``' keys and shapes)."""
        from . import multibody_kernels as MK

        nv, S = self.nv, r.S
        sig = {"q": r.Y[:, :nv], "v": r.Y[:, nv:], "F_e": S[:, MK.SIG_FE:MK.SIG_FE + 3],
               "p_ee": S[:, MK.SIG_P:MK.SIG_P + 3], "F_n": S[:, MK.SIG_FN],
               "F_push": S[:, MK.SIG_FP:MK.SIG_FP + 3]}
        meas_buf = {s.label: np.ascontiguousarray(r.MEAS[:, tb.first[s.label]:
                                                         tb.first[s.label] + size])
                    for s, size in zip(self.sensors, tb.sizes)}
        world = cast(MultibodyWorld, _Recorded(self.world, sig))
        return sim.assemble_trajectory(world, self.controller, self.sensors, self.timing,
                                       r.T, r.Y, r.C, r.keys, meas_buf, seed=self.seed,
                                       record="control", meta=meta)

    def _stopped(self, reports: list[Reports], iwc: NDArray[np.int64], fwc: FloatArray,
                 code: int, t: float) -> None:
        """A step code Python handles: the rank report and the commit, or the task's error."""
        from . import kernels, program

        if not reports:
            reports.append(Reports(self.controller, iwc, program.encode(self.controller).task_names))
        rep = reports[0]
        if code != K.RANK_CHANGED:
            rep.raise_task_error(code, iwc, fwc)
        rep.rank(iwc, fwc, stacklevel=4)
        kernels.commit_kernel(t, iwc, fwc)

    @staticmethod
    def _warn(st: FloatArray) -> None:
        """The FaultWarnings of the run, once per kind, in the order they first occurred."""
        found = sorted((float(st[slot]), kind) for slot, kind in ((K.S_FAULT1_T, 1),
                                                                   (K.S_FAULT2_T, 2))
                       if not math.isnan(float(st[slot])))
        for t, kind in found:
            warnings.warn(fault_message(kind, t), FaultWarning, stacklevel=4)


class _Recorded:
    """A world as :func:`~slidingmodes.sim.simulate.assemble_trajectory` reads it, whose
    ``signals`` are those the kernels recorded (every other attribute the world's)."""

    def __init__(self, world: MultibodyWorld, signals: dict[str, FloatArray]) -> None:
        self._world = world
        self._signals = signals

    def __getattr__(self, name: str) -> Any:
        return getattr(self._world, name)

    def signals(self, t: FloatArray, Y: FloatArray) -> dict[str, FloatArray]:
        return self._signals
