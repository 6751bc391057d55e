"""slidingmodes: sliding-mode control of constrained mechanical multibody systems.

Every control objective is a sliding manifold sigma = 0, and one controller structure enforces
them all (Sabanovic, "Sliding Modes in Constrained Systems Control"). The public API:

* plants: :class:`Axis1D`, :class:`PiezoStack`, :class:`RigidBodyPlant` (Pinocchio, URDF,
  example-robot-data), the five-bar in :mod:`slidingmodes.plants.five_bar`;
* manifolds: :class:`TrackingManifold` over task maps (:class:`JointTask`, frame tasks in
  :mod:`slidingmodes.manifolds.frame`), :class:`ForceLimitedTracking`, virtual constraints,
  interaction and bilateral manifolds in :mod:`slidingmodes.manifolds`;
* control: :class:`SlidingModeController` with priority :class:`Level` s, reaching laws
  (:class:`Linear`, :class:`SampledLinear`, :class:`FiniteTime`, :class:`Relay`,
  :class:`BoundaryLayerRelay`), estimators (:class:`ExactModel`, :class:`NoEstimate`,
  :class:`EquivalentControlEstimate`, :class:`DisturbanceObserver`), actuation and bounds;
* simulation: :func:`simulate` (sampled data) and :func:`simulate_continuous`, :class:`Sensor`,
  :class:`Timing`, :class:`Trajectory`; scenarios through :func:`get_scenario`.
"""

# The names below are imported when first used (PEP 562): `import slidingmodes.cli` (the command
# line's start, and its Ctrl-C handling) does not pay for Pinocchio, numba and the engine.
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .control.actuation import Actuation, DirectActuation, GainActuation
    from .control.controller import ControlOutput, Level, SlidingModeController
    from .control.estimators import (
        DisturbanceObserver,
        EquivalentControlEstimate,
        ExactModel,
        NoEstimate,
        TaskDisturbanceObserver,
    )
    from .control.hierarchy import solve_hierarchy
    from .control.reaching import (
        BoundaryLayerRelay,
        FiniteTime,
        Linear,
        ReachingLaw,
        Relay,
        SampledLinear,
        SuperTwisting,
    )
    from .control.saturation import ClipSaturation, NormSaturation, NoSaturation
    from .core.model import Context, ControlModel, ModelState, TaskMap
    from .core.trajectory import Trajectory
    from .core.types import Measurement
    from .engine import simulate
    from .environment.contact import UnilateralSpring
    from .environment.frame_contact import Table
    from .errors import (
        ConfigError,
        FaultWarning,
        ModelError,
        ParameterError,
        RankLossWarning,
        SlidingModesError,
        UnknownNameError,
    )
    from .experiment.files import builtin_names as scenario_names
    from .experiment.files import load_builtin as get_scenario
    from .manifolds.base import Manifold, ManifoldEval
    from .manifolds.force_limit import ForceLimitedTracking
    from .manifolds.tracking import JointTask, TrackingManifold
    from .plants.axis import Axis1D
    from .plants.base import Plant
    from .plants.models import ConstantInertiaModel, LinearForce
    from .plants.piezo import PiezoStack
    from .plants.rigid_body import RigidBodyModel, RigidBodyPlant, load_robot, load_urdf
    from .references import Circle, Constant, Ramp, Reference, Sinusoid, Waypoints
    from .sim.sampling import Timing
    from .sim.sensors import Sensor
    from .sim.simulate import simulate_continuous
    from .sim.world import OneDofWorld, World

