"""``${...}`` expressions of scenario files: safe arithmetic over the file's parameters.

A string value that is exactly ``"${expr}"`` is replaced by the value of ``expr``; a string that
contains ``${expr}`` parts is interpolated (``"run-${F_r}"``). Expressions may use numbers, the
file's parameters, ``pi``, ``e``, ``inf``, ``+ - * / // % **``, unary minus, lists and indexing,
comparisons (``in`` too), ``and``/``or``/``not``, ``a if c else b``, and the functions ``sin cos
tan asin acos atan atan2 sqrt exp log log10 abs min max radians degrees isnan isfinite len``.
Nothing else (no attributes, no imports, no calls of anything not listed) is evaluated.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError

_FULL = re.compile(r"^\$\{(.*)\}$", re.DOTALL)
_PART = re.compile(r"\$\{([^}]*)\}")

_FUNCS: dict[str, Any] = {
    name: getattr(math, name)
    for name in ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log",
                 "log10", "radians", "degrees")
}
_FUNCS.update({"abs": abs, "min": min, "max": max, "float": float, "int": int,
               "isnan": math.isnan, "isfinite": math.isfinite, "len": len})
_CONSTS = {"pi": math.pi, "e": math.e, "inf": math.inf, "true": True, "false": False,
           "True": True, "False": False}
_BIN = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
        ast.Pow: operator.pow}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne,
        ast.In: lambda a, b: a in b, ast.NotIn: lambda a, b: a not in b}


def evaluate(expr: str, names: Mapping[str, Any], *, where: str = "") -> Any:
    """Value of the expression ``expr`` with the parameters ``names``."""
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"{where}: cannot parse the expression '${{{expr}}}': {exc.msg}") from None

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in _CONSTS:
                return _CONSTS[node.id]
            valid = sorted([*names, *_CONSTS])
            raise ConfigError(f"{where}: unknown name '{node.id}' in '${{{expr}}}'; parameters "
                              f"and constants: {', '.join(valid)}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            return _BIN[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else (+v if isinstance(node.op, ast.UAdd)
                                                             else not v)
        if isinstance(node, (ast.List, ast.Tuple)):
            return [ev(x) for x in node.elts]
        if isinstance(node, ast.Subscript):
            return ev(node.value)[ev(node.slice)]
        if isinstance(node, ast.Compare) and all(type(o) in _CMP for o in node.ops):
            left = ev(node.left)
            for op, comp in zip(node.ops, node.comparators):
                right = ev(comp)
                if not _CMP[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.BoolOp):
            if isinstance(node.op, ast.And):
                val: Any = True
                for x in node.values:
                    val = ev(x)
                    if not val:
                        return val
                return val
            val = False
            for x in node.values:
                val = ev(x)
                if val:
                    return val
            return val
        if isinstance(node, ast.IfExp):
            return ev(node.body) if ev(node.test) else ev(node.orelse)
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCS and not node.keywords):
            return _FUNCS[node.func.id](*[ev(a) for a in node.args])
        raise ConfigError(f"{where}: '${{{expr}}}' uses something an expression may not "
                          f"({type(node).__name__}); see slidingmodes.experiment.expressions")

    try:
        return ev(tree)
    except ConfigError:
        raise
    except (ArithmeticError, TypeError, ValueError, IndexError, KeyError) as exc:
        raise ConfigError(f"{where}: cannot evaluate '${{{expr}}}': {exc}") from None


def substitute(value: Any, names: Mapping[str, Any], path: str = "") -> Any:
    """``value`` with every ``${...}`` replaced (recursively through tables and arrays)."""
    if isinstance(value, dict):
        return {k: substitute(v, names, f"{path}.{k}" if path else k) for k, v in value.items()}
    if isinstance(value, list):
        return [substitute(v, names, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, str):
        m = _FULL.match(value)
        if m and "${" not in m.group(1):
            return evaluate(m.group(1), names, where=path)
        if "${" in value:
            return _PART.sub(lambda mm: str(evaluate(mm.group(1), names, where=path)), value)
    return value
