"""The compiled controller step for rigid-body models: the same controller, one kernel per sample.

:class:`~slidingmodes.control.controller.SlidingModeController` stays composed from manifold
objects. When every part of a discrete-time controller on a
:class:`~slidingmodes.plants.rigid_body.RigidBodyModel` is supported by the engine
(:func:`unsupported_reason`), :func:`compile_step` encodes it (:mod:`.program`: each part's
parameters written into an integer program and a float workspace, once per run) into a
:class:`FastStep`, and the engine's one step kernel (:mod:`.kernels`) evaluates it at every
sample. The model is read after two Pinocchio calls, in place: ``crba(q)`` in the
world convention (M, the joint placements and the world joint Jacobians) and ``rnea(q, v, 0)``
(b + g, the joints' velocities and bias accelerations). Both give what ``computeAllTerms(q, v)``
gives for these, bit for bit, without its centroidal terms, energies, ``dJ`` and com; the joint
accelerations without gravity are ``a_gf + R^T g`` (:func:`~.kinematics.eval_frames`; this
rounds differently from ``data.a``, ~1e-15 m/s^2). :meth:`FastStep.verify_binding` compares the
kernel's terms with ``computeAllTerms`` and Pinocchio's frame functions once per run. ``step``
then gives the same command and the same channels as the Python reference
:meth:`SlidingModeController.step <slidingmodes.control.controller.SlidingModeController.step>`
(to rounding, ~1e-13 relative), with the same fault handling (fault 1 and 2, held commands, one
:class:`~slidingmodes.errors.FaultWarning` per kind), the same rank-loss report (channels and
:class:`~slidingmodes.errors.RankLossWarning` with the same text) and the same errors
(:class:`~slidingmodes.errors.ModelError` for an orientation chart at pi or coincident frames).
:class:`CompiledController` wraps a controller so that a run uses it (the interface the
simulator calls: ``reset``, ``step``, ``channel_specs``; every other attribute is the
controller's).

Supported parts (exact types; the registries of :mod:`.registry` list them): manifolds
``TrackingManifold`` (incl. ``virtual_constraint``), ``InteractionManifold`` and its three
variants, ``ForceLimitedTracking`` (one force signal); task maps ``JointTask`` and the frame
tasks; references ``Constant``, ``Sinusoid``, ``Circle``, ``Ramp``, ``Waypoints`` and sums;
reaching laws ``Linear`` (and a bound ``SampledLinear``), ``Relay``, ``BoundaryLayerRelay``,
``FiniteTime``, ``SuperTwisting``; estimators ``ExactModel``, ``NoEstimate``,
``EquivalentControlEstimate``, ``DisturbanceObserver``; actuation ``DirectActuation`` or
``GainActuation`` with ``NoSaturation``, ``NormSaturation`` or ``ClipSaturation``; the
controller ``SlidingModeController`` or a strict-priority ``LimitedController`` (its limits
``UnilateralLimit``, ``PlaneLimit``, ``DistanceLimit``, torque and rate limits:
:mod:`.limited`). The same set
compiles in the 1-DOF loop of :mod:`.loop` (with a ``ConstantInertiaModel``).

Anything else (``ConstraintFunction``, bilateral manifolds, a constrained model...) runs on the
reference; :func:`unsupported_reason` says why. Defined differences: during a compiled run the
controller's Python workspace is not advanced except ``last_channels`` and ``warned`` (the kernel
keeps the estimator, manifold, law and hold state), and where the step calls Pinocchio its
``Data`` holds the kinematics of the last sample even after a fault-1 sample (the reference leaves
it untouched; a step without Pinocchio calls leaves the Data as the last check left it).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..control.controller import ControlOutput, SlidingModeController
from ..core.types import ChannelSpec, FloatArray, Measurement
from ..errors import FaultWarning, ModelError, ParameterError
from . import layout as K
from . import program
from .reports import Reports, fault_message

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


_F64 = np.dtype(np.float64)
_RANK_CHANGED = K.RANK_CHANGED


def buffer_address(arr: Any, shape: tuple[int, ...], what: str) -> int:
    """The address of a Pinocchio Eigen buffer seen as a numpy view (column-major)."""
    a = arr if isinstance(arr, np.ndarray) else np.asarray(arr)
    if a.dtype != _F64 or a.shape != shape or a.flags.owndata:
        raise ModelError(f"Pinocchio data {what} is not a float64 view of shape {shape}")
    strides = [8]
    for s in shape[:-1]:
        strides.append(strides[-1] * s)
    if list(a.strides) != strides[: len(shape)]:
        raise ModelError(f"Pinocchio data {what} is not column-major contiguous")
    return int(a.__array_interface__["data"][0])


class FastStep:
    """A compiled controller step (module docstring); built by :func:`compile_step`.

    Attributes:
        keys: channel names, in the order of the reference's channel dict.
        iw, fw: the program and workspace of :mod:`.layout` (read-only for users).
    """

    def __init__(self, controller: SlidingModeController) -> None:
        from . import kernels

        self._kernels = kernels
        self._output = ControlOutput
        self.controller = controller
        model: Any = controller.model  # a RigidBodyModel (checked by unsupported_reason)
        self.model = model
        self._pin = model._pin
        self._pm = model.pin_model
        self._pd = model.data
        self.nv, self.nq = model.nv, model.nq
        self.n_u = model.nv
        prog = program.encode(controller)
        iw, fw = prog.iw, prog.fw
        self.iw, self.fw = iw, fw
        self.keys = tuple(prog.keys)
        self._last_ch: FloatArray | None = None
        self.force_signal = prog.force_signal
        self._force_size = prog.force_size
        self._reports = Reports(controller, iw, prog.task_names)
        self._frame_order = prog.frames
        self._joints = prog.joints
        self._lv_off = self._reports.level_rows
        self._n_man = sum(len(lv.manifolds) for lv in controller.levels)
        self._u = fw[iw[K.H_F_U]:iw[K.H_F_U] + self.n_u]
        self._u_prev = fw[iw[K.H_F_U_PREV]:iw[K.H_F_U_PREV] + self.n_u]
        self._tau_prev = fw[iw[K.H_F_TAU_PREV]:iw[K.H_F_TAU_PREV] + self.nv]
        self._ch = fw[iw[K.H_F_CH]:iw[K.H_F_CH] + len(self.keys)]
        self._pos = controller.position_signal
        self._vel = controller.velocity_signal
        used = {self._pos}
        if self._vel is not None:
            used.add(self._vel)
        if self.force_signal is not None:
            used.add(self.force_signal)
        self._used = used
        self._n_used = len(used)
        self._dummy_force = np.zeros(max(self._force_size, 1))
        self._gravity = model.feedforward == "gravity"
        self._crba = self._pin.crba
        self._world = self._pin.Convention.WORLD
        self._rnea = self._pin.rnea
        # rnea's b + g, joint velocities and accelerations: for the full feedforward and frames
        self._need_rnea = model.feedforward == "full" or len(prog.frames) > 0
        self._zero = np.zeros(self.nv)
        from . import parts, precompile

        # the blocks compile in a helper process while this one compiles the step kernel (each
        # is called by address: none contains another), then load from numba's cache
        blocks = ["part:" + name for name in parts.blocks_bound(iw)]
        helper = precompile.start(["step", *blocks], here=["step"])
        self._kernel = kernels.step_entry()
        self._addr = kernels.step_address()
        self._args = (*kernels.array_args(iw, fw), self._addr)  # the entry's (iw, fw by address)
        #: the Pinocchio calls of a sample before the kernel, ``(q, v) -> None``
        self.pinocchio_calls: Callable[[FloatArray, FloatArray], None] = self._dynamics
        helper.compile_others(blocks)
        helper.wait()
        self._q_prev: FloatArray | None = None
        self._ws: Any = None
        self._bind()

    # ---- Pinocchio data ---------------------------------------------------------------------
    def _bind(self) -> None:
        """Write the addresses of the Data buffers the kernel reads (checked views)."""
        KK = K
        d = self._pd
        nv = self.nv
        iw = self.iw
        iw[K.H_ADDR_M] = buffer_address(d.M, (nv, nv), "M")
        iw[K.H_ADDR_NLE] = buffer_address(d.tau, (nv,), "tau")  # rnea(q, v, 0) = b + g
        iw[K.H_ADDR_J] = buffer_address(d.J, (6, nv), "J")
        iw[K.H_ADDR_G] = buffer_address(d.g, (nv,), "g")
        o = int(iw[K.H_O_JOINTS])
        for r, jid in enumerate(self._joints):
            base = o + r * KK.JA_W
            iw[base + KK.JA_R] = buffer_address(d.oMi[jid].rotation, (3, 3), f"oMi[{jid}].rotation")
            iw[base + KK.JA_P] = buffer_address(d.oMi[jid].translation, (3,), f"oMi[{jid}].translation")
            iw[base + KK.JA_V] = buffer_address(d.v[jid].vector, (6,), f"v[{jid}]")
            iw[base + KK.JA_A] = buffer_address(d.a_gf[jid].vector, (6,), f"a_gf[{jid}]")
        from . import parts

        parts.bind_parts(iw)
        self._calls: Callable[[FloatArray, FloatArray], None] = self._first_calls

    def _first_calls(self, q: FloatArray, v: FloatArray) -> None:
        """:attr:`_calls` until the first sample after :meth:`_bind`: builds the closure
        (:meth:`_bind_calls`) from the bindings as they are then (a subclass may replace
        them after ``__init__``: :class:`~.constrained_step.CompoundStep`), then calls it."""
        self._bind_calls()
        self._calls(q, v)

    def _bind_calls(self) -> None:
        """:attr:`_calls`: the Pinocchio calls of a sample (module docstring) into the bound
        Data, as a closure over the model, the Data and the bindings (no attribute look-ups in
        the step; built again after :meth:`_bind`, when the model's Data is replaced)."""
        pm, d = self._pm, self._pd
        gravity = self._pin.computeGeneralizedGravity if self._gravity else None
        crba, world = self._crba, self._world
        rnea = self._rnea if self._need_rnea else None
        zero = self._zero

        def calls(q: FloatArray, v: FloatArray) -> None:
            if gravity is not None:
                gravity(pm, d, q)
            crba(pm, d, q, world)
            if rnea is not None:
                rnea(pm, d, q, v, zero)

        self._calls = calls

    def _dynamics(self, q: FloatArray, v: FloatArray) -> None:
        """The Pinocchio calls of a sample (module docstring), into the bound Data."""
        self._calls(q, v)

    def check_binding(self, q: FloatArray, v: FloatArray) -> float:
        """Largest difference between what the kernel reads and derives from the Data at
        (q, v) after the step's Pinocchio calls and Pinocchio's own answers after
        ``computeAllTerms(q, v)``: M (upper triangle), b + g (``nle``), and for every frame
        ``updateFramePlacement``, ``getFrameJacobian`` and ``getFrameClassicalAcceleration``
        (LOCAL_WORLD_ALIGNED). Leaves the Data at (q, v)."""
        from . import parts  # the kernel's own blocks (eval_frames, model_terms), as it calls them

        pin = self._pin
        m, d = self._pm, self._pd
        nv = self.nv
        qf = np.ascontiguousarray(q, dtype=float)
        vf = np.ascontiguousarray(v, dtype=float)
        self._dynamics(qf, vf)
        iw, fw = self.iw, self.fw
        saved = fw.copy()  # the blocks write M, P, n, the frames of the run's workspace: put back
        parts.run_part("model", iw, fw, qf, vf)  # first: it writes the frame joints' v, a_gf
        parts.run_part("frames", iw, fw, qf, vf)
        pin.computeAllTerms(m, d, q, v)  # Pinocchio's answers (data.a for the accelerations)
        Mk = fw[iw[K.H_F_M]:iw[K.H_F_M] + nv * nv].reshape(nv, nv)
        nk = fw[iw[K.H_F_N]:iw[K.H_F_N] + nv]
        Md = np.triu(d.M) + np.triu(d.M, 1).T
        pairs: list[tuple[Any, Any]] = [(Mk, Md)]
        if self.model.feedforward == "full":
            pairs.append((nk, d.nle))
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for r, fid in enumerate(self._frame_order):
            out = int(iw[int(iw[K.H_O_FRAMES]) + r * K.FR_W + K.FR_OUT])
            oMf = pin.updateFramePlacement(m, d, fid)
            acc = pin.getFrameClassicalAcceleration(m, d, fid, lwa)
            pairs += [(fw[out:out + 3], oMf.translation),
                      (fw[out + 3:out + 12].reshape(3, 3), oMf.rotation),
                      (fw[out + 12:out + 12 + 6 * nv].reshape(6, nv),
                       pin.getFrameJacobian(m, d, fid, lwa)),
                      (fw[out + 12 + 6 * nv:out + 18 + 6 * nv],
                       np.concatenate([acc.linear, acc.angular]))]
        err = max(float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) for a, b in pairs)
        fw[:] = saved
        self._dynamics(qf, vf)  # the Data as the step leaves it (data.tau, data.g)
        return err

    def verify_binding(self) -> str | None:
        """Check, once per run, that the addresses the kernel reads are Pinocchio's live
        buffers: the kernel's and Pinocchio's answers at a configuration other than the one
        the Data held when the addresses were taken must agree (a stale copy would not).
        Returns None, or why the compiled step must not be used."""
        pm = self._pm
        q = np.asarray(self._pin.neutral(pm), dtype=float)
        q = np.asarray(self._pin.integrate(pm, q, np.linspace(0.3, -0.2, self.nv)), dtype=float)
        v = np.linspace(-0.5, 0.4, self.nv)
        err = self.check_binding(q, v)
        scale = 1.0 + float(np.max(np.abs(self._pd.M)))  # the Data is now at (q, v)
        if not err <= 1e-9 * scale:
            return (f"the Pinocchio Data buffers read in place disagree with Pinocchio by {err:.3g} "
                    "(a pin/eigenpy version that does not expose them as views)")
        return None

    # ---- run --------------------------------------------------------------------------------
    def reset(self, tau0: FloatArray, u0: FloatArray) -> None:
        """Start a run: tau_{-1} = tau0 (applied before the first sample), u_prev = u0."""
        iw = self.iw
        iw[K.H_FIRST] = 1
        iw[K.H_HAS_TPREV] = 0
        iw[K.H_DOB_HAS_V] = 0
        iw[K.H_DOB_HAS_Z] = 0
        iw[K.H_DOB_HAS_N] = 0
        for off in self._lv_off:
            for col in (K.LV_HAS_SPREV, K.LV_HAS_FF, K.LV_HAS_DU, K.LV_RANK, K.LV_LOST,
                        K.LV_CHANGED, K.LV_KNOWN):
                iw[off + col] = 0
        o = int(iw[K.H_O_MANS])
        for mi in range(self._n_man):
            for col in (K.MN_HAS_EPREV, K.MN_MODE, K.MN_HAS_LOST, K.MN_HAS_SPOS,
                        K.MN_HAS_SFORCE, K.MN_OVR_VALID):
                iw[o + mi * K.MN_W + col] = 0
        self._tau_prev[:] = tau0
        self._u_prev[:] = u0
        self._q_prev = None
        self._ws = self.controller.workspace

    def set_applied(self, tau: FloatArray, u: FloatArray) -> None:
        """The generalized force and command applied over the last period (an outer limiter's):
        the next step's estimate uses them."""
        self._tau_prev[:] = tau
        self._u_prev[:] = u

    def _velocity(self, q: FloatArray, t: float) -> FloatArray:
        """The backward difference (q - q_prev) / dt, as the reference's ``_velocity``."""
        if self._q_prev is None:
            return self.controller._initial_velocity
        T = float(self.fw[K.F_T])
        dt = T if self.iw[K.H_HAS_TPREV] == 0 else max(t - float(self.fw[K.F_T_PREV]), T)
        return np.asarray((q - self._q_prev) / dt, dtype=float)

    def compute(self, t: float, q: FloatArray, v: FloatArray,
                force: FloatArray | None = None) -> int:
        """The control law on arrays (no Measurement, no channel dict): the step's Pinocchio
        calls (:attr:`pinocchio_calls`) then the kernel.
        ``q`` (nq,) [rad or m], ``v`` (nv,) the velocity estimate, ``force`` (3,) the
        interaction force signal [N] if the controller reads one, all float64. Returns the
        kernel code: 0 ok (the command is :attr:`u`, the channel values
        :attr:`channel_values`, in the order of :attr:`keys`), 1 or 2 a fault (nothing
        committed; :meth:`step` holds the last command), 16 + a task status for an orientation
        chart at pi or coincident frames (:meth:`step` raises the ModelError)."""
        if self.model.data is not self._pd:  # the model's Data was replaced (a copy): rebind
            self._pd = self.model.data
            self._bind()
        self._calls(q, v)
        F = self._dummy_force if force is None else force
        try:
            code = self._kernel(t, q, v, F, *self._args)
        except TypeError:  # not float64 contiguous arrays (or t not a float): convert once
            q, v, F = (np.ascontiguousarray(x, dtype=float) for x in (q, v, F))
            code = self._kernel(float(t), q, v, F, *self._args)
        if code == _RANK_CHANGED:
            self._reports.rank(self.iw, self.fw, stacklevel=4)
            self._kernels.commit_kernel(float(t), self.iw, self.fw)
            code = 0
        return code

    @property
    def u(self) -> FloatArray:
        """The command of the last successful step (a view: copy it to keep it)."""
        return self._u

    @property
    def channel_values(self) -> FloatArray:
        """The channel values of the last successful step, in the order of :attr:`keys`."""
        return self._ch

    def _others_finite(self, sig: dict[str, Any]) -> bool:
        """Whether every signal the program does not read is finite (as the reference checks
        every signal): a one-sample float64 array by its one value, anything else by NumPy."""
        used = self._used
        for k, val in sig.items():
            if k in used:
                continue
            if val.__class__ is np.ndarray and val.size == 1 and val.dtype is _F64:
                if not math.isfinite(val.item()):
                    return False
            elif not np.isfinite(np.asarray(val)).all():
                return False
        return True

    def step(self, measurement: Measurement) -> ControlOutput:
        """``SlidingModeController.step`` for this controller (module docstring)."""
        sig = measurement.signals
        t = measurement.t
        if len(sig) != self._n_used and not self._others_finite(sig):
            return self._fault(1, fault_message(1, t))
        q = sig[self._pos]
        vel = self._vel
        if vel is None:
            if q.__class__ is not np.ndarray or q.dtype is not _F64:
                q = np.asarray(q, dtype=float)
            if not np.isfinite(q).all():
                return self._fault(1, fault_message(1, t))
            v = self._velocity(q, t)
        else:  # the kernel's entry converts what is not a contiguous float64 array (compute)
            v = sig[vel]
        F = None
        if self.force_signal is not None:
            F = sig[self.force_signal]
            if (F.__class__ is not np.ndarray or F.dtype is not _F64
                    or F.shape != (self._force_size,)):
                F = np.asarray(F, dtype=float).reshape(self._force_size)
        code = self.compute(t, q, v, F)
        if code == 0:
            if vel is None:
                self._q_prev = q
            self._last_ch = self._ch.copy()
            return self._output(self._u.copy(), keys=self.keys, values=self._last_ch)
        if code == 1:  # layout.FAULT_MEASUREMENT
            return self._fault(1, fault_message(1, t))
        if code == 2:  # layout.FAULT_COMMAND
            return self._fault(2, fault_message(2, t))
        self._reports.raise_task_error(code, self.iw, self.fw)
        raise RuntimeError(f"compiled step returned an unknown code {code}")  # pragma: no cover

    # ---- reports --------------------------------------------------------------------------------
    def _fault(self, kind: int, message: str) -> ControlOutput:
        ws = self._ws
        key = f"fault{kind}"
        if key not in ws.warned:
            warnings.warn(message, FaultWarning, stacklevel=4)
            ws.warned.add(key)
        if self._last_ch is not None:  # the channels of the last successful step
            ws.last_channels = dict(zip(self.keys, self._last_ch.tolist()))
            self._last_ch = None
        return self._output(self._u_prev.copy(), self.controller.held_channels(ws, kind))


