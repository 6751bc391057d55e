"""The compiled controller step of a physically constrained plant (the five-bar of ``fivebar-task``,
and the compound five-bar + stages plant of ``bilateral-xy``).

The controller is the same :class:`~slidingmodes.control.controller.SlidingModeController`; its
model :class:`~slidingmodes.plants.five_bar.ConstrainedRigidBodyModel` (P = N_phi M^-1,
a0 = -J~_phi J_phi' v), its handle task
:class:`~slidingmodes.plants.five_bar.PlanarFramePosition` and its actuation
:class:`~slidingmodes.control.constrained_actuation.ConstrainedActuation` encode themselves
through the engine's registries (:mod:`.encode_parts`, :mod:`.encode_tasks`), and the step is the
rigid-body step of :mod:`.step` (Pinocchio's ``crba`` and ``rnea`` into the model's Data, then
the step kernel) with the constrained model's and the actuation's blocks
(:mod:`.constrained_model`) bound into the program. :class:`ConstrainedStep` is that step: a
:class:`~.step.FastStep` whose command has the actuation's n_a components.

:class:`CompoundStep` is the same step on bilateral-xy's compound model
:class:`~slidingmodes.plants.compound.TeleoperatorModel` (the five-bar's 4 velocities, whose
Pinocchio model and Data it reads, then the stages' 2): Pinocchio's calls on the first nm
velocities, the kernel on all nv (the model's blocks pad M, P, n and the frames,
:mod:`.constrained_model`), its ``HandleTask`` and ``TeleoperatorActuation``, and the bilateral
couplings whose coordinates have the handle task as a term, which read the scalar signals
(F_h, F_e per axis, their ``@integral``) passed in the kernel's ``F`` as the compiled world loop
passes them.

Covered (:func:`unsupported_reason` names the rest): one level (the compiled hierarchy forms a
lower level's torque through M, which needs P = M^-1) of any supported manifolds on supported
task maps built on the controller's model, every supported estimator, law and bound, a
``ConstrainedActuation`` (or a direct / gain actuation) under a plain ``SlidingModeController``;
on a ``TeleoperatorModel`` (whose five-bar is a ``ConstrainedRigidBodyModel`` without the
gravity-only feedforward) the same with a ``TeleoperatorActuation``, ``HandleTask`` and the
couplings on it. Not covered: more levels, a ``LimitedController``.

Where it runs: :func:`for_run` is :func:`.step.for_run` with this step for a constrained or
compound model; the assembler (:mod:`.simulate`) calls it, so a default ``fivebar-task`` run and
each site's controller of a default ``bilateral-xy`` run (the Python sites' loop) step this one.

The step agrees with the Python controller to rounding (tests/test_engine_constrained_step.py,
tests/test_engine_constrained_compound.py): P, a0, L and J~ to ~1e-15 relative, the commands and
channels to ~1e-12; on the compound model the sliding variables to ~1e-15 and the commands to
~1e-8 of their scale (its level is ill-conditioned: the stages' inverse masses beside the
handle's, mass ratio ~1e7). Defined differences: those of :mod:`.step`, and an exactly
singular S_p J_phi^T gives fault 2 (the command held) where the Python actuation raises
numpy's ``LinAlgError``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ..control.controller import ControlOutput, SlidingModeController
from ..core.types import FloatArray, Measurement
from ..errors import ModelError
from . import layout as K
from . import program
from .constrained_model import block_offsets
from .step import CompiledController, FastStep, require_supported
from .step import for_run as step_for_run


def unsupported_reason(controller: SlidingModeController) -> str | None:
    """Why the constrained step does not cover ``controller`` (None: it does)."""
    from ..plants.compound import TeleoperatorModel
    from ..plants.five_bar import ConstrainedRigidBodyModel

    if type(controller.model) not in (ConstrainedRigidBodyModel, TeleoperatorModel):
        return (f"model {type(controller.model).__name__} (the constrained step needs a "
                "ConstrainedRigidBodyModel or a TeleoperatorModel)")
    return program.unsupported_reason(controller)


class ConstrainedStep(FastStep):
    """:class:`~.step.FastStep` on a constrained model: n_a commands (module docstring)."""

    def __init__(self, controller: SlidingModeController) -> None:
        super().__init__(controller)
        iw, fw = self.iw, self.fw
        self.n_u = n_u = int(iw[K.H_NU])
        self._u = fw[iw[K.H_F_U]:iw[K.H_F_U] + n_u]
        self._u_prev = fw[iw[K.H_F_U_PREV]:iw[K.H_F_U_PREV] + n_u]

    def terms(self) -> dict[str, FloatArray]:
        """The constrained model's terms of the last evaluation (views into the workspace):
        phi (m,), J (m, nm), Jdot_v (m,), L (m, m), Jt = J~ (nm, m), a0 (nm,), P (nv, nv), the
        names of :class:`~slidingmodes.plants.five_bar.ConstraintTerms` (nm: the five-bar's
        velocities, nv on a ``ConstrainedRigidBodyModel``)."""
        iw, fw, nv = self.iw, self.fw, self.nv
        cb = int(iw[K.H_CONSTRAINED])
        m, nm = int(iw[cb + K.CB_M]), int(iw[cb + K.CB_NM])
        o_phi, o_J, o_jd, o_L, o_Jt, _, o_a0, _, _, _ = block_offsets(int(iw[cb + K.CB_F]), m, nm)
        oP = int(iw[K.H_F_P])
        return {"phi": fw[o_phi:o_phi + m], "J": fw[o_J:o_J + m * nm].reshape(m, nm),
                "Jdot_v": fw[o_jd:o_jd + m], "L": fw[o_L:o_L + m * m].reshape(m, m),
                "Jt": fw[o_Jt:o_Jt + nm * m].reshape(nm, m), "a0": fw[o_a0:o_a0 + nm],
                "P": fw[oP:oP + nv * nv].reshape(nv, nv)}


class CompoundStep(ConstrainedStep):
    """:class:`ConstrainedStep` on a ``TeleoperatorModel`` (bilateral-xy's central controller):
    Pinocchio's calls and the Data's buffers on the five-bar's first nm velocities, the step on
    all nv (the model block pads M, P, n; module docstring), and the scalar signals its
    couplings read passed in ``F`` (value ``F[2 j]``, presence ``F[2 j + 1]``, as the compiled
    world loop passes them)."""

    def __init__(self, controller: SlidingModeController) -> None:
        model: Any = controller.model
        self._nm = nm = int(model.nm)
        self._scalars = program.encode(controller).scalars
        self._F = np.zeros(max(2 * len(self._scalars), 1))
        super().__init__(controller)
        crba, rnea = self._crba, self._rnea
        self._crba = lambda pm, d, q, conv: crba(pm, d, q[:nm], conv)
        self._rnea = lambda pm, d, q, v, a: rnea(pm, d, q[:nm], v[:nm], a)
        self._zero = np.zeros(nm)

    @contextlib.contextmanager
    def _on_master(self) -> Iterator[None]:
        """The program's header and this step's nv on the five-bar's nm velocities (what the
        rigid-body checks of :class:`~.step.FastStep` read), restored after."""
        iw, nv = self.iw, self.nv
        iw[K.H_NV] = iw[K.H_NQ] = self.nv = self._nm
        try:
            yield
        finally:
            iw[K.H_NV] = iw[K.H_NQ] = self.nv = nv

    def _bind(self) -> None:
        nv = self.nv
        self.nv = self._nm  # the Data's buffers have the five-bar's shapes
        try:
            super()._bind()
        finally:
            self.nv = nv

    def check_binding(self, q: FloatArray, v: FloatArray) -> float:
        """:meth:`~.step.FastStep.check_binding` on the five-bar's velocities (the first nm)."""
        nm = self._nm
        with self._on_master():
            return super().check_binding(np.asarray(q)[:nm], np.asarray(v)[:nm])

    def verify_binding(self) -> str | None:
        with self._on_master():
            return super().verify_binding()

    def step(self, measurement: Measurement) -> ControlOutput:
        sig = measurement.signals
        F = self._F
        for j, name in enumerate(self._scalars):
            x = sig.get(name)
            if x is None:
                F[2 * j] = F[2 * j + 1] = 0.0
            else:  # the loop's (1,) arrays read directly
                F[2 * j] = (x[0] if x.__class__ is np.ndarray and x.shape == (1,)
                            else float(np.asarray(x).ravel()[0]))
                F[2 * j + 1] = 1.0
        return super().step(measurement)

    def compute(self, t: float, q: FloatArray, v: FloatArray,
                force: FloatArray | None = None) -> int:
        return super().compute(t, q, v, self._F if force is None else force)


