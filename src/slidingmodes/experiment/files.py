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

A built-in scenario is such a file in its home folder (:mod:`.homes`), with its preset; it is
loaded by :func:`load_home` like any other file (:func:`load_scenario`), and
:func:`resolve_scenario` turns a name or a path into a scenario.

Errors: a TOML syntax error names the file, line and column; a schema error names the field's
path, the value given and what is expected, with its unit.
"""

from __future__ import annotations

import contextlib
import json
import types
import typing
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Union

import numpy as np
from pydantic import BaseModel, ValidationError

from ..core.results import RunResult
from ..core.types import MetricSpec
from ..errors import (
    ConfigError,
    ParameterError,
    RunFailedError,
    SlidingModesError,
    UnknownNameError,
)
from .build import build_experiment
from .build_checks import generic_metrics
from .build_run import run_experiment
from .built import Built, BuiltRun
from .expressions import substitute
from .file_tables import params_model, parse_toml, read_toml
from .homes import BUILTIN_ROOT, PRESET_FILE, home_file, home_folder, home_folders, load_module
from .presets import Finished, Preset, find_preset
from .resources import check_resources
from .scenario import ProgressFn, Scenario, ScenarioParams
from .schema import Experiment, RobotPlant
from .schema_base import BOOL_FOR_NUMBER
from .schema_checks import check_built, check_experiment, check_urdf, check_windows
from .schema_contact import check_contact_onset
from .schema_sampling import check_approach_speed, check_sampling, set_by, user_field
from .toml_write import dump_toml, study_file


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


def bool_for_number(err: Any, path: str, template: Any = None,
                    parameters: Mapping[str, Any] | None = None) -> str:
    """'plant.mass = true: a number is expected, not a boolean; write mass = 0.05' for the
    error a table raises when one of its number fields holds a boolean."""
    ctx = err.get("ctx", {}) or {}
    name = str(ctx.get("field", "?"))
    full = f"{path}.{name}" if path and path != "(top level)" else name
    names = set_by(template, full, parameters or {}) if template is not None else []
    who = f" (set by parameter {', '.join(repr(n) for n in names)})" if names else ""
    unit = str(ctx.get("unit", ""))
    example = ctx.get("example")
    value = f"{example!r}" if example is not None else "a number"
    u = f" [{unit}]" if unit and unit not in ("1", "unit of the task") else ""
    return (f"{full}{who} = {ctx.get('value', 'true')}: a number is expected, not a boolean; "
            f"write {name} = {value}{u}")


def schema_error(exc: ValidationError, where: str, template: Any = None,
                 parameters: Mapping[str, Any] | None = None) -> ConfigError:
    """The first error of a validation, as 'where: path = given: expected ... [unit]' (with
    the parameter that set the value, when the file's ``template`` has an expression there)."""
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
        if err.get("type") == BOOL_FOR_NUMBER:
            lines.append(bool_for_number(err, path, template, parameters))
            continue
        given = err.get("input")
        given_s = json.dumps(given, default=str) if not isinstance(given, dict) else "a table"
        u = f" [{unit}]" if unit and unit != "1" else ""
        names = set_by(template, path, parameters or {}) if template is not None else []
        who = f" (set by parameter {', '.join(repr(n) for n in names)})" if names else ""
        lines.append(f"{path}{who} = {given_s}: {msg}{u}")
        if len(lines) >= 3:
            break
    return ConfigError(f"{where}: invalid scenario: " + "; ".join(lines))


# --------------------------------------------------------------------------- file scenarios
class ExperimentScenario(Scenario):
    """A scenario defined by an experiment file (a built-in's or the user's).

    Args:
        raw: the file's tables. where: the file (for messages). base_dir: folder of the file
            (relative paths in it, e.g. a URDF, are relative to it). path: the file it was read
            from (a copy in another process, e.g. a sweep worker, reads it again).
    """

    def __init__(self, raw: dict[str, Any], *, where: str, base_dir: Path,
                 path: Path | None = None) -> None:
        if raw.get("kind", "experiment") != "experiment":
            raise ConfigError(f"{where}: expected kind = 'experiment'")
        table = raw.get("parameters", {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [parameters] must be a table")
        self.where = where
        self.base_dir = base_dir
        self.path = path
        self.raw = raw
        #: the file a user scenario came from (None for a built-in), kept in run.json
        self.source: str | None = None
        self.template = {k: v for k, v in raw.items() if k not in ("parameters", "__text__")}
        self.Params = params_model(table, where)  # type: ignore[misc]
        #: the values, experiment and built parts :meth:`parameters` last checked (for the run
        #: that follows: built once, then simulated)
        self._validated: tuple[dict[str, Any], Experiment, Built] | None = None
        defaults = self.Params().model_dump()
        self.name = str(substitute(raw.get("name", Path(where).stem), defaults))  # type: ignore[misc]
        self.summary = str(raw.get("description", ""))  # type: ignore[misc]
        self.experiment(self.Params())  # the defaults must give a valid experiment

    def __reduce__(self) -> Any:
        if self.path is None:
            return super().__reduce__()
        return (_reload, (str(self.path), self.where, self.source))

    def experiment(self, p: BaseModel) -> Experiment:
        """The experiment for parameters ``p`` (expressions evaluated, schema validated)."""
        values = p.model_dump()
        resolved = substitute(self.template, values, "")
        try:
            exp = Experiment.model_validate(resolved)
        except ValidationError as exc:
            raise schema_error(exc, self.where, self.template, values) from None
        check_sampling(exp, self.template, values, self.where)
        check_approach_speed(exp, self.template, values, self.where)
        check_experiment(exp, self.where)
        check_contact_onset(exp, self.template, values, self.where)  # on checked references
        return exp

    def parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        p = super().parameters(overrides)
        exp = self.experiment(p)
        check_urdf(exp, self.base_dir, self.where)
        try:
            parts = build_experiment(exp, self.base_dir)  # checked before anything runs
        except ParameterError as exc:
            found = user_field(self.template, exc.field, p.model_dump())
            if not found:
                raise
            raise exc.located(f"{self.where}: {found}") from None
        check_windows(exp, self.where)
        check_built(exp, parts, self.where)
        check_resources(parts, exp.timing.record, where=self.where)
        # the run that follows neither resolves nor builds it again (the checks only read it)
        self._validated = (p.model_dump(), exp, parts)
        return p

    def _experiment_of_run(self, p: BaseModel) -> tuple[Experiment, Built | None]:
        """The experiment :meth:`parameters` just resolved, built and checked for these values,
        with its built parts (taken once: a build is simulated once), else the experiment
        resolved now and no parts: a run resolves, validates and builds its experiment once."""
        done, self._validated = self._validated, None
        if done is not None and done[0] == p.model_dump():
            return done[1], done[2]
        return self.experiment(p), None

    def build(self, overrides: Mapping[str, Any] | None = None) -> Built:
        """Every object of the experiment for the defaults with ``overrides`` (validated), ready
        to simulate: what a run builds first (:func:`~.build.build_experiment`)."""
        return build_experiment(self.experiment(Scenario.parameters(self, overrides)),
                                self.base_dir)

    def preset(self, exp: Experiment | None = None) -> Preset | None:
        """The preset the experiment names (None without one)."""
        exp = exp if exp is not None else self.experiment(self.Params())
        return find_preset(exp.preset, self.base_dir) if exp.preset else None

    def documentation(self) -> str:
        pre = self.preset()
        return pre.doc if pre is not None else ""

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        """Every trajectory column (unit, meaning): the preset's, then each column of a run of
        the defaults over :data:`DESCRIBE_PERIODS` control periods (measured signals, every
        device's and case's channel families), in the order the run records them. On a cold
        kernel cache that run compiles the kernels it uses once (the Python loop would compile
        the plant's RK4 too)."""
        pre = self.preset()
        docs = dict(pre.channels) if pre is not None else {}
        exp = self.experiment(self.Params())
        timing = exp.timing.model_copy(
            update={"duration": DESCRIBE_PERIODS * exp.timing.control_period})
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                short = exp.model_copy(update={"timing": timing})
                traj, parts = run_experiment(short, self.base_dir)
                if pre is not None:  # the columns the preset derives from the run
                    with contextlib.suppress(*UNCOMPUTABLE):
                        traj = pre.finish(traj, short, parts, dict(exp.preset_options),
                                          None).trajectory
        except (SlidingModesError, *UNCOMPUTABLE):  # the defaults cannot run: the preset's only
            return docs
        for key in traj:
            spec = traj.specs.get(key)
            if key not in docs and spec is not None:
                docs[key] = (spec.unit, spec.description)
            elif key not in docs:
                docs[key] = ("", "(undocumented)")
        return docs

    def execute(self, p: Any, progress: ProgressFn | None = None) -> RunResult:
        exp, built = self._experiment_of_run(p)
        pre = self.preset(exp)
        options = dict(exp.preset_options)
        n = pre.runs(options) if pre is not None else 1
        first, later = _shares(progress, n)
        recorded = pre.record_warnings if pre is not None else ()
        ctx = warnings.catch_warnings(record=True) if recorded else contextlib.nullcontext(None)
        with ctx as caught:
            for cat in recorded:
                warnings.simplefilter("always", cat)
            traj, parts = run_experiment(exp, self.base_dir, progress=first, parts=built)
            fin = Finished(traj, {}, {})
            if pre is not None:
                try:
                    fin = pre.finish(traj, exp, parts, options, later)
                except UNCOMPUTABLE as exc:  # e.g. a metric window outside a short run
                    _uncomputable("the preset's metrics", exc)
        res = RunResult(self.name, p, fin.trajectory, fin.metrics, fin.metric_specs,
                        tables=fin.tables)
        if exp.metrics:
            try:
                res.metrics.update(generic_metrics(res.trajectory, exp.metrics))
            except UNCOMPUTABLE as exc:
                _uncomputable("the [[metrics]]", exc)
            res.metric_specs.update({d.name: MetricSpec(d.unit, d.description or f"{d.kind} of "
                                                        f"{', '.join(d.channels)}")
                                     for d in exp.metrics})
        res.extra["experiment"] = exp.name
        res.extra.update(fin.extra)
        if isinstance(exp.plant, RobotPlant) and exp.plant.name == "panda" and "q_6" in traj:
            anim: dict[str, Any] = {"robot": "panda"}
            tb = parts.table if isinstance(parts, BuiltRun) else None  # built: point absolute
            if tb is not None:
                anim["table_point"] = np.asarray(tb.point, dtype=float).tolist()
                anim["table_normal"] = np.asarray(tb.normal, dtype=float).tolist()
            res.extra["animation"] = anim
        if caught is not None:
            res.extra["warnings"] = reemit(caught)
        return res

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        pre = self.preset(self.experiment(result.params))
        if pre is not None:
            if not result.metrics:  # a run whose metrics failed: its figures would too
                return []
            return pre.figures(result, outdir)
        from ..analysis.generic_figure import generic_figure

        return generic_figure(result, outdir)

    def to_toml(self) -> str:
        """The file text (the original, comments included, when read from a file)."""
        text = self.raw.get("__text__")
        if isinstance(text, str):
            return text
        return dump_toml({k: v for k, v in self.raw.items() if k != "__text__"})


#: control periods of the run whose columns ``describe`` lists
DESCRIBE_PERIODS = 3

#: what computing metrics from a (too short, diverged ...) trajectory raises
UNCOMPUTABLE = (ArithmeticError, ValueError, IndexError, KeyError)


def _uncomputable(what: str, exc: BaseException) -> None:
    """A warning that ``what`` could not be computed (the run then has no metrics: it failed,
    exit 3, and says why in run.json)."""
    warnings.warn(f"{what} could not be computed ({type(exc).__name__}: {exc}); is the run long "
                  "enough for its metric windows?", RuntimeWarning, stacklevel=3)


def _shares(progress: ProgressFn | None, n: int
            ) -> tuple[ProgressFn | None, ProgressFn | None]:
    """Progress of the first of ``n`` equal runs and of the other ``n - 1``."""
    if progress is None or n <= 1:
        return progress, None
    return (lambda f: progress(f / n)), (lambda f: progress((1.0 + f * (n - 1)) / n))


def reemit(records: list[warnings.WarningMessage]) -> list[str]:
    """Issue recorded warnings again; returns their messages."""
    msgs = []
    for w in records:
        msgs.append(str(w.message))
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return msgs


class StudyScenario(Scenario):
    """A built-in study with parameter values from a file (``kind = "study"``).

    Args:
        raw: the file's tables. where: the file (for messages). base: the study (the runner of
            its home's ``preset.py``). path: the file it was read from.
    """

    def __init__(self, raw: dict[str, Any], *, where: str, base: Scenario,
                 path: Path | None = None) -> None:
        unknown = set(raw) - {"kind", "scenario", "description", "parameters", "__text__"}
        if unknown:
            raise ConfigError(f"{where}: unknown keys {sorted(unknown)} (a study file has kind, "
                              "scenario, description and [parameters])")
        self.base = base
        self.where = where
        self.path = path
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

    def __reduce__(self) -> Any:
        if self.path is None:
            return super().__reduce__()
        return (_reload, (str(self.path), self.where, self.source))

    def parameters(self, overrides: Mapping[str, Any] | None = None) -> ScenarioParams:
        return self.base.parameters({**self.defaults, **dict(overrides or {})})

    def describe(self) -> list[dict[str, Any]]:
        rows = self.base.describe()
        for r in rows:
            r["default"] = self.defaults.get(r["name"], r["default"])
        return rows

    def documentation(self) -> str:
        return self.base.documentation()

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return self.base.channel_docs()

    def execute(self, p: Any, progress: ProgressFn | None = None) -> RunResult:
        try:
            return self.base.execute(p, progress)
        except UNCOMPUTABLE as exc:
            raise RunFailedError(f"{self.where}: the study could not finish ({type(exc).__name__}"
                                 f": {exc}); is the duration long enough for its windows?"
                                 ) from exc

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        return self.base.figures(result, outdir)

    def to_toml(self) -> str:
        """The file text (when read from a file), else the study's file (:func:`study_file`)."""
        text = self.raw.get("__text__")
        return text if isinstance(text, str) else study_file(self)


# ---------------------------------------------------------------------------- loading files
def study(name: str, root: Path = BUILTIN_ROOT) -> Scenario:
    """The runner of the built-in study ``name``: ``STUDY()`` of its home's ``preset.py``."""
    folder = home_folder(name, root)
    if not (folder / "study.toml").is_file():
        raise ConfigError(f"'{name}' is an experiment, not a study: run or export it as such")
    make = getattr(load_module(folder / PRESET_FILE), "STUDY", None)
    if make is None:
        raise ConfigError(f"{folder / PRESET_FILE}: a study's module defines STUDY")
    sc = make()
    if not isinstance(sc, Scenario):  # pragma: no cover - a bug of the study
        raise ConfigError(f"{folder / PRESET_FILE}: STUDY() must give a Scenario")
    return sc


def _read(path: Path, where: str) -> Scenario:
    if not path.is_file():
        raise ConfigError(f"scenario file not found: {path}")
    data = path.read_bytes()
    raw = parse_toml(data, where)
    raw["__text__"] = data.decode("utf-8")
    kind = raw.get("kind", "experiment")
    if kind == "study":
        name = raw.get("scenario")
        if not isinstance(name, str):
            raise ConfigError(f"{where}: a study file needs scenario = '<built-in name>'")
        return StudyScenario(raw, where=where, base=study(name), path=path)
    if kind == "experiment":
        return ExperimentScenario(dict(raw), where=where, base_dir=path.resolve().parent,
                                  path=path)
    raise ConfigError(f"{where}: kind = '{kind}' is not 'experiment' or 'study'")


def load_scenario(path: str | Path) -> Scenario:
    """The scenario of a TOML file (``slidingmodes run FILE.toml``); robots, frames and files
    are checked here (the defaults are built once)."""
    p = Path(path)
    where = str(p)
    try:
        sc = _read(p, where)
        sc.source = str(p.resolve())  # type: ignore[attr-defined]
        sc.parameters({})
        return sc
    except SlidingModesError as exc:
        if isinstance(exc, ConfigError) and str(exc).startswith(where):
            raise
        raise ConfigError(f"{where}: {exc}") from None


def load_home(folder: Path) -> Scenario:
    """The built-in scenario of a home folder (its ``experiment.toml`` or ``study.toml``)."""
    path = home_file(folder)
    if path is None:
        raise ConfigError(f"{folder}: not a scenario home (no experiment.toml or study.toml)")
    return _read(path, f"{folder.name.replace('_', '-')}.toml")


def _reload(path: str, where: str, source: str | None) -> Scenario:
    """A scenario read again from its file (how a copy is made in another process)."""
    sc = _read(Path(path), where)
    sc.source = source  # type: ignore[attr-defined]
    return sc


def builtin_names(root: Path = BUILTIN_ROOT) -> list[str]:
    """Names of every built-in scenario (its home folders), sorted."""
    return sorted(home_folders(root))


def load_builtin(name: str, root: Path = BUILTIN_ROOT) -> Scenario:
    """The built-in scenario ``name``; :class:`UnknownNameError` (nearest first) if none."""
    return load_home(home_folder(name, root))


def is_scenario_file(ref: str) -> bool:
    """True when ``ref`` names a scenario file (``*.toml``) rather than a built-in scenario."""
    return ref.lower().endswith(".toml")


def resolve_scenario(name_or_path: str | Path) -> Scenario:
    """The scenario a built-in name (``slidingmodes list``) or a TOML file path refers to.

    Raises:
        UnknownNameError: an unknown built-in name (valid names listed, nearest first).
        ConfigError: a scenario file that cannot be read or does not validate.
    """
    ref = str(name_or_path)
    return load_scenario(Path(ref)) if is_scenario_file(ref) else load_builtin(ref)


def exported_text(sc: Scenario) -> str:
    """What ``slidingmodes export`` writes for a scenario: its file (a built-in's home file)."""
    if isinstance(sc, (ExperimentScenario, StudyScenario)):
        return sc.to_toml()
    return study_file(sc)


__all__ = ["ExperimentScenario", "StudyScenario", "builtin_names", "dump_toml",
           "exported_text", "load_builtin", "load_home", "load_scenario", "read_toml",
           "resolve_scenario", "study", "study_file"]