def unsupported_reason(controller: SlidingModeController) -> str | None:
    """Why ``controller`` cannot use the compiled rigid-body step (None: it can)."""
    from ..plants.rigid_body import RigidBodyModel

    why = program.unsupported_reason(controller)
    if why is None and type(controller.model) is not RigidBodyModel:
        why = (f"model {type(controller.model).__name__} (the rigid-body step reads Pinocchio's "
               "Data: only RigidBodyModel; a ConstantInertiaModel compiles in the 1-DOF loop)")
    return why


def require_supported(controller: SlidingModeController, why: str | None = None) -> None:
    """Raise a :class:`ParameterError` naming the part the compiled step does not support."""
    why = unsupported_reason(controller) if why is None else why
    if why is not None:
        raise ParameterError("engine", "compiled", "a controller the compiled step supports",
                             hint=f"not supported: {why}; use engine='auto' or 'reference'")


def compile_step(controller: SlidingModeController, *, tau_init: Any = None,
                 required: bool = False) -> FastStep | None:
    """The compiled step of ``controller`` (state not yet reset), or None when a part is not
    supported (with ``required=True``: a :class:`ParameterError` naming that part).
    ``tau_init``: the run's initial generalized force, which must have shape (nv,)."""
    why = unsupported_reason(controller)
    if why is None and tau_init is not None and np.shape(tau_init) != (controller.nv,):
        why = f"tau_init of shape {np.shape(tau_init)} (expected ({controller.nv},))"
    if why is None:
        try:
            fast = FastStep(controller)
        except ModelError as exc:  # Pinocchio data not exposed as views (another version)
            why = str(exc)
        else:
            why = fast.verify_binding()
            if why is None:
                return fast
    if required:
        require_supported(controller, why)
    return None


