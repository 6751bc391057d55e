"""The verdicts of the check before a run, kept between runs.

The check ``run`` and ``sweep`` make before they simulate
(:func:`slidingmodes.linearize.precheck.check_before_run`)
costs seconds, most of them importing python-control (it imports ``scipy.signal``). Its verdict
depends only on the scenario's resolved parameters, the scenario's definition and the code. A
design found stable (or one the analysis cannot model, with the note it gave) is recorded under a
key hashing those; the next check of the same design reads the record instead of analysing again
(and never imports python-control). A design found unstable is never recorded: its refusal, with
the nearest stable values of the changed parameters, is computed every time.

The key hashes: the scenario's name and, for a scenario file, its text; every validated
parameter; the size and modification time of every source file of the installed package (so any
edit of the code or of a built-in invalidates every record); the versions of python-control,
SciPy and NumPy. Records are small JSON files beside the compiled engine's cache
(``$NUMBA_CACHE_DIR/slidingmodes-checks`` when that is set, else the package's
``__pycache__/checks``); when that folder cannot be written nothing is recorded.
``SLIDINGMODES_NO_CHECK_CACHE=1`` turns the records off (every check analyses).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

#: what a record says: ``"stable"`` or ``"note"`` (no linear model; ``text`` says why)
STABLE, NOTE = "stable", "note"


@lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    """Size and mtime of every source file of the package, and the analysis libraries' versions."""
    from importlib import metadata

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts:
            st = p.stat()
            h.update(f"{p.relative_to(root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    for pkg in ("control", "scipy", "numpy"):
        try:
            h.update(f"{pkg}={metadata.version(pkg)};".encode())
        except metadata.PackageNotFoundError:  # pragma: no cover - installed with the package
            h.update(f"{pkg}=none;".encode())
    return h.hexdigest()


def folder() -> Path | None:
    """Where the records are kept (module docstring); None when they are turned off."""
    if os.environ.get("SLIDINGMODES_NO_CHECK_CACHE", "") not in ("", "0"):
        return None
    base = os.environ.get("NUMBA_CACHE_DIR")
    if base:
        return Path(base) / "slidingmodes-checks"
    return Path(__file__).resolve().parents[1] / "__pycache__" / "checks"


def design_key(name: str, source: str | None, params: Mapping[str, Any]) -> str:
    """The key of one design: scenario ``name``, its file ``source`` (None for a built-in), its
    validated ``params`` (JSON types) and the code (module docstring)."""
    text = ""
    if source is not None:
        try:
            text = Path(source).read_text(encoding="utf-8")
        except OSError:
            text = f"unreadable:{source}"
    blob = json.dumps({"scenario": name, "file": text, "params": params,
                       "code": _code_fingerprint()}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:32]


def lookup(key: str) -> tuple[str, str] | None:
    """The recorded verdict ``(kind, text)`` of a design, or None."""
    d = folder()
    if d is None:
        return None
    try:
        rec = json.loads((d / f"{key}.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get("kind") not in (STABLE, NOTE):
        return None
    return str(rec["kind"]), str(rec.get("text", ""))


def record(key: str, kind: str, text: str = "") -> None:
    """Record the verdict of a design (silently nothing when the folder cannot be written)."""
    d = folder()
    if d is None:
        return
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp = d / f".{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps({"kind": kind, "text": text}), encoding="utf-8")
        os.replace(tmp, d / f"{key}.json")
    except OSError:
        return
