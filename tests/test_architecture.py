"""The architecture as a contract: import layers, no cycles, no private names across modules, and
small pieces (no module over 600 lines, no function over 120 lines).

The layers are the ``[tool.importlinter]`` contract in pyproject.toml (``lint-imports`` in CI);
the rest is read here from the source with ``ast``. What still breaks a rule belongs to a piece of
the redesign (issue 8) that another branch is doing; it is listed below, exactly, and each list
must match what the source has: an entry that is no longer needed fails the test too, so the
lists can only shrink (to empty).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGE = SRC / "slidingmodes"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120

# -- what still breaks a rule: nothing; an entry added here must say why and shrink back -------
#: import cycles between modules (strongly connected components of the module import graph)
ALLOWED_CYCLES: set[frozenset[str]] = set()
#: (importing module, imported module, private name)
ALLOWED_PRIVATE_IMPORTS: set[tuple[str, str, str]] = set()
#: modules over MAX_MODULE_LINES lines
ALLOWED_LONG_MODULES: set[str] = set()
#: (module, function) over MAX_FUNCTION_LINES lines
ALLOWED_LONG_FUNCTIONS: set[tuple[str, str]] = set()
#: modules that define their own FloatArray (the one alias is slidingmodes.core.types')
ALLOWED_FLOAT_ARRAY_DEFINITIONS: set[str] = set()
#: re-export modules kept during a move; delete each (and its entry) when nothing imports it
TRANSITIONAL_REEXPORTS: dict[str, str] = {}


# -- reading the source --------------------------------------------------------------------------
def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()
TREES = {name: ast.parse(p.read_text(encoding="utf-8"), str(p)) for name, p in MODULES.items()}


def _imports(name: str) -> list[tuple[str, str | None]]:
    """(imported module, imported name or None) for every import of slidingmodes in ``name``,
    wherever it stands (module level, functions, TYPE_CHECKING blocks)."""
    is_pkg = MODULES[name].name == "__init__.py"
    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(TREES[name]):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "slidingmodes":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in MODULES:
                    out.append((sub, None))
                elif target in MODULES:
                    out.append((target, alias.name))
        elif isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name in MODULES]
    return out


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = defaultdict(set)
    for name in MODULES:
        g[name] |= {m for m, _ in _imports(name) if m != name}
    return g


def strongly_connected(graph: dict[str, set[str]]) -> set[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: set[frozenset[str]] = set()
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    x = stack.pop()
                    on_stack.discard(x)
                    comp.add(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    found.add(frozenset(comp))
    return found


# -- the checks ----------------------------------------------------------------------------------
def test_import_layers_contract() -> None:
    """The layers of pyproject.toml's [tool.importlinter] hold (unmatched ignores fail too)."""
    pytest.importorskip("importlinter")
    from importlinter.cli import lint_imports

    status = lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True, no_logo=True)
    assert status == 0, "an import breaks the layers: run `lint-imports` for the chain"


def test_cycle_finder_finds_a_cycle() -> None:
    """The cycle check can fail: a small graph with one cycle of three and a tail."""
    g = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert strongly_connected(g) == {frozenset({"a", "b", "c"})}


def test_no_import_cycles() -> None:
    cycles = strongly_connected(_graph())
    assert cycles - ALLOWED_CYCLES == set(), "new import cycles"
    assert ALLOWED_CYCLES - cycles == set(), "cycles gone: remove them from ALLOWED_CYCLES"


def test_no_private_names_across_modules() -> None:
    found = {(name, mod, attr) for name in MODULES for mod, attr in _imports(name)
             if attr is not None and attr.startswith("_") and not attr.startswith("__")
             and mod != name}
    assert found - ALLOWED_PRIVATE_IMPORTS == set(), "private names imported from another module"
    assert ALLOWED_PRIVATE_IMPORTS - found == set(), \
        "no longer imported: remove them from ALLOWED_PRIVATE_IMPORTS"


def test_module_and_function_sizes() -> None:
    long_modules = {name for name, p in MODULES.items()
                    if len(p.read_text(encoding="utf-8").splitlines()) > MAX_MODULE_LINES}
    long_functions = {(name, node.name) for name, tree in TREES.items() for node in ast.walk(tree)
                      if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                      and node.end_lineno is not None
                      and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES}
    assert long_modules - ALLOWED_LONG_MODULES == set(), f"modules over {MAX_MODULE_LINES} lines"
    assert ALLOWED_LONG_MODULES - long_modules == set(), "short now: remove from the allow-list"
    assert long_functions - ALLOWED_LONG_FUNCTIONS == set(), \
        f"functions over {MAX_FUNCTION_LINES} lines"
    assert ALLOWED_LONG_FUNCTIONS - long_functions == set(), "short now: remove from the allow-list"


def test_one_float_array_alias() -> None:
    """``FloatArray`` is defined once (slidingmodes.core.types); everything else imports it."""
    defined = {name for name, tree in TREES.items() for node in tree.body
               if isinstance(node, ast.Assign)
               and any(isinstance(t, ast.Name) and t.id == "FloatArray" for t in node.targets)}
    assert defined - ALLOWED_FLOAT_ARRAY_DEFINITIONS == {"slidingmodes.core.types"}
    assert ALLOWED_FLOAT_ARRAY_DEFINITIONS <= defined, "gone: remove from the allow-list"


def test_transitional_reexports_are_still_needed() -> None:
    """Each re-export module only re-exports its new home and still has an importer."""
    graph = _graph()
    for shim, home in TRANSITIONAL_REEXPORTS.items():
        assert shim in MODULES, f"{shim} is gone: remove it from TRANSITIONAL_REEXPORTS"
        assert {m for m, _ in _imports(shim)} == {home}
        users = sorted(name for name, deps in graph.items() if shim in deps)
        assert users, f"nothing imports {shim} any more: delete it and its entry"



def test_the_command_line_starts_without_the_numerical_stack() -> None:
    """`import slidingmodes.cli` stays light (a fast start; Ctrl-C while it loads is handled by
    `main`, which runs before Pinocchio, numba or the engine are imported)."""
    import subprocess
    import sys

    code = ("import sys, slidingmodes.cli; print(sorted(m for m in ('numba', 'pinocchio', "
            "'matplotlib', 'slidingmodes.engine', 'mujoco') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
