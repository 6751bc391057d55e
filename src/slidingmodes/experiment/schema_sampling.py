"""References the sampling cannot represent are refused before a run (issue 13.5).

A reference with content at or above the Nyquist frequency of the control period,
``omega >= pi / T``, is aliased by the controller's samples: what it tracks is not what the
file says, and no safety limit built on the reference (the force limit of Sec. II-D) can be
trusted. :func:`check_sampling` walks every objective's references (sinusoids and circles, also
inside sums and cases, and the force limit's own reference) and raises a
:class:`~slidingmodes.errors.ConfigError` naming the field, the parameter of the file that set it
(the ``${...}`` expression's names) and the limit.

:func:`check_approach_speed` refuses, for a force-limited objective (Sec. II-D) against a spring
contact, a reference faster than the force limit can stop (physics notes C, docs/limits.md).
The controller learns of the contact only from the force it samples every T: a stack that meets
the cell at speed v just after a sample presses k_e v T (plus c_e v) before any sampled law can
know, and the amplifier delays its answer by tau_a = 1 / (2 pi f_c) more; the law of eq. (8)
stops the motion at best within one further sample (deadbeat), pressing on by v T / 2 on
average. So the limit holds only for

    v < v_max = F_r / (c_e + k_e (1.5 T + tau_a))

and the stack meets the cell at the reference's speed. A reference whose peak speed max|x_r'|
(a sinusoid: |amplitude omega|; a ramp: 15/8 |end - start| / duration) reaches v_max is refused
naming its frequency (or duration) and the largest accepted value. Paper values (F_r = 11.5 N,
k_e = 10 N/um, T = 50 us, f_c = 20 kHz, A = 1 um): v_max = 13.9 mm/s, omega < 13862 rad/s; the
simulated onset lies between 14000 and 15000 rad/s (tests/test_force_limit_speed.py). Without
the law's half sample (any sampled controller) the bound is 19.8 mm/s.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Iterator, Mapping
from typing import Any

from pydantic import BaseModel

from ..errors import ConfigError
from . import schema as s


def _references(value: Any, path: str
                ) -> Iterator[tuple[str, s.SinusoidRef | s.CircleRef]]:
    """Every sinusoid or circle reference under ``value`` (a spec), with its path."""
    if isinstance(value, (s.SinusoidRef, s.CircleRef)):
        yield path, value
    elif isinstance(value, s.SumRef):
        for i, part in enumerate(value.parts):
            yield from _references(part, f"{path}.parts[{i}]")
    elif isinstance(value, BaseModel):
        for name in type(value).model_fields:
            yield from _references(getattr(value, name), f"{path}.{name}" if path else name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _references(item, f"{path}[{i}]")


def _raw_at(template: Any, path: str) -> Any:
    """The file's value at a dotted path like ``levels[0].objectives[0].reference.omega``."""
    node = template
    for part in path.replace("[", ".[").split("."):
        if not part:
            continue
        if part.startswith("["):
            idx = int(part[1:-1])
            if not isinstance(node, list) or idx >= len(node):
                return None
            node = node[idx]
        elif isinstance(node, Mapping):
            node = node.get(part)
        else:
            return None
    return node


def set_by(template: Any, path: str, parameters: Mapping[str, Any]) -> list[str]:
    """The file's parameters that the value at ``path`` is an expression of (empty when it is
    a literal)."""
    raw = _raw_at(template, path)
    if not (isinstance(raw, str) and raw.startswith("${") and raw.endswith("}")):
        return []
    try:
        tree = ast.parse(raw[2:-1].strip(), mode="eval")
    except SyntaxError:
        return []
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    return sorted(n for n in names if n in parameters)


def check_sampling(exp: s.Experiment, template: Any = None,
                   parameters: Mapping[str, Any] | None = None, where: str = "") -> None:
    """Refuse a reference with content at or above the Nyquist frequency ``pi / T`` of the
    control period ``T`` (module docstring)."""
    for case, e in exp.case_experiments():
        T = e.timing.control_period
        limit = math.pi / T
        base = "levels" if case is None or case.levels is None else f"cases.{case.name}.levels"
        for path, ref in _references(e.levels, base):
            omegas = ref.omega if isinstance(ref.omega, list) else [ref.omega]
            amps = getattr(ref, "amplitude", getattr(ref, "radius", 1.0))
            amps = amps if isinstance(amps, list) else [amps] * len(omegas)
            for i, w in enumerate(omegas):
                a = amps[i] if i < len(amps) else amps[-1]
                if a == 0 or not (abs(w) >= limit):
                    continue
                field = f"{path}.omega" + (f"[{i}]" if isinstance(ref.omega, list) else "")
                names = set_by(template, f"{path}.omega", parameters or {})
                who = f" (set by parameter {', '.join(repr(n) for n in names)})" if names else ""
                at = f"{where}: " if where else ""
                raise ConfigError(
                    f"{at}{field}{who} = {w:g} rad/s is at or above the Nyquist frequency "
                    f"pi / T = {limit:g} rad/s of the control period T = {T:g} s: the samples "
                    "cannot represent the reference; lower it below the limit or shorten T")


