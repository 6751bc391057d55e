"""Writing scenario files: TOML text of nested tables, and the file of a study."""

from __future__ import annotations

import json
import math
from typing import Any

from .scenario import Scenario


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
    values = {k: v for k, v in scenario.parameters({}).model_dump().items()
              if not (isinstance(v, float) and not math.isfinite(v))}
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
