"""Scenario files (TOML): reading, validating, running and writing them.

Two kinds of files:

* ``kind = "experiment"`` -- a whole experiment: a ``[parameters]`` table (each parameter with its
  default, unit, meaning and allowed range; ``--set NAME=VALUE`` and sweeps change them) and the
  experiment's tables (:mod:`slidingmodes.experiment.schema`), whose values may be ``"${...}"``
  expressions of the parameters. Built-in scenarios that are single experiments are such files,
  shipped in the package (``slidingmodes export NAME`` writes them out).
* ``kind = "study"`` -- a built-in study that runs many experiments (the boundary-layer study, the
  bilateral delay sweep ...): ``scenario = "<name>"`` and a ``[parameters]`` table with the values
  of its parameters.

Errors: a TOML syntax error names the file, line and column; a schema error names the field's
path, the value given and what is expected, with its unit.
"""

from __future__ import annotations

import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
from pydantic import BaseModel, Field, ValidationError, create_model

from ..core.results import RunResult, ScenarioParams
from ..errors import ConfigError, ParameterError, SlidingModesError, UnknownNameError
from ..scenarios.base import Scenario
from .expressions import substitute
from .schema import Experiment

PARAM_KEYS = {"default", "unit", "description", "gt", "ge", "lt", "le", "choices", "type"}


# ----------------------------------------------------------------------------- reading TOML
def read_toml(path: Path) -> dict[str, Any]:
    """The file's tables; a syntax error names the file, line and column."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scenario file not found: {p}")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: TOML syntax error: {exc}") from None


def _param_type(name: str, spec: dict[str, Any], where: str) -> Any:
    default = spec.get("default")
    declared = spec.get("type")
    if "choices" in spec:
        choices = tuple(spec["choices"])
        if not choices:
            raise ConfigError(f"{where}: parameter '{name}': 'choices' is empty")
        return Literal[choices]
    table = {"float": float, "int": int, "bool": bool, "str": str,
             "list[float]": list[float], "list[int]": list[int], "list[str]": list[str]}
    if declared is not None:
        if declared not in table:
            raise ConfigError(f"{where}: parameter '{name}': type '{declared}' is not one of "
                              f"{', '.join(table)}")
        return table[declared]
    if isinstance(default, bool):
        return bool
    if isinstance(default, int):
        return int
    if isinstance(default, float):
        return float
    if isinstance(default, str):
        return str
    if isinstance(default, list):
        if all(isinstance(x, str) for x in default):
            return list[str]
        if all(isinstance(x, int) and not isinstance(x, bool) for x in default):
            return list[int]
        return list[float]
    raise ConfigError(f"{where}: parameter '{name}' needs a default (a number, boolean, string "
                      "or list)")


def params_model(table: dict[str, Any], where: str) -> type[ScenarioParams]:
    """A pydantic model of a file's ``[parameters]`` (unknown names rejected, units kept)."""
    fields: dict[str, Any] = {}
    for name, spec in table.items():
        if not isinstance(spec, dict):
            spec = {"default": spec}
        unknown = set(spec) - PARAM_KEYS
        if unknown:
            raise ConfigError(f"{where}: parameter '{name}': unknown keys {sorted(unknown)}; "
                              f"allowed: {sorted(PARAM_KEYS)}")
        if "default" not in spec:
            raise ConfigError(f"{where}: parameter '{name}' has no default")
        tp = _param_type(name, spec, where)
        cons = {k: spec[k] for k in ("gt", "ge", "lt", "le") if k in spec}
        fields[name] = (tp, Field(spec["default"], description=spec.get("description", ""),
                                  json_schema_extra={"unit": spec.get("unit", "")}, **cons))
    return create_model("FileParams", __base__=ScenarioParams, **fields)


# ------------------------------------------------------------------------- schema messages
def _models_in(annotation: Any) -> list[type[BaseModel]]:
    out: list[type[BaseModel]] = []
    stack = [annotation]
    while stack:
        a = stack.pop()
        if isinstance(a, type) and issubclass(a, BaseModel):
            out.append(a)
            continue
        origin = typing.get_origin(a)
        if origin is typing.Annotated:
            stack.append(typing.get_args(a)[0])
        elif origin in (Union, types.UnionType, list, tuple, dict):
            stack.extend(typing.get_args(a))
    return out