class CompiledController:
    """A controller whose runs use the compiled step when it supports them.

    ``reset`` resets the controller (the reference's reset: manifold states, workspace) and
    builds this run's :class:`FastStep` (None when not supported: the run steps the reference;
    with the controller's ``engine == "compiled"`` a :class:`ParameterError` instead); ``step``
    is the compiled step or the controller's. Every other attribute is the controller's.
    """

    def __init__(self, controller: SlidingModeController) -> None:
        self.controller = controller
        self.fast: FastStep | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.controller, name)

    def reset(self, measurement: Measurement, tau_init: ArrayLike | None = None) -> None:
        c = self.controller
        c.reset(measurement, tau_init)
        ws = c.workspace
        self.fast = compile_step(c, tau_init=ws.tau_prev, required=c.engine == "compiled")
        if self.fast is not None:
            self.fast.reset(ws.tau_prev, ws.u_prev)
            self.step = self.fast.step  # type: ignore[method-assign]  # one call less a step
        else:
            self.__dict__.pop("step", None)

    def step(self, measurement: Measurement) -> ControlOutput:
        if self.fast is not None:
            return self.fast.step(measurement)
        return self.controller.step(measurement)

    def applied(self, u: ArrayLike) -> None:
        """``SlidingModeController.applied`` for the step in use (the compiled one too)."""
        c = self.controller
        c.applied(u)
        if self.fast is not None:
            ws = c.workspace
            self.fast.set_applied(ws.tau_prev, ws.u_prev)

    def channel_specs(self, n_u: int | None = None,
                      command_unit: str = "") -> dict[str, ChannelSpec]:
        return self.controller.channel_specs(n_u, command_unit)


def for_run(controller: SlidingModeController) -> SlidingModeController:
    """What a run steps: ``controller`` wrapped in a :class:`CompiledController` unless its
    ``engine`` is ``"reference"`` (typed as the controller: it has the same interface)."""
    if controller.engine == "reference":
        return controller
    return cast(SlidingModeController, CompiledController(controller))