_LAZY: dict[str, tuple[str, str]] = {
    "Actuation": (".control.actuation", "Actuation"),
    "Axis1D": (".plants.axis", "Axis1D"),
    "BoundaryLayerRelay": (".control.reaching", "BoundaryLayerRelay"),
    "Circle": (".references", "Circle"),
    "ClipSaturation": (".control.saturation", "ClipSaturation"),
    "ConfigError": (".errors", "ConfigError"),
    "Constant": (".references", "Constant"),
    "ConstantInertiaModel": (".plants.models", "ConstantInertiaModel"),
    "Context": (".core.model", "Context"),
    "ControlModel": (".core.model", "ControlModel"),
    "ControlOutput": (".control.controller", "ControlOutput"),
    "DirectActuation": (".control.actuation", "DirectActuation"),
    "DisturbanceObserver": (".control.estimators", "DisturbanceObserver"),
    "EquivalentControlEstimate": (".control.estimators", "EquivalentControlEstimate"),
    "ExactModel": (".control.estimators", "ExactModel"),
    "FaultWarning": (".errors", "FaultWarning"),
    "FiniteTime": (".control.reaching", "FiniteTime"),
    "ForceLimitedTracking": (".manifolds.force_limit", "ForceLimitedTracking"),
    "GainActuation": (".control.actuation", "GainActuation"),
    "JointTask": (".manifolds.tracking", "JointTask"),
    "Level": (".control.controller", "Level"),
    "Linear": (".control.reaching", "Linear"),
    "LinearForce": (".plants.models", "LinearForce"),
    "Manifold": (".manifolds.base", "Manifold"),
    "ManifoldEval": (".manifolds.base", "ManifoldEval"),
    "Measurement": (".core.types", "Measurement"),
    "ModelError": (".errors", "ModelError"),
    "ModelState": (".core.model", "ModelState"),
    "NoEstimate": (".control.estimators", "NoEstimate"),
    "NoSaturation": (".control.saturation", "NoSaturation"),
    "NormSaturation": (".control.saturation", "NormSaturation"),
    "OneDofWorld": (".sim.world", "OneDofWorld"),
    "ParameterError": (".errors", "ParameterError"),
    "PiezoStack": (".plants.piezo", "PiezoStack"),
    "Plant": (".plants.base", "Plant"),
    "Ramp": (".references", "Ramp"),
    "RankLossWarning": (".errors", "RankLossWarning"),
    "ReachingLaw": (".control.reaching", "ReachingLaw"),
    "Reference": (".references", "Reference"),
    "Relay": (".control.reaching", "Relay"),
    "RigidBodyModel": (".plants.rigid_body", "RigidBodyModel"),
    "RigidBodyPlant": (".plants.rigid_body", "RigidBodyPlant"),
    "SampledLinear": (".control.reaching", "SampledLinear"),
    "Sensor": (".sim.sensors", "Sensor"),
    "Sinusoid": (".references", "Sinusoid"),
    "SlidingModeController": (".control.controller", "SlidingModeController"),
    "SlidingModesError": (".errors", "SlidingModesError"),
    "SuperTwisting": (".control.reaching", "SuperTwisting"),
    "Table": (".environment.frame_contact", "Table"),
    "TaskDisturbanceObserver": (".control.estimators", "TaskDisturbanceObserver"),
    "TaskMap": (".core.model", "TaskMap"),
    "Timing": (".sim.sampling", "Timing"),
    "TrackingManifold": (".manifolds.tracking", "TrackingManifold"),
    "Trajectory": (".core.trajectory", "Trajectory"),
    "UnilateralSpring": (".environment.contact", "UnilateralSpring"),
    "UnknownNameError": (".errors", "UnknownNameError"),
    "Waypoints": (".references", "Waypoints"),
    "World": (".sim.world", "World"),
    "get_scenario": (".experiment.files", "load_builtin"),
    "load_robot": (".plants.rigid_body", "load_robot"),
    "load_urdf": (".plants.rigid_body", "load_urdf"),
    "scenario_names": (".experiment.files", "builtin_names"),
    "simulate": (".engine", "simulate"),
    "simulate_continuous": (".sim.simulate", "simulate_continuous"),
    "solve_hierarchy": (".control.hierarchy", "solve_hierarchy"),
}


def __getattr__(name: str) -> object:
    """Import a public name on first use (``from slidingmodes import simulate`` works as usual)."""
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'slidingmodes' has no attribute '{name}'") from None
    import importlib

    value = getattr(importlib.import_module(module, __name__), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__version__ = "0.1.0"

__all__ = [
    "Actuation",
    "Axis1D",
    "BoundaryLayerRelay",
    "Circle",
    "ClipSaturation",
    "ConfigError",
    "Constant",
    "ConstantInertiaModel",
    "Context",
    "ControlModel",
    "ControlOutput",
    "DirectActuation",
    "DisturbanceObserver",
    "EquivalentControlEstimate",
    "ExactModel",
    "FaultWarning",
    "FiniteTime",
    "ForceLimitedTracking",
    "GainActuation",
    "JointTask",
    "Level",
    "Linear",
    "LinearForce",
    "Manifold",
    "ManifoldEval",
    "Measurement",
    "ModelError",
    "ModelState",
    "NoEstimate",
    "NoSaturation",
    "NormSaturation",
    "OneDofWorld",
    "ParameterError",
    "PiezoStack",
    "Plant",
    "Ramp",
    "RankLossWarning",
    "ReachingLaw",
    "Reference",
    "Relay",
    "RigidBodyModel",
    "RigidBodyPlant",
    "SampledLinear",
    "Sensor",
    "Sinusoid",
    "SlidingModeController",
    "SlidingModesError",
    "SuperTwisting",
    "Table",
    "TaskDisturbanceObserver",
    "TaskMap",
    "Timing",
    "TrackingManifold",
    "Trajectory",
    "UnilateralSpring",
    "UnknownNameError",
    "Waypoints",
    "World",
    "__version__",
    "get_scenario",
    "load_robot",
    "load_urdf",
    "scenario_names",
    "simulate",
    "simulate_continuous",
    "solve_hierarchy",
]
