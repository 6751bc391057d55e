"""What :func:`~slidingmodes.experiment.build.build_experiment` returns: typed, inspectable parts.

Three shapes, one per kind of experiment:

* :class:`BuiltRun` -- a single plant (1-DOF, robot, URDF, five-bar): one controller, simulated
  by :func:`~slidingmodes.sim.simulate.simulate`;
* :class:`BuiltSites` -- a compound plant (teleoperation): the controller sites over the link,
  simulated by :func:`~slidingmodes.sim.link.simulate_sites`, with the couplings, operators,
  walls and force bounds the presets read;
* :class:`BuiltCases` -- an experiment with ``[[cases]]``: one :class:`BuiltCase` per enabled
  case, each built (a :class:`BuiltRun` or :class:`BuiltSites`), run one after the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..control.actuation import Actuation
from ..control.controller import Level, SlidingModeController
from ..core.model import ControlModel
from ..core.trajectory import Trajectory
from ..core.types import FloatArray
from ..environment.contact import UnilateralSpring
from ..environment.frame_contact import Table
from ..environment.operator import Operator
from ..plants.base import Plant
from ..sim.bilateral_world import CoupledAxesWorld, TeleoperatorWorld
from ..sim.link import Link, Site
from ..sim.sampling import Timing
from ..sim.sensors import Sensor
from ..sim.world import World
from .build_couplings import Coupling
from .build_devices import CompoundPlant
from .schema import Experiment


@dataclass
class BuiltParts:
    """What every built experiment has (nothing has run).

    Attributes:
        model: the controller's model. world: the simulated world. controller: the (first)
        controller. actuation: its actuation. sensors: the sensors. timing: control period,
        integration step and duration [s]. tau_init: the generalized force applied before
        t = 0 [N or N m], (nv,). levels: the controller's levels. base_dir: the folder relative
        paths of the file are relative to.
    """

    model: ControlModel
    world: World
    controller: SlidingModeController
    actuation: Actuation
    sensors: list[Sensor]
    timing: Timing
    tau_init: FloatArray
    levels: list[Level]
    base_dir: Path


@dataclass
class BuiltRun(BuiltParts):
    """A single-plant experiment; ``table``: the robot's table (None without one)."""

    plant: Plant
    table: Table | None = None


@dataclass
class BuiltSites(BuiltParts):
    """A compound-plant (teleoperation) experiment.

    Attributes:
        plant: the devices. sites: the controller sites (one central site, or master and slave
        sides). link: the link between the sides. couplings: the built ``teleoperation``
        objectives. operators, walls: by device name. bounds: each device's force bound [N or
        N m]. design: the design-rule figures checked per teleoperation objective.
    """

    plant: CompoundPlant
    world: CoupledAxesWorld | TeleoperatorWorld
    sites: list[Site]
    link: Link
    couplings: list[Coupling]
    operators: dict[str, Operator]
    walls: dict[str, UnilateralSpring]
    bounds: list[float]
    design: list[dict[str, float]] = field(default_factory=list)


@dataclass
class BuiltCase:
    """One enabled case of an experiment with ``[[cases]]``: its name, channel prefix, its own
    experiment and parts; ``trajectory`` is set once it has run."""

    name: str
    prefix: str
    experiment: Experiment
    parts: BuiltRun | BuiltSites
    trajectory: Trajectory | None = None


@dataclass
class BuiltCases:
    """An experiment with ``[[cases]]``: every enabled case, built."""

    cases: list[BuiltCase]
    base_dir: Path


Built = BuiltRun | BuiltSites | BuiltCases
