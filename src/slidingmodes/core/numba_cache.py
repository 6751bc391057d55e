"""The compiled kernels' cache kept consistent with the sources it was compiled from.

numba's cache (``cache=True``) checks only the source file of the function it caches: a cached
kernel that inlined functions of *other* modules is loaded as it was when those modules have
changed since. After a merge that turned the hierarchy's and the task maps' blocks into C
functions called by address (``engine/hierarchy.py``, ``engine/kinematics.py``), the unchanged
``engine/limited.py``'s cached block still held the old code, and ``slidingmodes run
panda-limits`` died with a segmentation fault (measured 2026-12-25 on a working copy; a fresh
clone, which has no cache, ran it).

:func:`ensure_fresh` (called by the packages holding compiled functions, before any of them is
loaded) compares a fingerprint of those packages' sources (path, size and modification time of
every ``.py`` file, the numba and NumPy versions) with the stamp kept in each package's numba
cache folder; where it differs it removes that folder's cached kernels of this package
(``<module>.*.nbi`` / ``.nbc``), then writes the stamp. The folders are numba's own
(:class:`numba.core.caching.CacheImpl`'s locators: ``$NUMBA_CACHE_DIR`` when set, else the
package's ``__pycache__``, else the user-wide cache); a process holds a lock on the stamp while it
checks, so parallel workers do not remove what another has just compiled. Nothing is removed but
numba's files of this package's modules. ``SLIDINGMODES_KEEP_NUMBA_CACHE=1`` turns the check off.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path

#: the subpackages whose modules hold compiled (cached) functions, and what they inline
COMPILED = ("engine", "sim", "plants", "environment", "core")
STAMP = "slidingmodes-sources.stamp"


def fingerprint(root: Path, packages: tuple[str, ...] = COMPILED) -> str:
    """Path, size and modification time of every ``.py`` file of ``packages`` under ``root``,
    and the numba and NumPy versions."""
    import numba
    import numpy

    h = hashlib.sha256(f"numba={numba.__version__};numpy={numpy.__version__};".encode())
    for pkg in packages:
        for p in sorted((root / pkg).rglob("*.py")):
            if "__pycache__" in p.parts:
                continue
            st = p.stat()
            h.update(f"{p.relative_to(root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def cache_folder(py_file: Path) -> Path | None:
    """Where numba caches the functions of ``py_file`` (its first locator that applies)."""
    from numba.core.caching import CacheImpl

    for cls in CacheImpl._locator_classes:
        loc = cls.from_function(_probe, str(py_file))  # type: ignore[attr-defined]
        if loc is not None:
            return Path(loc.get_cache_path())
    return None


def _probe() -> None:  # pragma: no cover - only its code object is read
    """A function for numba's locators to place (they read its first line number)."""


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (created) while the block runs."""
    import fcntl

    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def purge_if_stale(folder: Path, modules: set[str], stamp: str) -> int:
    """Remove ``modules``' cached kernels from ``folder`` unless its stamp is ``stamp``; then
    write the stamp. Returns the number of files removed (0 when the folder is unusable)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        removed = 0
        with _locked(folder / f"{STAMP}.lock"):
            mark = folder / STAMP
            if mark.is_file() and mark.read_text(encoding="ascii").strip() == stamp:
                return 0
            for f in folder.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".", 1)[0] in modules:
                    f.unlink(missing_ok=True)
                    removed += 1
            mark.write_text(stamp + "\n", encoding="ascii")
        return removed
    except OSError:  # a read-only install without a writable cache: numba recompiles anyway
        return 0


@lru_cache(maxsize=1)
def ensure_fresh() -> int:
    """Once per process: remove the cached kernels compiled from other sources (module
    docstring). Returns the number of files removed."""
    if os.environ.get("SLIDINGMODES_KEEP_NUMBA_CACHE", "") not in ("", "0"):
        return 0
    root = Path(__file__).resolve().parents[1]
    stamp = fingerprint(root)
    removed = 0
    for pkg in COMPILED:
        files = [p for p in (root / pkg).glob("*.py")]
        if not files:
            continue
        folder = cache_folder(files[0])
        if folder is not None:
            removed += purge_if_stale(folder, {p.stem for p in files}, stamp)
    return removed
