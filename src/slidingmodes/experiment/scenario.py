"""Scenarios: named, parameterized experiments (the interface every built-in and every scenario
file implements).

A :class:`Scenario` declares its parameters as a pydantic model (every field with a unit, a default
and a meaning; unknown fields are rejected), builds its plant, environment, sensors and controller
from them, runs, and turns the trajectory into metrics and figures. ``slidingmodes list``,
``describe`` and ``run`` are thin layers over this interface; the built-ins are folders found by
scanning (:mod:`slidingmodes.experiment.homes`), never imported by name.

Parameter fields carry their unit in ``json_schema_extra={"unit": ...}``; use :func:`param` to
declare them.
"""

from __future__ import annotations

import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar, get_origin

from pydantic import BaseModel, Field, ValidationError

from ..analysis.chatter import add_actuator_health
from ..core.results import RunResult, ScenarioParams
from ..errors import ParameterError, UnknownNameError
from .schema_base import accepts_bool, holds_bool

ProgressFn = Callable[[float], None]


def param(default: Any, unit: str, description: str, **constraints: Any) -> Any:
    """A scenario parameter: default, unit (SI, ``"1"`` for dimensionless) and meaning.

    ``constraints`` are pydantic's (``gt``, ``ge``, ``lt``, ``le`` ...)."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **constraints)


class Scenario(ABC):
    """A built-in experiment (see module docstring)."""

    name: ClassVar[str]
    summary: ClassVar[str]
    Params: ClassVar[type[ScenarioParams]]

    # -- parameters ------------------------------------------------------------------------
    def parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        """Validated parameters: the defaults with ``overrides`` applied.

        Raises :class:`UnknownNameError` for a name that is not a parameter and
        :class:`ParameterError` for a value out of range, before anything runs. A scenario
        may check more here (a scenario file builds its experiment: ~10 ms);
        :meth:`model_parameters` is the parameter model's part alone.
        """
        return self.model_parameters(overrides)

    def model_parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        """The parameter model's validation alone (names, types, ranges; the same values and
        errors as :meth:`parameters`, without a scenario's further checks): what a sweep runs
        for each of its runs, the full :meth:`parameters` once per distinct design."""
        overrides = dict(overrides or {})
        fields = self.Params.model_fields
        for key, val in list(overrides.items()):
            if key not in fields:
                raise UnknownNameError(f"parameter of '{self.name}'", key, fields)
            # a single value given for a list parameter is a list of one
            if get_origin(fields[key].annotation) is list and not isinstance(val, (list, tuple)):
                overrides[key] = [val]
            if holds_bool(val) and not accepts_bool(fields[key].annotation):
                raise ParameterError(key, val, _allowed(fields[key]),
                                     hint="a number, not a boolean (true/false)")
        try:
            return self.Params(**overrides)
        except ValidationError as exc:
            raise _parameter_error(exc, self.Params) from None

    def describe(self) -> list[dict[str, Any]]:
        """Every parameter: name, unit, default, constraints and meaning."""
        rows = []
        for name, f in self.Params.model_fields.items():
            extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
            cons = []
            for m in f.metadata:
                for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
                    if getattr(m, attr, None) is not None:
                        cons.append(f"{sym} {getattr(m, attr)}")
            rows.append(
                {
                    "name": name,
                    "unit": extra.get("unit", ""),
                    "default": f.default,
                    "allowed": ", ".join(cons),
                    "description": f.description or "",
                }
            )
        return rows

    def documentation(self) -> str:
        """The long description of the scenario (``slidingmodes describe``)."""
        return (sys.modules[type(self).__module__].__doc__ or "").strip()

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        """Trajectory channels this scenario writes: name -> (unit, meaning)."""
        return {}

    # -- running ---------------------------------------------------------------------------
    @abstractmethod
    def execute(self, p: Any, progress: ProgressFn | None = None) -> RunResult:
        """Run with validated parameters ``p`` (an instance of ``Params``)."""

    def run(
        self, overrides: Mapping[str, Any] | None = None, *, progress: ProgressFn | None = None
    ) -> RunResult:
        p = self.parameters(overrides)
        t0 = time.perf_counter()
        res = self.execute(p, progress)
        # every run's actuator health and its "no chattering" pass flag (one mechanism for all)
        add_actuator_health(res.metrics, res.metric_specs, res.trajectory)
        res.wall_time = time.perf_counter() - t0
        return res

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        """Write the scenario's figures (PNG) into ``outdir``; returns their paths."""
        return []


def _allowed(fld: Any) -> str:
    """What a parameter field takes, e.g. 'a number [N]'."""
    unit = fld.json_schema_extra.get("unit", "") if isinstance(fld.json_schema_extra, dict) else ""
    return "a number" + (f" [{unit}]" if unit and unit != "1" else "")


def _parameter_error(exc: ValidationError, model: type[BaseModel]) -> ParameterError:
    err = exc.errors()[0]
    loc = ".".join(str(x) for x in err.get("loc", ())) or "(parameters)"
    fld = model.model_fields.get(str(err["loc"][0])) if err.get("loc") else None
    unit = ""
    if fld is not None and isinstance(fld.json_schema_extra, dict):
        unit = str(fld.json_schema_extra.get("unit", ""))
    msg = err.get("msg", "invalid value")
    ctx = err.get("ctx", {}) or {}
    if "error" in ctx and isinstance(ctx["error"], ParameterError):
        pe: ParameterError = ctx["error"]
        return pe
    allowed = msg.replace("Input should be ", "").replace("Value error, ", "")
    if unit and unit != "1":
        allowed += f" [{unit}]"
    return ParameterError(loc, err.get("input"), allowed)
