"""References the sampling cannot represent are refused before a run (issue 13.5).

A reference with content at or above the Nyquist frequency of the control period,
``omega >= pi / T``, is aliased by the controller's samples: what it tracks is not what the
file says, and no safety limit built on the reference (the force limit of Sec. II-D) can be
trusted. :func:`check_sampling` walks every objective's references (sinusoids and circles, also
inside sums and cases, and the force limit's own reference) and raises a
:class:`~slidingmodes.errors.ConfigError` naming the field, the parameter of the file that set it
(the ``${...}`` expression's names) and the limit.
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
