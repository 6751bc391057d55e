"""The tables of a scenario file: reading TOML safely and the ``[parameters]`` table.

:func:`read_toml` refuses, with a :class:`~slidingmodes.errors.ConfigError` naming the file,
what the TOML parser would take or fail on inelegantly: invalid UTF-8, a file over
:data:`MAX_FILE_BYTES`, nesting deeper than :data:`MAX_NESTING`, arrays over :data:`MAX_ARRAY`,
integers outside TOML's 64-bit range (or past Python's int-to-string limit).
:func:`params_model` turns a ``[parameters]`` table
into a pydantic model after :func:`check_parameter` has checked each entry (bound types, bounds
consistent, default of its type, within its bounds and choices).
"""

from __future__ import annotations

import json
import tomllib
import typing
from pathlib import Path
from typing import Any, Literal, get_origin

from pydantic import Field, create_model

from ..errors import ConfigError
from .scenario import ScenarioParams

PARAM_KEYS = {"default", "unit", "description", "gt", "ge", "lt", "le", "choices", "type"}


# ----------------------------------------------------------------------------- reading TOML
#: largest scenario file [bytes], deepest nesting of its tables and arrays [levels], and the
#: integer range of its values (TOML's: 64-bit signed)
MAX_FILE_BYTES = 4_000_000
MAX_NESTING = 32
#: longest array of a scenario file [elements]
MAX_ARRAY = 10_000
INT_RANGE = (-(2**63), 2**63 - 1)


def read_toml(path: Path) -> dict[str, Any]:
    """The file's tables; a syntax error names the file, line and column. Invalid UTF-8, a file
    over :data:`MAX_FILE_BYTES`, nesting deeper than :data:`MAX_NESTING` and integers outside
    TOML's 64-bit range are refused the same way (a :class:`ConfigError` naming the file)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scenario file not found: {p}")
    return parse_toml(p.read_bytes(), str(p))


def parse_toml(data: bytes, where: str) -> dict[str, Any]:
    """The tables of a scenario file's bytes (:func:`read_toml`; ``where`` names the file)."""
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"{where}: the file has {len(data)} bytes; a scenario file may have at "
                          f"most {MAX_FILE_BYTES}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{where}: line {line}: not valid UTF-8 (byte {data[exc.start]:#04x}); "
                          "save the file as UTF-8") from None
    _check_brackets(text, where)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{where}: tables or arrays nested too deeply (at most {MAX_NESTING} "
                          "levels)") from None
    except ValueError as exc:  # e.g. an integer past Python's int-to-string limit
        if "integer string conversion" in str(exc):
            raise ConfigError(f"{where}: an integer has thousands of digits; TOML integers are "
                              "64-bit (use a float such as 1e30)") from None
        raise ConfigError(f"{where}: a value cannot be read: {exc}") from None
    check_values(raw, where)
    return raw


def _check_brackets(text: str, where: str) -> None:
    """Refuse nesting deeper than :data:`MAX_NESTING` before the parser recurses into it (an
    upper estimate: brackets inside strings and comments count too, bounded at 4x the limit)."""
    depth = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            if depth > 4 * MAX_NESTING:
                raise ConfigError(f"{where}: tables or arrays nested too deeply (at most "
                                  f"{MAX_NESTING} levels)")
        elif ch in "]}":
            depth = max(0, depth - 1)