def compile_constrained_step(controller: SlidingModeController, *,
                             tau_init: Any = None) -> ConstrainedStep | None:
    """The constrained step of ``controller`` (state not yet reset), or None when
    :func:`unsupported_reason` names a part it does not cover or Pinocchio's buffers cannot be
    read in place (checked once, as :func:`~.step.compile_step` does)."""
    if unsupported_reason(controller) is not None:
        return None
    if tau_init is not None and np.shape(tau_init) != (controller.nv,):
        return None
    from ..plants.compound import TeleoperatorModel

    try:
        fast = (CompoundStep(controller) if type(controller.model) is TeleoperatorModel
                else ConstrainedStep(controller))
    except ModelError:
        return None
    return fast if fast.verify_binding() is None else None


class CompiledConstrainedController(CompiledController):
    """:class:`~.step.CompiledController` whose runs use the :class:`ConstrainedStep` when it
    covers the controller (else the controller's own step)."""

    def reset(self, measurement: Measurement, tau_init: ArrayLike | None = None) -> None:
        c = self.controller
        c.reset(measurement, tau_init)
        ws = c.workspace
        self.fast = compile_constrained_step(c, tau_init=ws.tau_prev)
        if self.fast is None and c.engine == "compiled":
            why = unsupported_reason(c) or "Pinocchio's buffers cannot be read in place"
            require_supported(c, why)
        if self.fast is not None:
            self.fast.reset(ws.tau_prev, ws.u_prev)


def for_run(controller: SlidingModeController) -> SlidingModeController:
    """What a run steps (:func:`.step.for_run` for every controller, and the constrained step
    for a constrained model): ``controller`` itself when its ``engine`` is ``"reference"``, a
    :class:`CompiledConstrainedController` when its model is a ``ConstrainedRigidBodyModel``,
    else :func:`.step.for_run`'s :class:`~.step.CompiledController` (typed as the controller:
    the same interface)."""
    from ..plants.compound import TeleoperatorModel
    from ..plants.five_bar import ConstrainedRigidBodyModel

    if (controller.engine == "reference"
            or type(controller.model) not in (ConstrainedRigidBodyModel, TeleoperatorModel)):
        return step_for_run(controller)
    return cast(SlidingModeController, CompiledConstrainedController(controller))
