"""``analyze``: every mode of a scenario as a linearized sampled closed loop, and its limits.

:func:`analyze` builds the scenario's parts (:func:`.adapter.scenario_parts`), the modes of its
family (:mod:`.modes`), each mode's closed loop (:mod:`.mode`), and, when asked, the limits: the
largest stable value of a parameter found by bisection on the linear model (the parameter is
changed as ``--set`` would change it and the parts rebuilt each time).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..analysis.linear.bisect import bisect_limit
from ..analysis.linear.loop import ModeResult
from ..analysis.linear.mode import analyze_mode
from ..errors import ModelError, ParameterError, UnknownNameError
from ..experiment.built import BuiltRun, BuiltSites
from ..plants.piezo import PiezoStack
from ..sim.bilateral_world import CoupledAxesWorld
from .adapter import LawParts, scenario_parts
from .modes import bilateral_modes, boundary_layer_mode, pzt_modes

#: laws of boundary-layer without a linear model (relays and the finite-time law)
RELAY_LAWS = ("relay", "relay_eq", "finite_time")


@dataclass
class Limit:
    """The largest (or smallest) stable value of one parameter on the linear model.

    Attributes:
        parameter: the ``--set`` name. unit: its unit. value: the limit (nan: not bracketed).
        side: ``"max"`` (stable below) or ``"min"`` (stable above). mode: the mode that limits.
        nominal: the scenario's value. bracket: the interval searched.
    """

    parameter: str
    unit: str
    value: float
    side: str
    mode: str
    nominal: float
    bracket: tuple[float, float]

    def to_json(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "unit": self.unit,
                "value": self.value if math.isfinite(self.value) else None, "side": self.side,
                "mode": self.mode, "nominal": self.nominal, "bracket": list(self.bracket)}


@dataclass
class AnalysisResult:
    """What :func:`analyze` returns.

    Attributes:
        scenario: name. modes: one :class:`~.loop.ModeResult` per linearizable mode.
        not_linear: mode name -> why it has no linear model. stable: every mode stable.
        limits: the parameter limits found (empty unless asked).
    """

    scenario: str
    modes: list[ModeResult]
    not_linear: dict[str, str] = field(default_factory=dict)
    limits: list[Limit] = field(default_factory=list)

    @property
    def stable(self) -> bool:
        """Every mode stable (False when no mode could be linearized)."""
        return bool(self.modes) and all(m.stable for m in self.modes)

    def mode(self, name: str) -> ModeResult:
        for m in self.modes:
            if m.name == name:
                return m
        raise UnknownNameError("mode", name, [m.name for m in self.modes])

    def to_json(self) -> dict[str, Any]:
        # null when no mode has a linear model: nothing was judged, neither stable nor not
        return {"scenario": self.scenario, "stable": self.stable if self.modes else None,
                "modes": {m.name: m.to_json() for m in self.modes},
                "not_linear": dict(self.not_linear),
                "limits": {lm.parameter: lm.to_json() for lm in self.limits}}


def _modes(ref: str, overrides: Mapping[str, Any], only: str | None = None, *,
           quick: bool = False) -> tuple[str, list[ModeResult], dict[str, str]]:
    sp = scenario_parts(ref, overrides)
    name, p, built = sp.name, sp.params, sp.built
    not_linear: dict[str, str] = {}
    specs = []
    if isinstance(built, LawParts):
        for law in p.model_dump()["laws"]:
            if law in RELAY_LAWS:
                not_linear[f"law {law}"] = (
                    "a relay (sign) law or the finite-time law: not linear in sigma, so no "
                    "linear model; its chattering is a limit cycle (describing function: "
                    "slidingmodes.analysis.linear.describing)")
                continue
            lp = scenario_parts(ref, overrides, law=law).built
            if isinstance(lp, LawParts):
                specs.append(boundary_layer_mode(lp, law))
    elif isinstance(built, BuiltSites) and sp.pair_params is not None:
        specs = bilateral_modes(built, sp.pair_params)
    elif isinstance(built, BuiltRun) and isinstance(built.plant, PiezoStack):
        specs = pzt_modes(built, p, not_linear)
    elif (isinstance(built, BuiltSites) and isinstance(built.world, CoupledAxesWorld)
          and built.world.n == 2 and hasattr(p, "x_w")):
        specs = bilateral_modes(built, p)
    else:
        not_linear["all"] = (
            f"no operating points are defined for '{name}': multibody, x-y and multilateral "
            "scenarios need M(q) at an operating configuration and the mode's contact state, "
            "which are not written yet (the plant linearization and the controller "
            "identification would apply as they are)")
    out = []
    for s in specs:
        if only is not None and s.name != only:
            continue
        try:
            out.append(analyze_mode(s, quick=quick))
        except ModelError as e:
            not_linear[s.name] = str(e)
    return name, out, not_linear


def _limit(ref: str, overrides: Mapping[str, Any], param: str, unit: str, nominal: float,
           far: float, mode: str | None) -> Limit:
    """Bisection of ``param`` between its nominal value and ``far`` (a value expected unstable)."""

    def stable(v: float) -> bool:
        ov = dict(overrides)
        ov[param] = v
        try:
            _, ms, _ = _modes(ref, ov, mode, quick=True)
        except ParameterError:  # the builder refuses the design (e.g. D T >= 2)
            return False
        sel = [m for m in ms if mode is None or m.name == mode]
        return bool(sel) and all(m.stable for m in sel)

    value = bisect_limit(stable, nominal, far, rtol=1e-2)
    side = "max" if far > nominal else "min"
    return Limit(param, unit, value, side, mode or "all", nominal, (nominal, far))


#: (parameter, unit, factor for the far end of the search, mode) per scenario family
LIMITS: dict[str, list[tuple[str, str, float, str | None]]] = {
    "pzt-force-limit": [("k_e", "N/m", 10.0, "force"), ("T", "s", 20.0, None),
                        ("mass_scale", "1", 5.0, None)],
    "bilateral-1dof": [("master_mass_scale", "1", 4.0, None),
                       ("master_mass_scale", "1", 0.05, None), ("T", "s", 20.0, None),
                       ("k_e", "N/m", 50.0, "contact")],
    "boundary-layer": [("representative_T", "s", 50.0, None), ("mass", "kg", 0.2, None)],
    "bilateral-delay": [("delay", "s", 0.0, "contact"), ("k_e", "N/m", 10.0, "contact")],
}


def analyze(ref: str, overrides: Mapping[str, Any] | None = None, *, limits: bool = False,
            quick: bool = False) -> AnalysisResult:
    """The linearized sampled closed loops of scenario ``ref`` (a built-in name or a scenario
    file) with parameter ``overrides``; with ``limits=True`` also the stability limits of
    :data:`LIMITS` for its family (each by bisection, one rebuild and analysis per step).
    ``quick``: poles only, no margins (the check before a run)."""
    ov = dict(overrides or {})
    name, modes, not_linear = _modes(ref, ov, quick=quick)
    res = AnalysisResult(name, modes, not_linear)
    if not limits:
        return res
    sp = scenario_parts(ref, ov)
    p = sp.pair_params if sp.pair_params is not None else sp.params
    for param, unit, factor, mode in LIMITS.get(name, []):
        if param == "delay":
            T = float(p.model_dump()["T"])
            res.limits.append(_delay_limit(ref, ov, T))
            continue
        nominal = float(getattr(p, param))
        res.limits.append(_limit(ref, ov, param, unit, nominal, nominal * factor, mode))
    return res


def _delay_limit(ref: str, overrides: Mapping[str, Any], T: float) -> Limit:
    """The largest stable link delay (a multiple of T): the first unstable d by doubling, then
    bisection over the integers."""

    def stable(d: int) -> bool:
        ov = dict(overrides)
        ov["delay"] = d * T
        _, ms, _ = _modes(ref, ov, "contact", quick=True)
        return all(m.stable for m in ms)

    lo, hi = 0, 1
    if not stable(0):
        return Limit("delay", "s", math.nan, "max", "all", 0.0, (0.0, 0.0))
    while stable(hi) and hi < 256:
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return Limit("delay", "s", lo * T, "max", "contact", 0.0, (0.0, hi * T))
