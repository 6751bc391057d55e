"""The compiled controller step of a physically constrained plant (the five-bar of ``fivebar-task``).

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

Covered (:func:`unsupported_reason` names the rest): one level (the compiled hierarchy forms a
lower level's torque through M, which needs P = M^-1) of any supported manifolds on supported
task maps built on the controller's model, every supported estimator, law and bound, a
``ConstrainedActuation`` (or a direct / gain actuation) under a plain ``SlidingModeController``.
Not covered: the teleoperator's ``TeleoperatorModel`` / ``HandleTask`` / ``TeleoperatorActuation``
(bilateral-xy: a compound model whose Pinocchio part has fewer velocities than the controller).

Where it runs: :func:`for_run` is :func:`.step.for_run` with this step for a constrained model;
the assembler (:mod:`.simulate`) calls it, so a default ``fivebar-task`` run steps this one.

The step agrees with the Python controller to rounding (tests/test_engine_constrained_step.py):
P, a0, L and J~ to ~1e-15 relative, the commands and channels to ~1e-12. Defined differences:
those of :mod:`.step`, and an exactly singular S_p J_phi^T gives fault 2 (the command held)
where the Python actuation raises numpy's ``LinAlgError``.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ..control.controller import SlidingModeController
from ..core.types import FloatArray, Measurement
from ..errors import ModelError
from . import layout as K
from . import program
from .constrained_model import block_offsets
from .step import CompiledController, FastStep, require_supported
from .step import for_run as step_for_run


def unsupported_reason(controller: SlidingModeController) -> str | None:
    """Why the constrained step does not cover ``controller`` (None: it does)."""
    from ..plants.five_bar import ConstrainedRigidBodyModel

    if type(controller.model) is not ConstrainedRigidBodyModel:
        return (f"model {type(controller.model).__name__} (the constrained step needs a "
                "ConstrainedRigidBodyModel)")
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
        phi (m,), J (m, nv), Jdot_v (m,), L (m, m), Jt = J~ (nv, m), a0 (nv,), P (nv, nv), the
        names of :class:`~slidingmodes.plants.five_bar.ConstraintTerms`."""
        iw, fw, nv = self.iw, self.fw, self.nv
        cb = int(iw[K.H_CONSTRAINED])
        m = int(iw[cb + K.CB_M])
        o_phi, o_J, o_jd, o_L, o_Jt, _, o_a0, _, _, _ = block_offsets(int(iw[cb + K.CB_F]), m, nv)
        oP = int(iw[K.H_F_P])
        return {"phi": fw[o_phi:o_phi + m], "J": fw[o_J:o_J + m * nv].reshape(m, nv),
                "Jdot_v": fw[o_jd:o_jd + m], "L": fw[o_L:o_L + m * m].reshape(m, m),
                "Jt": fw[o_Jt:o_Jt + nv * m].reshape(nv, m), "a0": fw[o_a0:o_a0 + nv],
                "P": fw[oP:oP + nv * nv].reshape(nv, nv)}


def compile_constrained_step(controller: SlidingModeController, *,
                             tau_init: Any = None) -> ConstrainedStep | None:
    """The constrained step of ``controller`` (state not yet reset), or None when
    :func:`unsupported_reason` names a part it does not cover or Pinocchio's buffers cannot be
    read in place (checked once, as :func:`~.step.compile_step` does)."""
    if unsupported_reason(controller) is not None:
        return None
    if tau_init is not None and np.shape(tau_init) != (controller.nv,):
        return None
    try:
        fast = ConstrainedStep(controller)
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
    from ..plants.five_bar import ConstrainedRigidBodyModel

    if controller.engine == "reference" or type(controller.model) is not ConstrainedRigidBodyModel:
        return step_for_run(controller)
    return cast(SlidingModeController, CompiledConstrainedController(controller))
