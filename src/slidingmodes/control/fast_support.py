"""Which controllers the compiled step supports (:mod:`.fast_step`), and why not.

The check is by the *exact type* of each part (a subclass may override behaviour and stays on
the reference step), and it imports nothing heavy: a controller that is not supported costs no
numba import. See :mod:`.fast_step` for the list of supported parts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .controller import SlidingModeController


def reference_terms(ref: Any, path: str) -> list[Any] | str:
    """The reference flattened into supported terms, or the reason it is not supported."""
    from ..references import Circle, Constant, Ramp, Sinusoid, SumReference, Waypoints

    if type(ref) is SumReference:
        out: list[Any] = []
        for i, p in enumerate(ref.parts):
            sub = reference_terms(p, f"{path}.parts[{i}]")
            if isinstance(sub, str):
                return sub
            out += sub
        if any(term.dim != ref.dim for term in out):
            return f"{path}: a sum of references of different dimensions"
        return out
    if type(ref) in (Constant, Sinusoid, Circle, Ramp):
        return [ref]
    if type(ref) is Waypoints:
        c = np.asarray(ref._spline.c)
        m = ref.times.size
        if c.shape != (4, m - 1, ref.dim) or not np.array_equal(ref._spline.x, ref.times):
            return f"{path}: a Waypoints spline of unexpected form"
        return [ref]
    return f"{path}: reference {type(ref).__name__}"


def _task_reason(task: Any, controller: Any, path: str) -> str | None:
    from ..manifolds.frame import FrameOrientation, FramePose, FramePosition
    from ..manifolds.tracking import JointTask
    from ..manifolds.virtual_constraint import AxisAlignment, FrameDistance, PointOnPlane

    nv = controller.nv
    if type(task) is JointTask:
        if task._J.shape != (task.dim, nv):
            return f"{path}: a JointTask built for nv = {task._J.shape[1]} (model nv = {nv})"
        return None
    parts: tuple[Any, ...]
    if type(task) is FramePose:
        parts = (task.position, task.orientation)
    elif type(task) in (FramePosition, FrameOrientation, PointOnPlane, FrameDistance, AxisAlignment):
        parts = (task,)
    else:
        return f"{path}: task map {type(task).__name__}"
    for p in parts:
        if p.model is not controller.model:
            return f"{path}: a task map built on another model than the controller's"
    return None


def _law_reason(law: Any, k: int, path: str) -> str | None:
    from .reaching import BoundaryLayerRelay, FiniteTime, Linear, Relay

    if type(law) is FiniteTime:
        return None
    gains: tuple[Any, ...]
    if type(law) is Linear:
        gains = (law.D,)
    elif type(law) is Relay:
        gains = (law.K,)
    elif type(law) is BoundaryLayerRelay:
        gains = (law.K, law.phi)
    else:
        return f"{path}: reaching law {type(law).__name__}"
    if any(g.size not in (1, k) for g in gains):
        return f"{path}: gains of size {[g.size for g in gains]} for a level of dimension {k}"
    return None


def unsupported_reason(controller: SlidingModeController) -> str | None:
    """Why ``controller`` cannot use the compiled step (None: it can)."""
    from ..manifolds.interaction import (
        CompliantForceTracking,
        CompliantMotion,
        ForceTracking,
        InteractionManifold,
    )
    from ..manifolds.tracking import TrackingManifold
    from ..plants.rigid_body import RigidBodyModel
    from .actuation import DirectActuation, GainActuation
    from .estimators import DisturbanceObserver, EquivalentControlEstimate, ExactModel, NoEstimate
    from .saturation import ClipSaturation, NormSaturation, NoSaturation

    if controller.period is None:
        return "a continuous-time controller (the compiled step is eq. (8), discrete time)"
    model = controller.model
    if type(model) is not RigidBodyModel:
        return f"model {type(model).__name__} (only RigidBodyModel)"
    if controller.velocity_signal is None and model.nq != model.nv:
        return "a differenced velocity on a configuration space with nq != nv"
    if type(controller.estimator) not in (ExactModel, NoEstimate, EquivalentControlEstimate,
                                          DisturbanceObserver):
        return f"estimator {type(controller.estimator).__name__}"
    act = controller.actuation
    if type(act) not in (DirectActuation, GainActuation):
        return f"actuation {type(act).__name__}"
    if type(act) is GainActuation and act.gain.size not in (1, model.nv):
        return f"a GainActuation with {act.gain.size} gains for nv = {model.nv}"
    sat = act.saturation
    if type(sat) not in (NoSaturation, NormSaturation, ClipSaturation):
        return f"saturation {type(sat).__name__}"
    if type(sat) is ClipSaturation and (sat.lower.size not in (1, model.nv)
                                        or sat.upper.size not in (1, model.nv)):
        return "a ClipSaturation whose bounds do not match the commands"
    interaction = (InteractionManifold, CompliantMotion, ForceTracking, CompliantForceTracking)
    force_signals = set()
    for li, (lv, law) in enumerate(zip(controller.levels, controller.laws)):
        why = _law_reason(law, lv.dim, f"levels[{li}].law")
        if why:
            return why
        manifolds: list[Any] = list(lv.manifolds)
        for mi, m in enumerate(manifolds):
            path = f"levels[{li}].manifolds[{mi}]"
            if type(m) not in (TrackingManifold, *interaction):
                return f"{path}: manifold {type(m).__name__}"
            why = _task_reason(m.task, controller, f"{path}.task")
            if why:
                return why
            refs = [(m.reference, f"{path}.reference")]
            if type(m) in interaction:
                force_signals.add(m.force_signal)
                if m.force_reference is not None:
                    refs.append((m.force_reference, f"{path}.force_reference"))
            for ref, rpath in refs:
                terms = reference_terms(ref, rpath)
                if isinstance(terms, str):
                    return terms
    if len(force_signals) > 1:
        return f"interaction manifolds on several force signals {sorted(force_signals)}"
    return None
