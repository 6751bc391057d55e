"""The link-only libraries of engine/jit_options.py: a wrapper-less callee's library gets no
machine code and no cache entry of its own, its caller computes the right value, the caller's
cache entry alone serves a new process, and ``SLIDINGMODES_LINK_ONLY=0`` gives numba's own
behaviour. Each case runs in a new process (numba's state and cache of its own)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

from slidingmodes.engine import jit_options

PROBE = '''
import numpy as np
from numba import njit
from slidingmodes.engine.jit_options import CALLEE


@njit(cache=True, **CALLEE)
def callee(x, i):
    return x[i] * x[i] + 1.0


@njit(cache=True)
def caller(x):
    s = 0.0
    for i in range(x.size):
        s += callee(x, i)
    return s
'''

RUN = '''
import json, sys
import numpy as np
from slidingmodes.engine import jit_options as J
J.LINK_ONLY_MODULES.append("lo_probe")
import lo_probe
value = lo_probe.caller(np.arange(5.0))
out = {"installed": J.install_link_only(), "value": value, "stats": dict(J.stats),
       "callee_compiled": len(lo_probe.callee.overloads),
       "callee_finalized": [c.library._finalized for c in lo_probe.callee.overloads.values()],
       "caller_cache_hits": sum(lo_probe.caller.stats.cache_hits.values())}
print(json.dumps(out))
'''


def _run(tmp: Path, link_only: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tmp) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "NUMBA_CACHE_DIR": str(tmp / "cache"), jit_options.ENV: link_only}
    res = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True,
                         timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def _cached(tmp: Path, name: str) -> list[str]:
    return sorted(p.name for p in (tmp / "cache").rglob(f"lo_probe.{name}-*.nbi"))


@pytest.fixture
def probe(tmp_path: Path) -> Path:
    (tmp_path / "lo_probe.py").write_text(textwrap.dedent(PROBE))
    return tmp_path


needs_version = pytest.mark.skipif(
    tuple(int(x) for x in numba.__version__.split(".")[:2]) not in jit_options.LINK_ONLY_NUMBA,
    reason="link-only libraries are installed only on the numba versions they were tested on")


@needs_version
def test_a_callee_gets_no_machine_code_and_no_cache_entry_of_its_own(probe: Path) -> None:
    first = _run(probe, "1")
    assert first["installed"] is True
    assert first["value"] == sum(i * i + 1.0 for i in range(5))  # 35
    assert first["callee_compiled"] == 1 and first["callee_finalized"] == [False]
    assert first["stats"]["link_only"] >= 1 and first["stats"]["finalized_later"] == 0
    assert _cached(probe, "caller") and not _cached(probe, "callee")
    # a new process: the caller's cache entry holds the callee's code, nothing compiles
    second = _run(probe, "1")
    assert second["value"] == first["value"]
    assert second["caller_cache_hits"] == 1 and second["callee_compiled"] == 0


@needs_version
def test_off_is_numbas_own_behaviour(probe: Path) -> None:
    off = _run(probe, "0")
    assert off["installed"] is False
    assert off["value"] == sum(i * i + 1.0 for i in range(5))
    assert off["callee_finalized"] == [True] and off["stats"]["link_only"] == 0
    assert _cached(probe, "caller") and _cached(probe, "callee")


def test_other_numba_versions_are_left_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a numba whose internals it was not tested against, nothing is installed."""
    monkeypatch.setattr(numba, "__version__", "0.99.0")
    assert jit_options._install() is False