def _tag(model: type[BaseModel]) -> Any:
    f = model.model_fields.get("type")
    if f is None:
        return None
    args = typing.get_args(f.annotation)
    return args if args else None


_BRANCHES = ("float", "int", "str", "bool", "list", "dict", "tuple", "none", "literal")


def _is_branch_name(key: str) -> bool:
    """True for pydantic's names of union branches in error locations (float, list[float] ...)."""
    k = key.lower()
    return "[" in k or "(" in k or k in _BRANCHES or k.startswith("function-")


def describe_location(loc: tuple[Any, ...], root: type[BaseModel] = Experiment) -> tuple[str, str]:
    """(dotted path, unit) of a pydantic error location in the experiment schema."""
    path = ""
    unit = ""
    models: list[type[BaseModel]] = [root]
    for key in loc:
        if isinstance(key, int):
            path += f"[{key}]"
            continue
        match = [m for m in models if key in m.model_fields]
        if not match:
            tagged = [m for m in models if _tag(m) and key in _tag(m)]
            if tagged:
                models = tagged
            elif not _is_branch_name(str(key)):
                path = f"{path}.{key}" if path else str(key)  # e.g. an unknown key
            continue
        m = match[0]
        info = m.model_fields[key]
        path = f"{path}.{key}" if path else str(key)
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        unit = str(extra.get("unit", ""))
        models = _models_in(info.annotation)
    return path, unit


def schema_error(exc: ValidationError, where: str) -> ConfigError:
    """The first error of a validation, as 'where: path = given: expected ... [unit]'."""
    seen: set[str] = set()
    lines = []
    for err in exc.errors():
        path, unit = describe_location(tuple(err.get("loc", ())))
        if path in seen:
            continue
        seen.add(path)
        msg = str(err.get("msg", "invalid"))
        if err.get("type") == "extra_forbidden":
            lines.append(f"{path}: unknown key (not part of the schema; check the spelling)")
            continue
        given = err.get("input")
        given_s = json.dumps(given, default=str) if not isinstance(given, dict) else "a table"
        u = f" [{unit}]" if unit and unit != "1" else ""
        lines.append(f"{path} = {given_s}: {msg}{u}")
        if len(lines) >= 3:
            break
    return ConfigError(f"{where}: invalid scenario: " + "; ".join(lines))


