"""A compiled fast path for 1-DOF sampled-data closed loops (same trajectory as the reference).

:func:`~.simulate.simulate` runs a generic Python loop around the generic controller: about
60 us per control step. For the 1-DOF configurations below the whole closed loop -- plant RK4
substeps, sensors, the controller of eq. (8) -- runs in the numba kernels of
:mod:`.fastloop_kernels` instead, and :meth:`CompiledLoop.run` returns the same
:class:`~.trajectory.Trajectory` (same channels, specs and meta; the values agree to rounding,
in practice bit for bit, because every operation is done in the reference's order).

Supported (recognized by the exact type of each constant object; anything else, including a
subclass, gives ``None`` from :func:`compile_loop` and the caller uses the Python loop):

* world: :class:`~.world.OneDofWorld` with a compiled plant (:class:`~slidingmodes.plants.piezo.PiezoStack`,
  or :class:`~slidingmodes.plants.axis.Axis1D` without a Python ``n``), with or without its
  :class:`~slidingmodes.environment.contact.UnilateralSpring`;
* sensors: :class:`~.sensors.Sensor` on the scalar signals x, v, F_e (and u_p, h of the PZT), any
  period dividing the control period, noise (the same generator streams
  ``default_rng([seed, i])`` and draw order as :class:`~.sensors.SensorBank`), quantization,
  averaging, fault intervals (except one containing t = 0);
* controller: a discrete :class:`~slidingmodes.control.controller.SlidingModeController` with one
  level of one manifold, :class:`~slidingmodes.manifolds.tracking.TrackingManifold` or
  :class:`~slidingmodes.manifolds.force_limit.ForceLimitedTracking` over ``JointTask([0], 1)``;
  references (and F_r) :class:`~slidingmodes.references.Constant`,
  :class:`~slidingmodes.references.Sinusoid` or a left-nested
  :class:`~slidingmodes.references.SumReference` of those; error rate "velocity" or "difference";
  laws Linear (also SampledLinear after binding), Relay, FiniteTime, BoundaryLayerRelay;
  estimators ExactModel, NoEstimate, EquivalentControlEstimate (any g, feedforward,
  include_drift), DisturbanceObserver; model ConstantInertiaModel with no known force or a
  LinearForce; DirectActuation or GainActuation with NoSaturation, ClipSaturation or
  NormSaturation; the controller's fault handling, channels and FaultWarnings;
* record "control" and "integration".

Defined differences: the compiled run does not advance the controller's Python workspace
(``controller.workspace`` is left as it was), and its FaultWarnings are issued after the run,
once per kind, with the time of the first occurrence. If the very first control step faults
(the reference then records only the ``fault`` channel), the run is repeated by the reference.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.actuation import DirectActuation, GainActuation
from ..control.controller import SlidingModeController
from ..control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    ExactModel,
    NoEstimate,
)
from ..control.model import ConstantInertiaModel, LinearForce
from ..control.reaching import BoundaryLayerRelay, FiniteTime, Linear, Relay
from ..control.saturation import ClipSaturation, NormSaturation, NoSaturation
from ..errors import FaultWarning
from ..manifolds.force_limit import ForceLimitedTracking
from ..manifolds.tracking import JointTask, TrackingManifold
from ..plants.piezo import PiezoStack
from ..references import Constant, Reference, Sinusoid, SumReference
from . import fastloop_kernels as K
from .sensors import Sensor, SensorBank
from .trajectory import Trajectory
from .world import OneDofWorld, World

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[float], None]

#: most terms a reference (a sum of constants and sinusoids) may have
MAX_REFERENCE_TERMS = 16

_SIGNALS = {"x": K.SIG_X, "v": K.SIG_V, "F_e": K.SIG_FE}
_PZT_SIGNALS = {"u_p": K.SIG_UP, "h": K.SIG_H}


class _Unsupported(Exception):
    """Internal: the configuration is outside the compiled loop (message: why)."""


def _scalar(value: Any, what: str) -> float:
    a = np.asarray(value, dtype=float)
    if a.size != 1:
        raise _Unsupported(f"{what} has {a.size} components (1 needed)")
    return float(a.reshape(-1)[0])


def _reference_terms(ref: Reference, what: str) -> list[tuple[int, list[float]]]:
    """Flatten a reference into (kind, [offset|value, amplitude, omega, phase]) terms summed in
    the order SumReference sums them."""
    if type(ref) is Constant:
        return [(K.REF_CONSTANT, [_scalar(ref.value, what), 0.0, 0.0, 0.0])]
    if type(ref) is Sinusoid:
        if ref.offset.size != 1:
            raise _Unsupported(f"{what} is a {ref.offset.size}-D Sinusoid")
        return [(K.REF_SINUSOID, [float(ref.offset[0]), float(ref.amplitude[0]),
                                  float(ref.omega[0]), float(ref.phase[0])])]
    if type(ref) is SumReference:
        terms = _reference_terms(ref.parts[0], what)
        for part in ref.parts[1:]:
            if type(part) not in (Constant, Sinusoid):
                # r_0 + (r_1 + r_2) rounds differently from (r_0 + r_1) + r_2
                raise _Unsupported(f"{what} nests a {type(part).__name__} after its first part")
            terms += _reference_terms(part, what)
        return terms
    raise _Unsupported(f"{what} is a {type(ref).__name__} (Constant, Sinusoid or their sum needed)")


def _reference_table(ref: Reference, what: str) -> tuple[NDArray[np.int64], FloatArray]:
    terms = _reference_terms(ref, what)
    if len(terms) > MAX_REFERENCE_TERMS:
        raise _Unsupported(f"{what} has {len(terms)} terms (at most {MAX_REFERENCE_TERMS})")
    kind = np.array([k for k, _ in terms], dtype=np.int64)
    par = np.array([p for _, p in terms], dtype=float).reshape(len(terms), 4)
    return kind, par


@dataclass
class _Plan:
    """Everything the kernels need, packed (see :mod:`.fastloop_kernels` for the layouts)."""

    ci: NDArray[np.int64]
    cp: FloatArray
    ref_kind: NDArray[np.int64]
    ref_par: FloatArray
    fr_kind: NDArray[np.int64]
    fr_par: FloatArray
    sens_sig: NDArray[np.int64]
    sens_par: FloatArray
    faults: FloatArray
    due: NDArray[np.int64]
    samples_per_period: NDArray[np.int64]
    rhs_p: FloatArray
    keys: list[str]
    slots: list[int]
    n_ctrl: int


def _plan(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Any,
    record: str,
    tau_init: ArrayLike | None,
) -> _Plan:
    """Check the configuration and pack it; raises _Unsupported with the reason."""
    from .simulate import _check_run

    n_ctrl, n_sub, due_lists = _check_run(controller, sensors, timing, record)
    ci = np.zeros(K.CI_SIZE, dtype=np.int64)
    cp = np.zeros(K.CP_SIZE)
    # ---- world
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
    # ---- sensors
    SensorBank(sensors, 0)  # the reference's validation (distinct names)
    labels = [s.label for s in sensors]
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
    faults = np.array(fault_rows, dtype=float).reshape(len(fault_rows), 3)
    ci[K.CI_NSENS] = len(sensors)
    ci[K.CI_NFAULT] = len(fault_rows)
    due = np.zeros((len(due_lists), len(sensors)), dtype=np.int64)
    for j, which in enumerate(due_lists):
        due[j, which] = 1
    ci[K.CI_NTICKS] = len(due_lists)
    ci[K.CI_NSUB] = n_sub
    ci[K.CI_FINE] = 1 if record == "integration" else 0

    def index_of(name: str | None, what: str) -> int:
        if name not in labels:
            raise _Unsupported(f"{what} '{name}' is not a sensor (sensors: {labels})")
        return labels.index(name)

    # ---- controller
    if type(controller) is not SlidingModeController:
        raise _Unsupported(f"the controller is a {type(controller).__name__}")
    if controller.period is None:
        raise _Unsupported("the controller is continuous-time")
    if len(controller.levels) != 1 or len(controller.levels[0].manifolds) != 1:
        raise _Unsupported("the controller has more than one level or manifold")
    if controller.nv != 1 or world.n_u != 1:
        raise _Unsupported("the controller is not 1-DOF")
    if not (controller.rank_tol < 1.0):
        raise _Unsupported(f"rank_tol = {controller.rank_tol} >= 1 declares every level singular")
    level = controller.levels[0]
    man = level.manifolds[0]
    ci[K.CI_POS] = index_of(controller.position_signal, "position_signal")
    ci[K.CI_VEL] = (
        -1 if controller.velocity_signal is None
        else index_of(controller.velocity_signal, "velocity_signal")
    )
    cp[K.CP_T] = controller.period
    cp[K.CP_TC] = timing.control_period
    cp[K.CP_H] = timing.integration_step
    v0 = controller.initial_velocity
    cp[K.CP_V0] = _scalar(v0, "initial_velocity")
    # manifold
    if type(man) is TrackingManifold:
        ci[K.CI_MANIFOLD] = K.MAN_TRACKING
        cp[K.CP_G] = _scalar(man.G, "G")
        prefix = [(f"e_{man.name}_0", K.CH_E), (f"ref_{man.name}_0", K.CH_REF)]
        fr_kind, fr_par = np.zeros(0, dtype=np.int64), np.zeros((0, 4))
    elif type(man) is ForceLimitedTracking:
        ci[K.CI_MANIFOLD] = K.MAN_FORCE_LIMIT
        cp[K.CP_G] = man.G
        cp[K.CP_KF] = man.eta_F * man.D_F  # as ForceLimitedTracking.evaluate forms it
        cp[K.CP_DX] = man.delta_x
        ci[K.CI_FORCE] = index_of(man.force_signal, "force_signal")
        fr_kind, fr_par = _reference_table(man.F_r, "F_r")
        prefix = [("force_mode", K.CH_FORCE_MODE), (f"e_{man.name}_0", K.CH_E),
                  ("sigma_F", K.CH_SIGMA_F), ("F_r", K.CH_F_R)]
    else:
        raise _Unsupported(f"the manifold is a {type(man).__name__}")
    task = man.task
    if type(task) is not JointTask or list(task.indices) != [0] or task._J.shape != (1, 1):
        raise _Unsupported("the task is not JointTask([0], 1)")
    ci[K.CI_RATE] = K.RATE_DIFFERENCE if man.error_rate == "difference" else K.RATE_VELOCITY
    ref_kind, ref_par = _reference_table(man.reference, "reference")
    ci[K.CI_NREF] = ref_kind.size
    ci[K.CI_NFR] = fr_kind.size
    # reaching law (bound)
    law = controller.laws[0]
    if type(law) is Linear:
        ci[K.CI_LAW] = K.LAW_LINEAR
        cp[K.CP_L1] = _scalar(law.D, "D")
    elif type(law) is Relay:
        ci[K.CI_LAW] = K.LAW_RELAY
        cp[K.CP_L1] = _scalar(law.K, "K")
    elif type(law) is FiniteTime:
        ci[K.CI_LAW] = K.LAW_FINITE_TIME
        cp[K.CP_L1] = law.rho
        cp[K.CP_L2] = law.delta
    elif type(law) is BoundaryLayerRelay:
        ci[K.CI_LAW] = K.LAW_BOUNDARY_LAYER
        cp[K.CP_L1] = _scalar(law.K, "K")
        cp[K.CP_L2] = _scalar(law.phi, "phi")
    else:
        raise _Unsupported(f"the reaching law is a {type(law).__name__}")
    # estimator
    est = controller.estimator
    if type(est) is ExactModel:
        ci[K.CI_EST] = K.EST_EXACT
    elif type(est) is NoEstimate:
        ci[K.CI_EST] = K.EST_NONE
    # (isinstance for the type checker, type() is for the exact class)
    elif isinstance(est, EquivalentControlEstimate) and type(est) is EquivalentControlEstimate:
        ci[K.CI_EST] = K.EST_EQUIVALENT
        ci[K.CI_EST_FF] = int(bool(est.feedforward))
        ci[K.CI_EST_DRIFT] = int(bool(est.include_drift))
        cp[K.CP_EST_G] = float(est.g)
    elif isinstance(est, DisturbanceObserver) and type(est) is DisturbanceObserver:
        ci[K.CI_EST] = K.EST_DOB
        ci[K.CI_EST_FF] = int(bool(est.feedforward))
        cp[K.CP_EST_G] = float(est.g)
    else:
        raise _Unsupported(f"the estimator is a {type(est).__name__}")
    ci[K.CI_EST_INF] = int(math.isinf(cp[K.CP_EST_G]))
    # model
    model = controller.model
    if type(model) is not ConstantInertiaModel or model.M.shape != (1, 1):
        raise _Unsupported(f"the model is a {type(model).__name__} (a 1-DOF ConstantInertiaModel needed)")
    cp[K.CP_M] = float(model.M[0, 0])
    cp[K.CP_P] = float(model.Minv[0, 0])
    if not (cp[K.CP_P] > 0):
        raise _Unsupported("the model's inverse inertia is not positive")
    kf = model.known_force
    if kf is not None:
        if type(kf) is not LinearForce:
            raise _Unsupported(f"the known force is a {type(kf).__name__} (None or LinearForce)")
        ci[K.CI_KNOWN] = 1
        cp[K.CP_K] = _scalar(kf.K, "known_force.K")
        cp[K.CP_B] = _scalar(kf.B, "known_force.B")
    # actuation and bound
    act = controller.actuation
    if type(act) is DirectActuation:
        ci[K.CI_ACT] = K.ACT_DIRECT
    elif type(act) is GainActuation:
        ci[K.CI_ACT] = K.ACT_GAIN
        cp[K.CP_GAIN] = _scalar(act.gain, "gain")
    else:
        raise _Unsupported(f"the actuation is a {type(act).__name__}")
    sat = act.saturation
    if type(sat) is NoSaturation:
        ci[K.CI_SAT] = K.SAT_NONE
    elif type(sat) is ClipSaturation:
        ci[K.CI_SAT] = K.SAT_CLIP
        cp[K.CP_LO] = _scalar(sat.lower, "lower")
        cp[K.CP_HI] = _scalar(sat.upper, "upper")
    elif type(sat) is NormSaturation:
        ci[K.CI_SAT] = K.SAT_NORM
        cp[K.CP_BOUND] = sat.bound
    else:
        raise _Unsupported(f"the saturation is a {type(sat).__name__}")
    cp[K.CP_TAU0] = 0.0 if tau_init is None else _scalar(tau_init, "tau_init")
    # channels, in the order (and with the overwrite rule) of SlidingModeController.step
    cmd = controller.command_names(world.n_u)[0]
    tau_names = controller.torque_names
    if not tau_names:
        raise _Unsupported("the controller has no torque channel name")
    pairs = [*prefix, (f"sigma_{level.name}", K.CH_SIGMA), (f"rank_loss_{level.name}", K.CH_RANK),
             (cmd, K.CH_U), (f"{cmd}_req", K.CH_U_REQ), (tau_names[0], K.CH_TAU),
             ("saturated", K.CH_SAT), ("fault", K.CH_FAULT)]
    order: dict[str, int] = {}
    for key, slot in pairs:
        order[key] = slot
    return _Plan(
        ci=ci, cp=cp, ref_kind=ref_kind, ref_par=ref_par, fr_kind=fr_kind, fr_par=fr_par,
        sens_sig=sens_sig, sens_par=sens_par, faults=faults, due=due,
        samples_per_period=due.sum(axis=0).astype(np.int64),
        rhs_p=np.ascontiguousarray(rhs_p, dtype=float), keys=list(order),
        slots=list(order.values()), n_ctrl=n_ctrl,
    )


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

    Arguments as for :func:`~.simulate.simulate`. Invalid input (a period that does not divide,
    duplicate sensor names ...) raises the reference's ParameterError.
    """
    try:
        plan = _plan(world, controller, sensors, timing, record, tau_init)
    except _Unsupported:
        return None
    return CompiledLoop(plan, world, controller, sensors, timing, record, tau_init, seed)


