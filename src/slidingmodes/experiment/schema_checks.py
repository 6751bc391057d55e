"""Checks of an experiment that need more than one field, made before anything runs (issue 13.6).

* :func:`check_experiment` (the validated tables): distinct level names, a non-negative seed,
  finite initial states, sensor fault intervals finite and increasing, sums of references with
  parts of one dimension, metric windows with t_from < t_to (:func:`check_windows`: inside the
  run, for a run);
* :func:`check_urdf` (the plant's URDF file, before Pinocchio reads it): well-formed XML (the
  parser's reason), every link with an inertial has a positive mass and an inertia, at least one
  movable joint;
* :func:`check_built` (the built parts): as many ``command_names`` as commands, every metric
  channel one the run records.

Each raises a :class:`~slidingmodes.errors.ConfigError` naming the field and the fix.
"""

from __future__ import annotations

import difflib
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from ..errors import ConfigError
from . import schema as s
from .built import Built, BuiltCases, BuiltRun, BuiltSites


def _walk(value: Any, path: str) -> Iterator[tuple[str, Any]]:
    """Every (path, spec or value) under a validated spec."""
    yield path, value
    if isinstance(value, BaseModel):
        for name in type(value).model_fields:
            yield from _walk(getattr(value, name), f"{path}.{name}" if path else name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _walk(item, f"{path}[{i}]")


def _dim(ref: Any) -> int | None:
    """Dimension of a constant or sum reference (None: any, e.g. a scalar broadcast)."""
    if isinstance(ref, s.ConstantRef):
        return len(ref.value) if isinstance(ref.value, list) and len(ref.value) > 1 else None
    if isinstance(ref, s.CircleRef):
        return len(ref.center)
    if isinstance(ref, s.WaypointsRef) and ref.points and isinstance(ref.points[0], list):
        return len(ref.points[0])
    return None


def check_experiment(exp: s.Experiment, where: str) -> None:
    """The cross-field checks of the validated tables (module docstring)."""
    at = f"{where}: " if where else ""
    if exp.seed < 0:
        raise ConfigError(f"{at}seed = {exp.seed}: a seed is >= 0")
    for case, e in exp.case_experiments():
        pre = "" if case is None else f"cases.{case.name}: "
        names = [lv.name for lv in e.levels]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"{at}{pre}levels: the name {dup[0]!r} is used by more than one "
                              "level; give each level its own name")
        for path, v in _walk(e, ""):
            _check_node(path, v, at + pre)
        for i, m in enumerate(e.metrics):
            if not m.t_from < m.t_to:
                raise ConfigError(f"{at}{pre}metrics[{i}] ('{m.name}'): t_to = {m.t_to} must be "
                                  f"after t_from = {m.t_from}")


def check_windows(exp: s.Experiment, where: str) -> None:
    """Every ``[[metrics]]`` window starts inside the run (checked for a run, not for a build
    of a shorter experiment to inspect)."""
    at = f"{where}: " if where else ""
    for i, m in enumerate(exp.metrics):
        duration = exp.timing.duration
        if m.t_from >= duration:
            raise ConfigError(f"{at}metrics[{i}] ('{m.name}'): t_from = {m.t_from} s is not "
                              f"inside the run (duration {duration} s); lower t_from or "
                              "lengthen duration")


def _check_node(path: str, v: Any, at: str) -> None:
    name = path.rsplit(".", 1)[-1]
    if name in ("x0", "v0", "q0") and v is not None and not isinstance(v, BaseModel):
        vals = v if isinstance(v, list) else [v]
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in vals):
            raise ConfigError(f"{at}{path} = {v}: an initial state must be finite")
    if isinstance(v, s.SensorSpec):
        for j, (t0, t1) in enumerate(v.faults):
            if not (math.isfinite(t0) and math.isfinite(t1)) or not t0 < t1:
                raise ConfigError(f"{at}{path}.faults[{j}] = [{t0}, {t1}]: a fault interval "
                                  "[t0, t1) needs finite times with t0 < t1")
    if isinstance(v, s.SumRef):
        if not v.parts:
            raise ConfigError(f"{at}{path}.parts: a sum needs at least one part")
        dims = {d for d in (_dim(p) for p in v.parts) if d is not None}
        if len(dims) > 1:
            raise ConfigError(f"{at}{path}.parts: parts of dimensions {sorted(dims)} cannot be "
                              "added; give every part the task's dimension")


# ---------------------------------------------------------------------------------- URDF
def check_urdf(exp: s.Experiment, base_dir: Path | None, where: str) -> None:
    """The URDF of a ``type = "urdf"`` plant (module docstring); nothing for other plants."""
    plant = exp.plant
    if not isinstance(plant, s.UrdfPlant):
        return
    path = Path(plant.path)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        return  # the build names a missing file
    at = f"{where}: plant.path: {path}"
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"{at}: not a valid URDF (XML): {exc}") from None
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass = inertial.find("mass")
        try:
            value = float(mass.get("value", "nan")) if mass is not None else math.nan
        except ValueError:
            value = math.nan
        if not (value > 0 and math.isfinite(value)):
            given = mass.get("value") if mass is not None else "none"
            raise ConfigError(f"{at}: link '{name}' has mass {given}; an inertial needs a "
                              "positive mass")
        if inertial.find("inertia") is None:
            raise ConfigError(f"{at}: link '{name}' has a mass but no <inertia>; give its "
                              "inertia (ixx ... izz)")
    movable = [j for j in root.iter("joint") if j.get("type", "fixed") != "fixed"]
    if not movable:
        raise ConfigError(f"{at}: the robot has no movable joint (every joint is fixed): "
                          "nothing to control")


# ---------------------------------------------------------------------------- built parts
def _parts(built: Built) -> list[tuple[str, BuiltRun | BuiltSites]]:
    if isinstance(built, BuiltCases):
        return [(f"cases.{c.name}: ", c.parts) for c in built.cases]
    return [("", built)]


def check_built(exp: s.Experiment, built: Built, where: str) -> None:
    """``command_names`` sizes and the channels of ``[[metrics]]`` (module docstring)."""
    at = f"{where}: " if where else ""
    for pre, parts in _parts(built):
        names = exp.controller.command_names
        n_u = int(parts.world.n_u)
        if names is not None and len(names) != n_u and isinstance(parts, BuiltRun):
            raise ConfigError(f"{at}{pre}controller.command_names = {names}: {len(names)} names "
                              f"for {n_u} command(s); give one name per command")
    if not exp.metrics or isinstance(built, BuiltCases):
        return
    parts = built
    known = {"t", *parts.world.signal_specs()}
    controllers = ([st.controller for st in parts.sites] if isinstance(parts, BuiltSites)
                   else [parts.controller])
    for c in controllers:
        known.update(c.channel_specs())
    for sensor in parts.sensors:
        known.add(f"{sensor.label}_meas")
    for i, m in enumerate(exp.metrics):
        for ch in m.channels:
            base = ch.rsplit("_", 1)[0] if ch.rsplit("_", 1)[-1].isdigit() else ch
            if ch not in known and base not in known and not any(k.startswith(ch + "_")
                                                                 for k in known):
                near = difflib.get_close_matches(ch, sorted(known), n=5, cutoff=0.0)
                raise ConfigError(f"{at}metrics[{i}].channels: '{ch}' is not a channel of the "
                                  f"run; nearest: {', '.join(near)}")
