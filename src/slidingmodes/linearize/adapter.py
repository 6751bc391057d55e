"""The ONE place where the linear analysis gets a scenario's built parts.

A scenario (a built-in name or a file) is resolved as ``run`` resolves it
(:func:`~slidingmodes.experiment.files.resolve_scenario`), its parameters validated as ``--set``
values are, and its experiment built (:func:`~slidingmodes.experiment.build.build_experiment`,
the typed :class:`~slidingmodes.experiment.built.BuiltRun` / ``BuiltSites``). Two studies are
read through their own definitions: ``boundary-layer`` (one law at one period, built by the
study's ``build_law``, read from its home's ``preset.py`` as the loader reads ``STUDY``) and
``bilateral-delay`` (the ``bilateral-1dof`` experiment split over a link whose delay is the
``delay`` override). When scenarios are reorganized, only this module changes.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..control.controller import SlidingModeController
from ..core.results import ScenarioParams
from ..core.types import FloatArray
from ..errors import ConfigError
from ..experiment.built import Built
from ..experiment.files import load_builtin, resolve_scenario
from ..experiment.homes import PRESET_FILE, home_folder, load_module
from ..experiment.scenario import Scenario
from ..plants.axis import Axis1D
from ..sim.sampling import Timing
from ..sim.sensors import Sensor
from ..sim.world import World

#: the study keys of bilateral-delay that are not parameters of one run of the pair
STUDY_ONLY = ("delays", "smoothing", "oscillation_bound")


@dataclass
class LawParts:
    """One (law, T) run of the ``boundary-layer`` study (what its ``build_law`` returns)."""

    plant: Axis1D
    world: World
    controller: SlidingModeController
    sensors: list[Sensor]
    timing: Timing
    tau_init: FloatArray | None = None


@dataclass
class ScenarioParts:
    """A scenario's validated parameters and built parts.

    Attributes:
        name: the scenario's name. scenario: the scenario object. params: its validated
        parameters. kind: ``"experiment"``, ``"boundary-layer"`` or ``"bilateral-delay"``.
        built: the built parts (for ``boundary-layer`` those of one law; for
        ``bilateral-delay`` those of the split pair). pair_params: the pair's parameters of a
        ``bilateral-delay`` run (None otherwise).
    """

    name: str
    scenario: Scenario
    params: ScenarioParams
    kind: str
    built: Built | LawParts
    pair_params: ScenarioParams | None = None


def law_parts(law: str, T: float, p: ScenarioParams) -> LawParts:
    """The parts of one (law, T) run of ``boundary-layer`` (its own ``build_law``)."""
    mod = load_module(home_folder("boundary-layer") / PRESET_FILE)
    build = getattr(mod, "build_law", None)
    if build is None:  # pragma: no cover - the study's module defines it
        raise ConfigError("boundary-layer's preset.py defines no build_law")
    d: dict[str, Any] = build(law, T, p)
    return LawParts(d["plant"], d["world"], d["controller"], d["sensors"], d["timing"])


def scenario_parts(ref: str, overrides: Mapping[str, Any] | None = None,
                   *, law: str | None = None, T: float | None = None) -> ScenarioParts:
    """The built parts of scenario ``ref`` (a built-in name or a scenario file) with the
    parameter ``overrides`` (validated as ``--set`` values are; see the module docstring).

    For ``boundary-layer``: the parts of one ``law`` (default: the first of ``laws``) at period
    ``T`` (default: ``representative_T``). For ``bilateral-delay``: the split pair with the link
    delay ``overrides["delay"]`` (default: the first of ``delays``)."""
    sc = resolve_scenario(ref)
    ov = dict(overrides or {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # design-rule warnings: the analysis gives the numbers
        if sc.name == "boundary-layer":
            p = sc.parameters(ov)
            vals = p.model_dump()
            lw = law or str(vals["laws"][0])
            return ScenarioParts(sc.name, sc, p, "boundary-layer",
                                 law_parts(lw, float(T or vals["representative_T"]), p))
        if sc.name == "bilateral-delay":
            delay = ov.pop("delay", None)
            p = sc.parameters(ov)
            pair = load_builtin("bilateral-1dof")
            keep = {k: v for k, v in p.model_dump().items()
                    if k in pair.Params.model_fields and k not in STUDY_ONLY}
            d0 = float(p.model_dump()["delays"][0]) if delay is None else float(delay)
            keep.update(delay=d0, split=True)
            bp = pair.parameters(keep)
            return ScenarioParts(sc.name, sc, p, "bilateral-delay", _build(pair, bp), bp)
        p = sc.parameters(ov)
        return ScenarioParts(sc.name, sc, p, "experiment", _build(sc, p))


def _build(sc: Scenario, p: ScenarioParams) -> Built:
    build = getattr(sc, "build", None)
    if build is None:
        raise ConfigError(f"'{sc.name}' is a study without a linear model (it builds no single "
                          "experiment)")
    built: Built = build(p.model_dump())
    return built