def _peak_speed(ref: Any) -> tuple[float, str, float] | None:
    """(max|x_r'|, the field that sets it, its per-unit factor) of a 1-D reference spec, or None
    when it is not one of the analytic kinds (waypoints)."""
    if isinstance(ref, s.ConstantRef):
        return 0.0, "", 0.0
    if isinstance(ref, s.SinusoidRef):
        a = ref.amplitude if isinstance(ref.amplitude, list) else [ref.amplitude]
        w = ref.omega if isinstance(ref.omega, list) else [ref.omega]
        amp = max(abs(float(x)) for x in a)
        return amp * max(abs(float(x)) for x in w), "omega", amp
    if isinstance(ref, s.RampRef):
        st = ref.start if isinstance(ref.start, list) else [ref.start]
        en = ref.end if isinstance(ref.end, list) else [ref.end]
        step = max(abs(float(b) - float(a)) for a, b in zip(st, en, strict=False))
        return 15.0 / 8.0 * step / ref.duration, "duration", 15.0 / 8.0 * step
    if isinstance(ref, s.SumRef):
        total = 0.0
        for part in ref.parts:
            one = _peak_speed(part)
            if one is None:
                return None
            total += one[0]
        return total, "", 0.0
    return None


def check_approach_speed(exp: s.Experiment, template: Any = None,
                         parameters: Mapping[str, Any] | None = None, where: str = "") -> None:
    """Refuse a force-limited reference faster than the force limit can stop (module
    docstring: v_max = F_r / (c_e + k_e (1.5 T + tau_a)))."""
    for case, e in exp.case_experiments():
        springs = [env for env in e.environment
                   if isinstance(env, s.SpringContact) and env.device is None and env.k_e > 0]
        if not springs:
            continue
        T = e.timing.control_period
        tau_a = (1.0 / (2.0 * math.pi * e.plant.amplifier_bandwidth)
                 if isinstance(e.plant, s.PiezoPlant) else 0.0)
        base = "levels" if case is None or case.levels is None else f"cases.{case.name}.levels"
        for li, lvl in enumerate(e.levels):
            for oi, obj in enumerate(lvl.objectives):
                if not isinstance(obj, s.ForceLimitedSpec):
                    continue
                peak = _peak_speed(obj.reference)
                if peak is None:
                    continue
                v_max = min(obj.F_r / (sp.c_e + sp.k_e * (1.5 * T + tau_a)) for sp in springs)
                speed, key, per = peak
                if speed < v_max:
                    continue
                path = f"{base}[{li}].objectives[{oi}].reference"
                field = f"{path}.{key}" if key else path
                names = set_by(template, field, parameters or {}) if key else []
                who = f" (set by parameter {', '.join(repr(n) for n in names)})" if names else ""
                fix = ""
                if key == "omega" and per > 0:
                    fix = f"lower it below {v_max / per:g} rad/s"
                elif key == "duration" and per > 0:
                    fix = f"make it longer than {per / v_max:g} s"
                fix = (fix + ", " if fix else "") + "or raise F_r"
                at = f"{where}: " if where else ""
                raise ConfigError(
                    f"{at}{field}{who}: the reference's peak speed {speed:g} m/s reaches the "
                    f"force limit's stopping speed v_max = F_r / (c_e + k_e (1.5 T + tau_a)) = "
                    f"{v_max:g} m/s (F_r = {obj.F_r:g} N, T = {T:g} s, tau_a = {tau_a:g} s): "
                    f"the contact force would pass F_r before the sampled law can stop the "
                    f"motion; {fix}")


def fields_named(template: Any, key: str, path: str = "") -> list[str]:
    """Dotted paths of every entry called ``key`` in the file's tables."""
    out: list[str] = []
    if isinstance(template, Mapping):
        for k, v in template.items():
            p = f"{path}.{k}" if path else str(k)
            if k == key:
                out.append(p)
            out += fields_named(v, key, p)
    elif isinstance(template, list):
        for i, v in enumerate(template):
            out += fields_named(v, key, f"{path}[{i}]")
    return out


def user_field(template: Any, field: str, parameters: Mapping[str, Any]) -> str:
    """Where the file sets a library argument named ``field`` (e.g. 'upper'), and the
    parameters it is an expression of: 'controller.actuation.saturation.upper, set by parameter
    'u_max'' -- or '' when the file has no (or no single) entry of that name."""
    key = field.split(".")[-1].split("[")[0]
    paths = fields_named(template, key)
    if len(paths) != 1:
        return ""
    names = set_by(template, paths[0], parameters)
    return paths[0] + (f", set by parameter {', '.join(repr(n) for n in names)}" if names else "")
