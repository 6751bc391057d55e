"""Fuzzing the scenario files (issue 13.11): mutations of every exported built-in file go through
``describe`` and a short ``run``, and the CLI never fails internally.

The mutations (seeded, the same on every run): a deleted key, a duplicated line, a retyped value
(text, huge, negative, zero, boolean, empty array or table, a list), a key swapped with its value,
a truncated file, a huge array, nesting past and below the reader's limit, bad ``${...}``
expressions. The invariant: exit status 0, 2 or 3 -- never an internal error (exit 1 with
'internal error'), never a traceback -- and ``describe`` within :data:`DESCRIBE_TIME` seconds.
The CLI's ``main()`` runs in-process (no subprocesses); the runs are shortened to a few control
periods through the file's own ``duration`` so that the whole test stays within a few tens of
seconds of CPU.
"""

from __future__ import annotations

import copy
import random
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from slidingmodes.cli import main
from slidingmodes.experiment.file_tables import read_toml
from slidingmodes.experiment.files import builtin_names
from slidingmodes.experiment.toml_write import dump_toml

#: the longest a describe may take [s] (the machine is shared; a hang would take far longer)
DESCRIBE_TIME = 8.0
#: mutations per file through describe, and how many of them also run
N_DESCRIBE = 8
N_RUN = 2
#: the shortened run [s]
SHORT = 0.002

RETYPED: list[Any] = ["text", 1e300, -1, 0, True, [], {}, [1.0, 2.0, 3.0], 1e-300, "${1/0}"]
BAD_EXPRESSIONS = ["${", "${unknown_name}", "${9**9**9**9}", "${[0]*10**9}", "${1/0}", "${(}",
                   "${__import__('os').getcwd()}", "${(1).real}", "${'a'*10**8}",
                   "${" + "[" * 60 + "]" * 60 + "}"]


def _entries(tree: Any, out: list[tuple[Any, Any]] | None = None) -> list[tuple[Any, Any]]:
    """(container, key) of every entry of nested tables and arrays."""
    out = [] if out is None else out
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(
        tree, list) else []
    for k, v in list(items):
        out.append((tree, k))
        _entries(v, out)
    return out


def _nest(v: Any, depth: int) -> Any:
    for _ in range(depth):
        v = [v]
    return v


def _tree_mutation(kind: str) -> Callable[[dict[str, Any], random.Random], str]:
    def mutate(raw: dict[str, Any], rng: random.Random) -> str:
        tree = copy.deepcopy(raw)
        box, key = rng.choice(_entries(tree))
        if kind == "delete":
            del box[key]
        elif kind == "retype":
            box[key] = copy.deepcopy(rng.choice(RETYPED))
        elif kind == "swap" and isinstance(box, dict) and isinstance(box[key], (str, int, float)):
            value = box.pop(key)
            box[str(value)[:40] or "empty"] = key
        elif kind == "huge":
            box[key] = [1.0] * 200_000
        elif kind == "deep":
            box[key] = _nest(box[key], rng.choice([20, 40]))
        elif kind == "expression":
            box[key] = rng.choice(BAD_EXPRESSIONS)
        return dump_toml(tree)

    return mutate


def _duplicate(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    i = rng.choice([j for j, ln in enumerate(lines) if "=" in ln and not ln.startswith("#")])
    return "\n".join([*lines[:i + 1], lines[i], *lines[i + 1:]]) + "\n"


def _truncate(text: str, rng: random.Random) -> str:
    return text[: rng.randrange(len(text))]


TREE_KINDS = ["delete", "retype", "swap", "huge", "deep", "expression"]


def _mutants(name: str, raw: dict[str, Any], text: str) -> list[tuple[str, str]]:
    rng = random.Random(zlib.crc32(name.encode()))
    kinds = [*TREE_KINDS, "duplicate", "truncate"]
    out = []
    for i in range(N_DESCRIBE):
        kind = kinds[i % len(kinds)] if i < len(kinds) else rng.choice(kinds)
        if kind == "duplicate":
            out.append((kind, _duplicate(text, rng)))
        elif kind == "truncate":
            out.append((kind, _truncate(text, rng)))
        else:
            out.append((kind, _tree_mutation(kind)(raw, rng)))
    return out


def _shortened(raw: dict[str, Any]) -> dict[str, Any]:
    """The file's tables with its run shortened to :data:`SHORT` seconds."""
    tree = copy.deepcopy(raw)
    tree.pop("__text__", None)
    params = tree.get("parameters", {})
    if isinstance(params.get("duration"), dict):
        params["duration"]["default"] = SHORT
    elif "duration" in params:
        params["duration"] = SHORT
    return tree


def _check(args: list[str], capsys: pytest.CaptureFixture[str], what: str) -> tuple[int, float]:
    capsys.readouterr()
    t0 = time.perf_counter()
    rc = main(args)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert rc in (0, 2, 3), f"{what}: exit {rc}: {err[-800:]}"
    assert "internal error" not in err and "Traceback" not in err, f"{what}: {err[-800:]}"
    return rc, elapsed


@pytest.mark.parametrize("name", builtin_names())
def test_mutated_builtin_files_never_fail_internally(
        name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exported = tmp_path / f"{name}.toml"
    assert main(["export", name, "--out", str(exported)]) == 0
    raw = _shortened(read_toml(exported))
    text = dump_toml(raw)
    # untimed: the unmutated file once, so that a cold kernel cache's one-time compile (minutes
    # for the limits' kernels on a loaded machine) is not counted as the evaluation of a file
    base = tmp_path / "base.toml"
    base.write_text(text)
    _check(["describe", str(base)], capsys, f"{name} (unmutated, describe)")
    statuses = []
    for i, (kind, mutant) in enumerate(_mutants(name, raw, text)):
        path = tmp_path / f"m{i}.toml"
        path.write_text(mutant)
        rc, elapsed = _check(["describe", str(path)], capsys, f"{name} {kind} (describe)")
        assert elapsed < DESCRIBE_TIME, f"{name} {kind}: describe took {elapsed:.1f} s"
        statuses.append(rc)
        if i < N_RUN or (rc == 0 and i < N_RUN + 2):
            _check(["run", str(path), "--quiet", "--json", "--no-figures", "--overwrite",
                    "--out", str(tmp_path / f"run{i}")], capsys, f"{name} {kind} (run)")
    print(f"{name}: describe statuses {statuses}")
    assert 2 in statuses  # the mutations do reach the checks


@pytest.mark.parametrize("name", ["pzt-force-limit"])
def test_shortened_file_runs(name: str, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    exported = tmp_path / f"{name}.toml"
    assert main(["export", name, "--out", str(exported)]) == 0
    path = tmp_path / "short.toml"
    path.write_text(dump_toml(_shortened(read_toml(exported))))
    rc, _ = _check(["run", str(path), "--quiet", "--json", "--no-figures", "--out",
                    str(tmp_path / "run")], capsys, name)
    assert rc in (0, 3)