class CompiledLoop:
    """A closed loop packed for the kernels; :meth:`run` simulates it (see module docstring)."""

    def __init__(
        self,
        plan: _Plan,
        world: World,
        controller: SlidingModeController,
        sensors: Sequence[Sensor],
        timing: Any,
        record: str,
        tau_init: ArrayLike | None,
        seed: int,
    ) -> None:
        self._plan = plan
        self.world = world
        self.controller = controller
        self.sensors = list(sensors)
        self.timing = timing
        self.record = record
        self.tau_init = tau_init
        self.seed = int(seed)

    @property
    def n_steps(self) -> int:
        """Number of control steps of a run."""
        return self._plan.n_ctrl

    def _noise(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """Every noise value each sensor will draw, from SensorBank's streams
        ``default_rng([seed, i])`` in its order: one sample at t = 0, then ``samples_per_period``
        per control period. (numpy's Generator gives the same numbers in one call as in the
        bank's 4096-blocks: it keeps no buffered normal between calls.)"""
        p = self._plan
        parts: list[FloatArray] = []
        off = np.zeros(len(self.sensors), dtype=np.int64)
        o = 0
        for i, s in enumerate(self.sensors):
            off[i] = o
            if s.noise_std > 0:
                n = 1 + p.n_ctrl * int(p.samples_per_period[i])
                parts.append(np.random.default_rng([self.seed, i]).standard_normal(n))
                o += n
        noise = np.concatenate(parts) if parts else np.zeros(0)
        return noise, off

    def run(self, progress: ProgressFn | None = None, meta: dict[str, Any] | None = None) -> Trajectory:
        """Simulate the loop; the same Trajectory as :func:`~.simulate.simulate`.

        Args:
            progress: called with the fraction done, about 200 times per run.
            meta: extra metadata for the trajectory.
        """
        from .simulate import _assemble, simulate

        p = self._plan
        n_ctrl = p.n_ctrl
        n_sens = len(self.sensors)
        fine = self.record == "integration"
        per_ctrl = int(p.ci[K.CI_NTICKS] * p.ci[K.CI_NSUB])
        n_rows = 1 + n_ctrl * per_ctrl if fine else n_ctrl
        y = np.array(self.world.initial_state(), dtype=float)
        T = np.empty(n_rows)
        Y = np.empty((n_rows, y.size))
        C = np.empty((n_ctrl, len(p.keys)))
        cols = np.full(K.CH_SIZE, -1, dtype=np.int64)
        cols[p.slots] = np.arange(len(p.slots))
        MEAS = np.empty((n_ctrl, n_sens))
        st = np.zeros(K.S_SIZE)
        ss = np.zeros((n_sens, K.SS_SIZE))
        meas = np.empty(n_sens)
        last_row = np.full(K.CH_SIZE, np.nan)
        work = np.empty((5, y.size))
        noise, noise_off = self._noise()
        K.loop_init(p.ci, p.cp, p.sens_sig, p.sens_par, p.faults, noise, noise_off, y, st, ss,
                    meas, T, Y)
        chunk = n_ctrl if progress is None else max(1, n_ctrl // 200)
        k = 0
        while k < n_ctrl:
            k1 = min(n_ctrl, k + chunk)
            status = K.loop_run(
                k, k1, p.ci, p.cp, p.ref_kind, p.ref_par, p.fr_kind, p.fr_par, p.sens_sig,
                p.sens_par, p.faults, noise, noise_off, p.due, p.rhs_p, y, st, ss, meas,
                last_row, work, cols, T, Y, C, MEAS,
            )
            if status == K.FAULT_AT_FIRST_STEP:
                return simulate(
                    self.world, self.controller, self.sensors, self.timing, seed=self.seed,
                    tau_init=self.tau_init, record=self.record, progress=progress, meta=meta,
                    engine="reference",
                )
            k = k1
            if progress is not None:
                progress(k / n_ctrl)
        self._warn(st)
        meas_buf = {s.label: MEAS[:, i : i + 1] for i, s in enumerate(self.sensors)}
        return _assemble(
            self.world, self.controller, self.sensors, self.timing, T, Y, C,
            p.keys, meas_buf, seed=self.seed, record=self.record, meta=meta,
        )

    @staticmethod
    def _warn(st: FloatArray) -> None:
        """The controller's FaultWarnings (once per kind), in the order they first occurred."""
        found = []
        t1 = float(st[K.S_FAULT1_T])
        t2 = float(st[K.S_FAULT2_T])
        if not math.isnan(t1):
            found.append((t1, f"non-finite measurement at t = {t1:.6g} s: "
                              "holding the last valid command"))
        if not math.isnan(t2):
            found.append((t2, f"non-finite command at t = {t2:.6g} s (singular model?): "
                              "holding the last valid command"))
        for _, msg in sorted(found):
            warnings.warn(msg, FaultWarning, stacklevel=3)
