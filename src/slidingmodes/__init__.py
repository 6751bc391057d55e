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
