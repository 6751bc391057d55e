"""A contact that appears inside the motion's path, refused before running (issue 13.5).

A spring contact (``type = "spring_contact"``: a load cell, a wall) with ``t_on`` > 0 exists only
from t_on on: the simulated cell *appears* at x_e at that instant. When a force-limited objective
(Sec. II-D) is tracking a reference x_r that is then already past the cell, the force jumps at
t_on to about k_e (x_r(t_on) - x_e) in one integration step: an impact that no sampled
controller can limit, since the controller learns of the contact only from the force it samples
afterwards. A force limit is a safety limit that must hold for every input the sampling can
represent; this input is not one (nothing moves into the cell: the cell moves into the stack).
So an experiment whose reference at t_on (0 < t_on < duration) presses the cell with more than
its force limit,

    k_e (x_r(t_on) - x_e) > F_r,

is refused before running, naming the contact's ``t_on`` (and the parameter that sets it) and the
times at which it would not press. The approach *speed* at which the limit holds against a cell
that is in the way all along is :func:`.schema_sampling.check_approach_speed`'s refusal. A
contact present from t = 0 (t_on = 0) is an initial condition, not an event: a run that starts
preloaded beyond F_r is run, and its pass flags judge it (the force-limit flag fails: exit 3).
x_r(t_on) stands for the stack's position, which it is only while the stack tracks: a fast
reference's lagging stack (about 0.7 um behind at 1e4 rad/s) can meet a cell appearing at the
reference's trough already pressed, which this check does not see and the run's force-limit flag
then fails.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError
from . import schema as s
from .build_parts import reference
from .schema_sampling import set_by


def _free_times(ref: Any, x_free: float, t_on: float, horizon: float) -> str:
    """A hint: the first time after t_on at which the reference is clear of ``x_free``."""
    ts = np.linspace(t_on, t_on + horizon, 4001)
    xs = np.array([float(ref.evaluate(float(t))[0][0]) for t in ts])
    ok = np.flatnonzero(xs <= x_free)
    if ok.size:
        return f"e.g. t_on = {float(ts[ok[0]]):.6g} s, where x_r = {float(xs[ok[0]]):.6g} m"
    return "a later t_on, when the reference has retracted"


def check_contact_onset(exp: s.Experiment, template: Any = None,
                        parameters: Mapping[str, Any] | None = None, where: str = "") -> None:
    """Refuse a spring contact that appears where the force-limited reference already presses it
    beyond its limit (module docstring)."""
    for case, e in exp.case_experiments():
        base_env = ("environment" if case is None or case.environment is None
                    else f"cases.{case.name}.environment")
        for ei, env in enumerate(e.environment):
            if not (isinstance(env, s.SpringContact) and env.device is None and env.k_e > 0
                    and 0 < env.t_on < e.timing.duration):
                continue  # t_on = 0: the run starts in contact (an initial preload, judged)
            for lvl in e.levels:
                for obj in lvl.objectives:
                    if not (isinstance(obj, s.ForceLimitedSpec)
                            and obj.reference_origin == "absolute"):
                        continue
                    ref = reference(obj.reference)
                    if ref.dim != 1:
                        continue
                    x_r = float(ref.evaluate(env.t_on)[0][0])
                    press = env.k_e * (x_r - env.x_e)
                    if not (math.isfinite(press) and press > obj.F_r):
                        continue
                    field = f"{base_env}[{ei}].t_on"
                    names = set_by(template, field, parameters or {})
                    who = (f" (set by parameter {', '.join(repr(n) for n in names)})"
                           if names else "")
                    at = f"{where}: " if where else ""
                    x_free = env.x_e + obj.F_r / env.k_e
                    hint = _free_times(ref, x_free, env.t_on, max(1.0, 4.0 * env.t_on))
                    raise ConfigError(
                        f"{at}{field}{who}: the contact appears at t = {env.t_on:g} s with the "
                        f"reference at x_r = {x_r:.6g} m, {x_r - env.x_e:.3g} m past x_e = "
                        f"{env.x_e:.6g} m: the force would jump to k_e (x_r - x_e) = {press:.4g} N "
                        f"> F_r = {obj.F_r:g} N at once, which no controller can limit (it "
                        f"learns of the contact from the force it samples afterwards); let it "
                        f"appear where x_r(t_on) <= x_e + F_r / k_e = {x_free:.6g} m ({hint})")