# --------------------------------------------------------------------------- file scenarios
class ExperimentScenario(Scenario):
    """A scenario defined by an experiment file (built-in or the user's).

    Args:
        raw: the file's tables. where: the file (for messages). base_dir: folder of the file
            (relative paths in it, e.g. a URDF, are relative to it).
    """

    def __init__(self, raw: dict[str, Any], *, where: str, base_dir: Path) -> None:
        if raw.get("kind", "experiment") != "experiment":
            raise ConfigError(f"{where}: expected kind = 'experiment'")
        table = raw.get("parameters", {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [parameters] must be a table")
        self.where = where
        self.base_dir = base_dir
        self.raw = raw
        #: the file a user scenario came from (None for a built-in), kept in run.json
        self.source: str | None = None
        self.template = {k: v for k, v in raw.items() if k not in ("parameters", "__text__")}
        self.Params = params_model(table, where)  # type: ignore[misc]
        defaults = self.Params().model_dump()
        self.name = str(substitute(raw.get("name", Path(where).stem), defaults))  # type: ignore[misc]
        self.summary = str(raw.get("description", ""))  # type: ignore[misc]
        self.experiment(self.Params())  # the defaults must give a valid experiment

    def experiment(self, p: ScenarioParams) -> Experiment:
        """The experiment for parameters ``p`` (expressions evaluated, schema validated)."""
        resolved = substitute(self.template, p.model_dump(), "")
        try:
            return Experiment.model_validate(resolved)
        except ValidationError as exc:
            raise schema_error(exc, self.where) from None

    def parameters(self, overrides: Any = None) -> ScenarioParams:
        p = super().parameters(overrides)
        exp = self.experiment(p)
        from .build import build_experiment

        build_experiment(exp, self.base_dir)  # everything is checked before anything runs
        return p

    def _preset(self, exp: Experiment) -> Any:
        from .presets import get_preset

        return get_preset(exp.preset) if exp.preset else None

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        exp = self.experiment(self.Params())
        pre = self._preset(exp)
        return dict(pre.channels) if pre is not None else {}

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        from .build import generic_metrics, run_experiment

        exp = self.experiment(p)
        traj, parts = run_experiment(exp, self.base_dir, progress=progress)
        pre = self._preset(exp)
        if pre is not None:
            traj, metrics, specs = pre.finish(traj, exp, parts, dict(exp.preset_options))
        else:
            metrics, specs = {}, {}
        if exp.metrics:
            from ..core.types import MetricSpec

            metrics.update(generic_metrics(traj, exp.metrics))
            specs.update({d.name: MetricSpec(d.unit, d.description or f"{d.kind} of "
                                             f"{', '.join(d.channels)}") for d in exp.metrics})
        res = RunResult(self.name, p, traj, metrics, specs)
        res.extra["experiment"] = exp.name
        from . import schema as sch

        res.tables.update(parts.get("tables", {}))
        res.extra.update(parts.get("extra", {}))
        if isinstance(exp.plant, sch.RobotPlant) and exp.plant.name == "panda" and "q_6" in traj:
            anim: dict[str, Any] = {"robot": "panda"}
            tb = parts.get("table")  # the built table (its point may be relative in the file)
            if tb is not None:
                anim["table_point"] = np.asarray(tb.point, dtype=float).tolist()
                anim["table_normal"] = np.asarray(tb.normal, dtype=float).tolist()
            res.extra["animation"] = anim
        return res

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        exp = self.experiment(result.params)
        pre = self._preset(exp)
        if pre is not None:
            return pre.figures(result, outdir)
        from ..analysis.generic_figure import generic_figure

        return generic_figure(result, outdir)

    def to_toml(self) -> str:
        """The file text (the original, comments included, when read from a file)."""
        text = self.raw.get("__text__")
        if isinstance(text, str):
            return text
        return dump_toml({k: v for k, v in self.raw.items() if k != "__text__"})


class StudyScenario(Scenario):
    """A built-in study with parameter values from a file (``kind = "study"``)."""

    def __init__(self, raw: dict[str, Any], *, where: str) -> None:
        from ..scenarios import registry

        name = raw.get("scenario")
        if not isinstance(name, str):
            raise ConfigError(f"{where}: a study file needs scenario = '<built-in name>'")
        unknown = set(raw) - {"kind", "scenario", "description", "parameters", "__text__"}
        if unknown:
            raise ConfigError(f"{where}: unknown keys {sorted(unknown)} (a study file has kind, "
                              "scenario, description and [parameters])")
        self.base = registry.get(name)
        self.where = where
        values = raw.get("parameters", {})
        try:
            self.defaults = self.base.parameters(values).model_dump()
        except (ParameterError, UnknownNameError) as exc:
            raise ConfigError(f"{where}: [parameters]: {exc}") from None
        self.Params = self.base.Params  # type: ignore[misc]
        self.name = self.base.name  # type: ignore[misc]
        self.summary = self.base.summary  # type: ignore[misc]
        self.raw = raw
        self.source: str | None = None

    def parameters(self, overrides: Any = None) -> ScenarioParams:
        return self.base.parameters({**self.defaults, **dict(overrides or {})})

    def describe(self) -> list[dict[str, Any]]:
        rows = self.base.describe()
        for r in rows:
            r["default"] = self.defaults.get(r["name"], r["default"])
        return rows

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return self.base.channel_docs()

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        return self.base.execute(p, progress)

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        return self.base.figures(result, outdir)


def load_scenario(path: str | Path) -> Scenario:
    """The scenario of a TOML file (``slidingmodes run FILE.toml``)."""
    p = Path(path)
    raw = read_toml(p)
    raw["__text__"] = p.read_text()
    kind = raw.get("kind", "experiment")
    where = str(p)
    try:
        sc: ExperimentScenario | StudyScenario
        if kind == "study":
            sc = StudyScenario(raw, where=where)
        elif kind == "experiment":
            sc = ExperimentScenario(dict(raw), where=where, base_dir=p.resolve().parent)
        else:
            raise ConfigError(f"{where}: kind = '{kind}' is not 'experiment' or 'study'")
        sc.source = str(p.resolve())
        sc.parameters({})  # build once: robots, frames and files are checked at load time
        return sc
    except SlidingModesError as exc:
        if isinstance(exc, ConfigError) and str(exc).startswith(where):
            raise
        raise ConfigError(f"{where}: {exc}") from None


def packaged_file(name: str) -> Path:
    return Path(__file__).resolve().parent.parent / "scenarios" / "files" / f"{name}.toml"


_PACKAGED: dict[str, dict[str, Any]] = {}


def packaged_raw(name: str) -> dict[str, Any]:
    """The tables (and text) of the packaged scenario file ``scenarios/files/<name>.toml``,
    read once per process."""
    raw = _PACKAGED.get(name)
    if raw is None:
        path = packaged_file(name)
        raw = read_toml(path)
        raw["__text__"] = path.read_text()
        _PACKAGED[name] = raw
    return raw


class PackagedScenario(ExperimentScenario):
    """A built-in scenario that is its packaged experiment file ``scenarios/files/<name>.toml``.

    Subclasses set ``name`` and ``summary`` (and register themselves); the file's preset gives
    the metrics, channels and figures.
    """

    def __init__(self) -> None:
        super().__init__(dict(packaged_raw(self.name)), where=f"{self.name}.toml",
                         base_dir=packaged_file(self.name).parent)


# ------------------------------------------------------------------------------- writing TOML
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if v is None:
        raise ValueError("TOML has no null")
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def dump_toml(data: dict[str, Any], comments: dict[str, str] | None = None) -> str:
    """TOML text of nested tables (None values omitted); ``comments``: key -> trailing comment
    of top-level scalar keys and of the entries of the ``parameters`` table."""
    comments = comments or {}
    lines: list[str] = []

    def emit(table: dict[str, Any], prefix: str) -> None:
        scalars = {k: v for k, v in table.items() if v is not None and not (
            isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(x, dict)
                                                                       for x in v)))}
        for k, v in scalars.items():
            c = comments.get(f"{prefix}{k}")
            lines.append(f"{_key(k)} = {_toml_value(v)}" + (f"   # {c}" if c else ""))
        for k, v in table.items():
            if isinstance(v, dict):
                lines.append("")
                lines.append(f"[{prefix}{_key(k)}]")
                emit(v, f"{prefix}{_key(k)}.")
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for item in v:
                    lines.append("")
                    lines.append(f"[[{prefix}{_key(k)}]]")
                    emit(item, f"{prefix}{_key(k)}.")

    emit(data, "")
    return "\n".join(lines).strip() + "\n"


def study_file(scenario: Scenario) -> str:
    """A ``kind = "study"`` file with every parameter of the built-in and its unit."""
    from ..core.types import jsonable

    values = jsonable(scenario.parameters({}).model_dump())
    rows = {r["name"]: r for r in scenario.describe()}
    head = [
        f"# slidingmodes scenario file: the built-in study '{scenario.name}'.",
        f"# {scenario.summary}",
        "# A study runs many experiments and fits or compares their results; its structure is",
        "# code (src/slidingmodes/scenarios), and this file sets every one of its parameters.",
        f"# Run it: slidingmodes run {scenario.name}.toml [--set NAME=VALUE]",
        "",
    ]
    body = {"kind": "study", "scenario": scenario.name, "description": scenario.summary}
    text = dump_toml(body)
    plines = ["", "[parameters]"]
    for k, v in values.items():
        if v is None:
            continue
        r = rows.get(k, {})
        unit = r.get("unit", "")
        desc = r.get("description", "")
        plines.append(f"{_key(k)} = {_toml_value(v)}   # [{unit}] {desc}".rstrip())
    return "\n".join(head) + text + "\n".join(plines) + "\n"
