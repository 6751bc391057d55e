"""The compiled kernels' cache is dropped when the sources it was compiled from change
(core/numba_cache.py): numba checks only a cached function's own file, and a kernel that had
inlined a changed module crashed (panda-limits, a segmentation fault on a working copy)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from slidingmodes.core.numba_cache import STAMP, cache_folder, fingerprint, purge_if_stale


def test_stale_kernels_are_removed_once_and_only_this_packages(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    ours = ["limited._modes-246.py311.nbi", "limited._modes-246.py311.1.nbc", "step.k-3.py311.nbi"]
    theirs = ["other.f-1.py311.nbi", "limited.cpython-311.pyc", "readme.txt"]
    for name in ours + theirs:
        (cache / name).write_text("x")
    assert purge_if_stale(cache, {"limited", "step"}, "A") == 3  # no stamp yet: stale
    assert sorted(p.name for p in cache.iterdir() if p.name in ours + theirs) == sorted(theirs)
    assert (cache / STAMP).read_text().strip() == "A"
    (cache / ours[0]).write_text("compiled from the sources of stamp A")
    assert purge_if_stale(cache, {"limited", "step"}, "A") == 0  # same sources: kept
    assert (cache / ours[0]).is_file()
    assert purge_if_stale(cache, {"limited", "step"}, "B") == 1  # the sources changed
    assert not (cache / ours[0]).exists() and (cache / STAMP).read_text().strip() == "B"


def test_the_fingerprint_follows_every_source_file(tmp_path: Path) -> None:
    (tmp_path / "engine").mkdir()
    src = tmp_path / "engine" / "hierarchy.py"
    src.write_text("x = 1\n")
    a = fingerprint(tmp_path, ("engine",))
    os.utime(src, ns=(src.stat().st_atime_ns, src.stat().st_mtime_ns + 10**9))
    b = fingerprint(tmp_path, ("engine",))
    (tmp_path / "engine" / "new.py").write_text("")
    c = fingerprint(tmp_path, ("engine",))
    assert len({a, b, c}) == 3


def test_importing_the_engine_stamps_its_cache_folder() -> None:
    """A fresh interpreter importing the engine leaves the stamp of the current sources in the
    engine's numba cache folder (numba's own locator)."""
    import slidingmodes.engine as eng

    folder = cache_folder(Path(eng.__file__).parent / "layout.py")
    assert folder is not None
    code = "import slidingmodes.engine"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    root = Path(eng.__file__).resolve().parents[1]
    assert (folder / STAMP).read_text().strip() == fingerprint(root)