def check_values(raw: Any, where: str) -> None:
    """Nesting at most :data:`MAX_NESTING` levels, arrays of at most :data:`MAX_ARRAY` elements
    and integers in TOML's 64-bit range."""
    stack: list[tuple[Any, str, int]] = [(raw, "", 0)]
    while stack:
        value, path, depth = stack.pop()
        if depth > MAX_NESTING:
            raise ConfigError(f"{where}: {path or 'the file'}: nested more than {MAX_NESTING} "
                              "levels deep")
        if isinstance(value, dict):
            stack.extend((v, f"{path}.{k}" if path else str(k), depth + 1)
                         for k, v in value.items())
        elif isinstance(value, list):
            if len(value) > MAX_ARRAY:
                raise ConfigError(f"{where}: {path}: an array of {len(value)} elements; a "
                                  f"scenario file's arrays have at most {MAX_ARRAY}")
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value))
        elif (isinstance(value, int) and not isinstance(value, bool)
              and not INT_RANGE[0] <= value <= INT_RANGE[1]):
            raise ConfigError(f"{where}: {path}: the integer has {len(str(abs(value)))} digits; "
                              "TOML integers are 64-bit (use a float such as 1e30)")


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
        check_parameter(name, spec, tp, cons, where)
        fields[name] = (tp, Field(spec["default"], description=spec.get("description", ""),
                                  json_schema_extra={"unit": spec.get("unit", "")}, **cons))
    return create_model("FileParams", __base__=ScenarioParams, **fields)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_parameter(name: str, spec: dict[str, Any], tp: Any, cons: dict[str, Any],
                    where: str) -> None:
    """A ``[parameters]`` entry is consistent: numeric bounds on a numeric parameter, bounds
    that leave some value allowed, a default of the parameter's type within its bounds and
    choices, text for unit and description. Raises :class:`ConfigError` naming it."""
    at = f"{where}: [parameters] {name}"
    for key in ("unit", "description", "type"):
        if key in spec and not isinstance(spec[key], str):
            raise ConfigError(f"{at}: '{key}' must be a string, got {json.dumps(spec[key])}")
    numeric = tp in (int, float, list[int], list[float])
    for key, bound in cons.items():
        if not _is_number(bound) or bound != bound:
            raise ConfigError(f"{at}: bound '{key}' = {json.dumps(bound)} must be a number")
        if not numeric:
            raise ConfigError(f"{at}: bound '{key}' applies to numbers, but the parameter is "
                              f"{getattr(tp, '__name__', tp)} (default "
                              f"{json.dumps(spec.get('default'))})")
    for lo_key in ("gt", "ge"):
        for hi_key in ("lt", "le"):
            if lo_key in cons and hi_key in cons:
                lo, hi = cons[lo_key], cons[hi_key]
                if lo > hi or (lo == hi and (lo_key == "gt" or hi_key == "lt")):
                    raise ConfigError(f"{at}: bounds {lo_key} = {lo} and {hi_key} = {hi} allow "
                                      "no value")
    default = spec.get("default")
    values = default if isinstance(default, list) else [default]
    if isinstance(default, list) != (get_origin(tp) is list) and "choices" not in spec:
        raise ConfigError(f"{at}: default {json.dumps(default)} does not match type "
                          f"'{spec.get('type', getattr(tp, '__name__', tp))}'")
    item = typing.get_args(tp)[0] if get_origin(tp) is list else tp
    checks = {float: _is_number, int: lambda x: _is_number(x) and float(x).is_integer(),
              bool: lambda x: isinstance(x, bool), str: lambda x: isinstance(x, str)}
    ok = checks.get(item)
    if ok is not None and not all(ok(v) for v in values):
        raise ConfigError(f"{at}: default {json.dumps(default)} is not of type "
                          f"'{spec.get('type', getattr(item, '__name__', item))}'")
    if "choices" in spec and default not in spec["choices"]:
        raise ConfigError(f"{at}: default {json.dumps(default)} is not one of the choices "
                          f"{json.dumps(spec['choices'])}")
    ops = {"gt": (float.__gt__, ">"), "ge": (float.__ge__, ">="), "lt": (float.__lt__, "<"),
           "le": (float.__le__, "<=")}
    for key, bound in cons.items():
        fn, sym = ops[key]
        for v in values:
            if isinstance(v, (int, float)) and _is_number(v) and not fn(float(v), float(bound)):
                raise ConfigError(f"{at}: default {json.dumps(default)} is outside its bounds "
                                  f"(must be {sym} {bound})")
