"""Schema of the controller table of experiment files: model, estimator, actuation, bounds."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, PositiveFloat, field_validator, model_validator

from .schema_base import Spec, Vec, f


# ------------------------------------------------------------------------- controller parts
class ExactSpec(Spec):
    type: Literal["exact"]


class NoEstimateSpec(Spec):
    type: Literal["none"]


class EqControlSpec(Spec):
    """Low-pass equivalent-control estimate (A.6); g = inf is the previous-sample eq. (8)."""

    type: Literal["equivalent_control"]
    g: float = f(math.inf, "rad/s", "bandwidth (inf: eq. (8))", gt=0)
    feedforward: bool = f(True, "1", "use the model's known forces")
    include_drift: bool = f(False, "1", "feed the known drift forward (task observer)")


class TaskObserverSpec(Spec):
    type: Literal["task_observer"]
    g: float = f(..., "rad/s", "bandwidth", gt=0)
    feedforward: bool = f(True, "1", "use the model's known forces")


class DobSpec(Spec):
    """Joint-level disturbance observer, eq. (7)."""

    type: Literal["disturbance_observer"]
    g: float = f(..., "rad/s", "bandwidth", gt=0)
    feedforward: bool = f(True, "1", "use the model's known forces")


def _chosen(choice: str, options: dict[str, Any]) -> None:
    if choice not in options:
        raise ValueError(f"choice '{choice}' is not one of the options "
                         f"({', '.join(sorted(options)) or 'none given'})")


class SelectEstimatorSpec(Spec):
    """One of several estimators, chosen by key (``choice = "${estimator}"`` lets one string
    parameter switch between tables with different fields)."""

    type: Literal["select"]
    choice: str = f(..., "1", "the key of the option to use")
    options: dict[str, EstimatorSpec] = f(..., "1", "the estimators to choose from, by key")

    @model_validator(mode="after")
    def _known(self) -> SelectEstimatorSpec:
        _chosen(self.choice, self.options)
        return self


EstimatorSpec = Annotated[
    ExactSpec | NoEstimateSpec | EqControlSpec | TaskObserverSpec | DobSpec | SelectEstimatorSpec,
    Field(discriminator="type"),
]
SelectEstimatorSpec.model_rebuild()


class NoSat(Spec):
    type: Literal["none"]


class NormSat(Spec):
    type: Literal["norm"]
    bound: float = f(..., "unit of the command", "norm bound, eq. (6)", gt=0)


class ClipSat(Spec):
    type: Literal["clip"]
    lower: Vec = f(..., "unit of the command", "lower bounds")
    upper: Vec = f(..., "unit of the command", "upper bounds")


class EffortSat(Spec):
    """Clip to the plant's actuator bounds: a closed chain's ``tau_max`` (five-bar), else the
    robot's URDF effort limits."""

    type: Literal["effort"]


class SelectSatSpec(Spec):
    """One of several saturations, chosen by key (as :class:`SelectEstimatorSpec`)."""

    type: Literal["select"]
    choice: str = f(..., "1", "the key of the option to use")
    options: dict[str, SatSpec] = f(..., "1", "the saturations to choose from, by key")

    @model_validator(mode="after")
    def _known(self) -> SelectSatSpec:
        _chosen(self.choice, self.options)
        return self


SatSpec = Annotated[NoSat | NormSat | ClipSat | EffortSat | SelectSatSpec,
                    Field(discriminator="type")]
SelectSatSpec.model_rebuild()


class DirectActuation(Spec):
    type: Literal["direct"]
    saturation: SatSpec = Field(default_factory=lambda: NoSat(type="none"))


class GainActuation(Spec):
    type: Literal["gain"]
    gain: Vec | Literal["plant"] = f("plant", "unit of tau per unit of u",
                                     "input gain (plant: the plant's nominal gain)")
    saturation: SatSpec = Field(default_factory=lambda: NoSat(type="none"))


class ConstrainedActuationSpec(Spec):
    """Only the actuated joints of a closed chain (physics notes E.4)."""

    type: Literal["constrained"]
    saturation: SatSpec = Field(default_factory=lambda: NoSat(type="none"))


ActuationSpec = Annotated[
    DirectActuation | GainActuation | ConstrainedActuationSpec, Field(discriminator="type")
]


class ModelSpec(Spec):
    mass_scale: PositiveFloat | dict[str, PositiveFloat] = f(
        1.0, "1", "nominal inertia / true inertia; a compound plant may give it per device, "
        "by name or pattern ({ m = 1.0, \"s*\" = 1.0 }; 1 for a device not matched)")
    feedforward: Literal["full", "gravity", "none"] = f(
        "full", "1", "rigid bodies: known forces fed forward")
    stiffness_feedforward: bool = f(True, "1", "PZT: feed the nominal stiffness forward")


class ControllerSpec(Spec):
    model: ModelSpec = Field(default_factory=ModelSpec)
    estimator: EstimatorSpec = Field(default_factory=lambda: EqControlSpec(
        type="equivalent_control"))
    actuation: ActuationSpec = Field(default_factory=lambda: DirectActuation(type="direct"))
    position_signal: str = f("q", "1", "measured positions")
    velocity_signal: str | None = f(None, "1", "measured velocity (none: differenced)")
    command_names: list[str] | None = f(None, "1", "channel names of the commands")
    torque_names: list[str] | None = f(None, "1", "channel names of the applied forces")
    initial_force: Literal["hold", "zero", "model"] | list[float] = f(
        "hold", "N or N m", "generalized force applied before t = 0 (hold: what holds the true "
        "plant still; model: the controller model's known forces n(q_0, v_0); zero)")
    rank_tol: float = f(1e-8, "1", "rank-loss threshold (relative)", gt=0)
    damping: float = f(1e-4, "1", "damping of a rank-deficient level (relative)", gt=0)
    engine: Literal["auto", "compiled", "reference"] = f(
        "auto", "1", "controller step: compiled when supported (auto), required, or Python")

    @field_validator("velocity_signal")
    @classmethod
    def _none(cls, v: str | None) -> str | None:
        return v or None  # TOML has no null: "" means none
