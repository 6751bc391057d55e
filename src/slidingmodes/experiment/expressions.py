"""``${...}`` expressions of scenario files: safe, bounded arithmetic over the file's parameters.

A string value that is exactly ``"${expr}"`` is replaced by the value of ``expr``; a string that
contains ``${expr}`` parts is interpolated (``"run-${F_r}"``). Expressions may use numbers, the
file's parameters, ``pi``, ``e``, ``inf``, ``+ - * / // % **``, unary minus, lists and indexing,
comparisons (``in`` too), ``and``/``or``/``not``, ``a if c else b``, and the functions ``sin cos
tan asin acos atan atan2 sqrt exp log log10 abs min max radians degrees isnan isfinite len``.
Nothing else (no attributes, no imports, no calls of anything not listed) is evaluated.

Evaluation is bounded, so that a shared file can neither hang the tool nor exhaust its memory
(each limit is checked *before* the operation that would exceed it, and refused with a
:class:`~slidingmodes.errors.ConfigError` naming the field):

* the expression text: at most :data:`MAX_TEXT` characters; its syntax tree at most
  :data:`MAX_DEPTH` levels deep and :data:`MAX_NODES` nodes;
* integers: at most :data:`MAX_INT_BITS` bits (``2**4096`` is refused, ``9**9**9**9`` and
  ``10**10**8`` are refused without being computed);
* lists and strings: at most :data:`MAX_ELEMENTS` elements (nested lists count every element,
  shared or not) or characters;
* total work: at most :data:`MAX_OPERATIONS` evaluated nodes per expression.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Callable, Mapping
from functools import lru_cache
from typing import Any

from ..errors import ConfigError, nearest_first

#: longest expression text [characters]
MAX_TEXT = 2000
#: deepest syntax tree [levels] and most nodes of one expression
MAX_DEPTH = 40
MAX_NODES = 1000
#: largest integer an expression may build [bits] (about 1233 decimal digits)
MAX_INT_BITS = 4096
#: most elements of a list (all nesting levels counted) or characters of a string
MAX_ELEMENTS = 100_000
#: most evaluated nodes of one expression
MAX_OPERATIONS = 100_000
#: parsed expression texts kept (:func:`_parse`; a built-in file has a few hundred)
PARSED_KEPT = 4096

_FULL = re.compile(r"^\$\{(.*)\}$", re.DOTALL)
_PART = re.compile(r"\$\{([^}]*)\}")

_FUNCS: dict[str, Callable[..., Any]] = {
    name: getattr(math, name)
    for name in ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log",
                 "log10", "radians", "degrees")
}
_FUNCS.update({"abs": abs, "min": min, "max": max, "float": float, "int": int,
               "isnan": math.isnan, "isfinite": math.isfinite, "len": len})
_CONSTS = {"pi": math.pi, "e": math.e, "inf": math.inf, "true": True, "false": False,
           "True": True, "False": False}
_BIN: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
    ast.Pow: operator.pow}
_CMP: dict[type[ast.cmpop], Callable[[Any, Any], bool]] = {
    ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
    ast.Eq: operator.eq, ast.NotEq: operator.ne,
    ast.In: lambda a, b: a in b, ast.NotIn: lambda a, b: a not in b}


class _Limit(Exception):
    """Internal: a bound of the module docstring would be exceeded (message: which)."""


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _size(value: Any, budget: int = MAX_ELEMENTS) -> int:
    """Elements of ``value`` (a list counts all its nested elements), stopping past ``budget``."""
    if isinstance(value, str):
        return len(value)
    if not isinstance(value, list):
        return 1
    total = 0
    stack: list[Any] = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            total += len(item)
            if total > budget:
                return total
            stack.extend(x for x in item if isinstance(x, list))
    return total


def _check_value(value: Any) -> Any:
    if _is_int(value) and value.bit_length() > MAX_INT_BITS:
        raise _Limit(f"an integer of more than {MAX_INT_BITS} bits")
    if isinstance(value, (list, str)) and _size(value) > MAX_ELEMENTS:
        raise _Limit(f"a list or string of more than {MAX_ELEMENTS} elements")
    return value


def _bits(x: int) -> int:
    return max(1, abs(x).bit_length())


def _binary(op: type[ast.operator], a: Any, b: Any) -> Any:
    """``a op b``, refused before it is computed when its result would exceed a bound."""
    if op is ast.Pow and _is_int(a) and _is_int(b) and b > 0 and abs(a) > 1:
        if (_bits(a) - 1) * b > MAX_INT_BITS:  # |a|**b >= 2**((bits(a) - 1) b)
            raise _Limit(f"an integer power of more than {MAX_INT_BITS} bits")
    if op is ast.Mult:
        if _is_int(a) and _is_int(b) and _bits(a) + _bits(b) > MAX_INT_BITS + 1:
            raise _Limit(f"an integer product of more than {MAX_INT_BITS} bits")
        for seq, n in ((a, b), (b, a)):
            if isinstance(seq, (list, str)) and _is_int(n) and n > 0:
                if _size(seq) * n > MAX_ELEMENTS:
                    raise _Limit(f"a repeated list or string of more than {MAX_ELEMENTS} elements")
    if op is ast.Mod and isinstance(a, str):
        raise _Limit("string formatting with '%'")
    return _check_value(_BIN[op](a, b))


def _depth(tree: ast.AST) -> int:
    """Depth of the syntax tree, without recursion."""
    deepest = 0
    stack = [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node))
    return deepest


@lru_cache(maxsize=PARSED_KEPT)
def _parse(expr: str) -> ast.Expression:
    """The checked syntax tree of ``expr``, kept per text (a sweep's runs resolve the same
    file's expressions once a run; the evaluator only reads the tree). A refused text raises
    each time (nothing is kept for it)."""
    if len(expr) > MAX_TEXT:
        raise _Limit(f"more than {MAX_TEXT} characters")
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except (RecursionError, MemoryError):
        raise _Limit(f"more than {MAX_DEPTH} levels of nesting") from None
    n_nodes = sum(1 for _ in ast.walk(tree))
    if n_nodes > MAX_NODES:
        raise _Limit(f"more than {MAX_NODES} terms")
    if _depth(tree) > MAX_DEPTH:
        raise _Limit(f"more than {MAX_DEPTH} levels of nesting")
    return tree


class _Evaluator:
    """Evaluates one parsed expression, counting its operations."""

    def __init__(self, names: Mapping[str, Any], expr: str, where: str) -> None:
        self.names = names
        self.expr = expr
        self.where = where
        self.operations = 0

    def unknown(self, name: str) -> ConfigError:
        valid = nearest_first(name, sorted({*self.names, *_CONSTS}))
        return ConfigError(f"{self.where}: unknown name '{name}' in '${{{self.expr}}}'; "
                           f"parameters and constants, nearest first: {', '.join(valid)}")

    def ev(self, node: ast.AST) -> Any:
        self.operations += 1
        if self.operations > MAX_OPERATIONS:
            raise _Limit(f"more than {MAX_OPERATIONS} operations")
        if isinstance(node, ast.Expression):
            return self.ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool)):
            return _check_value(node.value)
        if isinstance(node, ast.Name):
            if node.id in self.names:
                return self.names[node.id]
            if node.id in _CONSTS:
                return _CONSTS[node.id]
            raise self.unknown(node.id)
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            return _binary(type(node.op), self.ev(node.left), self.ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
            v = self.ev(node.operand)
            if isinstance(node.op, ast.Not):
                return not v
            return -v if isinstance(node.op, ast.USub) else +v
        if isinstance(node, (ast.List, ast.Tuple)):
            return _check_value([self.ev(x) for x in node.elts])
        if isinstance(node, ast.Subscript):
            return self.ev(node.value)[self.ev(node.slice)]
        if isinstance(node, ast.Compare) and all(type(o) in _CMP for o in node.ops):
            return self.compare(node)
        if isinstance(node, ast.BoolOp):
            return self.boolean(node)
        if isinstance(node, ast.IfExp):
            return self.ev(node.body) if self.ev(node.test) else self.ev(node.orelse)
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCS and not node.keywords):
            return _check_value(_FUNCS[node.func.id](*[self.ev(a) for a in node.args]))
        raise ConfigError(f"{self.where}: '${{{self.expr}}}' uses something an expression may not "
                          f"({type(node).__name__}); see slidingmodes.experiment.expressions")

    def compare(self, node: ast.Compare) -> bool:
        left = self.ev(node.left)
        for op, comp in zip(node.ops, node.comparators):
            right = self.ev(comp)
            if not _CMP[type(op)](left, right):
                return False
            left = right
        return True

    def boolean(self, node: ast.BoolOp) -> Any:
        stop_when = not isinstance(node.op, ast.And)  # 'and' stops at a false value, 'or' at a true
        val: Any = not stop_when
        for x in node.values:
            val = self.ev(x)
            if bool(val) is stop_when:
                return val
        return val


def evaluate(expr: str, names: Mapping[str, Any], *, where: str = "") -> Any:
    """Value of the expression ``expr`` with the parameters ``names`` (bounded: module docstring).

    Raises:
        ConfigError: naming ``where`` (the field), for a syntax error, an unknown name, a
            construct an expression may not use, a failed operation or an exceeded bound.
    """
    try:
        tree = _parse(expr)
        return _Evaluator(names, expr, where).ev(tree)
    except ConfigError:
        raise
    except SyntaxError as exc:
        raise ConfigError(f"{where}: cannot parse the expression '${{{_short(expr)}}}': "
                          f"{exc.msg}") from None
    except _Limit as exc:
        raise ConfigError(f"{where}: the expression '${{{_short(expr)}}}' is refused: it would "
                          f"need {exc} (limits: slidingmodes.experiment.expressions)") from None
    except (ArithmeticError, TypeError, ValueError, IndexError, KeyError, RecursionError) as exc:
        raise ConfigError(f"{where}: cannot evaluate '${{{_short(expr)}}}': {exc}") from None


def _short(expr: str, n: int = 80) -> str:
    return expr if len(expr) <= n else expr[:n] + "..."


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
            out = _PART.sub(lambda mm: str(evaluate(mm.group(1), names, where=path)), value)
            if len(out) > MAX_ELEMENTS:
                raise ConfigError(f"{path}: the interpolated string would have more than "
                                  f"{MAX_ELEMENTS} characters")
            return out
    return value
