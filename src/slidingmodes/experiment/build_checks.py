"""Checks and post-processing shared by the experiment builders: the five-bar's workspace along
a handle reference, the options of a preset, the generic ``[[metrics]]`` of a file."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from ..core.trajectory import Trajectory
from ..errors import ConfigError, ModelError, ParameterError
from ..references import Circle, Reference
from . import schema as s

#: smallest singular value [m/rad] of the five-bar's J_r allowed along a handle reference
FIVE_BAR_MIN_SINGULAR = 0.02


def check_five_bar_workspace(pl: Any, ref: Reference, duration: float, where: str) -> None:
    """A five-bar handle reference must stay in the workspace of the home assembly mode, away
    from singular postures (J_r's smallest singular value >= FIVE_BAR_MIN_SINGULAR). A circle is
    checked all round (73 points), any other reference at 201 instants of [0, duration]."""
    if isinstance(ref, Circle):
        field = f"{where}.radius"
        given: Any = ref.radius
        th = np.linspace(0.0, 2.0 * math.pi, 73)
        pts = ref.center + ref.radius * np.column_stack([np.cos(th), np.sin(th)])
    else:
        field, given = where, "the reference"
        pts = ref.sample(np.linspace(0.0, duration, 201))
    for P in pts:
        try:
            q = pl.closed_configuration(pl.inverse_kinematics(P))
            smin = float(np.linalg.svd(pl.handle_jacobian(q), compute_uv=False)[-1])
            P_fk = pl.handle_position(q[list(pl.actuated)])
        except ModelError as exc:
            raise ParameterError(field, given, "a handle path inside the five-bar's workspace "
                                 f"[m] ({exc})") from None
        if not np.allclose(P_fk, P, rtol=0.0, atol=1e-9):
            raise ParameterError(field, given, "a handle path inside the home assembly mode [m] "
                                 f"(the upper-elbow closure does not reach P = "
                                 f"{P.round(4).tolist()} m)")
        if smin < FIVE_BAR_MIN_SINGULAR:
            raise ParameterError(field, given, "a handle path away from singular postures [m] "
                                 f"(J_r's smallest singular value {smin:.3g} m/rad at "
                                 f"P = {P.round(4).tolist()} m)")


def preset_options(kind: type[BaseModel], preset: str, options: dict[str, Any]) -> Any:
    """A preset's ``preset_options`` validated by the pydantic model ``kind`` (unknown or
    missing keys are a ConfigError naming the preset and what it takes)."""
    try:
        return kind(**options)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err.get("loc", ()))
        raise ConfigError(f"preset_options.{loc}: {err.get('msg')} (preset '{preset}' takes "
                          f"{', '.join(kind.model_fields)})") from None


def generic_metrics(traj: Trajectory, defs: list[s.MetricDef]) -> dict[str, float]:
    """The ``[[metrics]]`` of a file: each a statistic of one channel (or of the norm of
    several) over a time window."""
    out: dict[str, float] = {}
    t = traj["t"]
    for d in defs:
        arrs = [traj[c] for c in d.channels]
        x = arrs[0] if len(arrs) == 1 else np.sqrt(np.sum([a * a for a in arrs], axis=0))
        win = (t >= d.t_from) & (t <= d.t_to)
        xs = x[win]
        if xs.size == 0:
            out[d.name] = math.nan
            continue
        if d.kind == "rms":
            out[d.name] = float(np.sqrt(np.mean(xs * xs)))
        elif d.kind == "max_abs":
            out[d.name] = float(np.max(np.abs(xs)))
        elif d.kind == "max":
            out[d.name] = float(np.max(xs))
        elif d.kind == "min":
            out[d.name] = float(np.min(xs))
        elif d.kind == "mean":
            out[d.name] = float(np.mean(xs))
        elif d.kind == "final":
            out[d.name] = float(xs[-1])
        else:  # transitions
            out[d.name] = float(np.count_nonzero(xs[1:] != xs[:-1]))
    return out
