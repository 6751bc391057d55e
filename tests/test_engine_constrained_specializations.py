"""The five-bar's and bilateral-xy's world kernels compile each jitted callee once: no
specialization for a literal argument (``Literal[int](0)``, a literal size) beside the run-time
one (engine/constrained_kernels.py, engine/teleop_ticks.py: their docstrings). Checked on a fresh
numba cache in a new process, since a kernel loaded from the cache compiles none of its callees."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

_SCRIPT = """
import json, sys
import numba
from slidingmodes.engine import precompile
for task in sys.argv[1:]:
    precompile._compile(task)
out = {}
for name, mod in sorted(sys.modules.items()):
    if not name.startswith("slidingmodes.") or mod is None:
        continue
    for v in vars(mod).values():
        if isinstance(v, numba.core.registry.CPUDispatcher) and v.signatures:
            key = v.py_func.__module__ + "." + v.py_func.__qualname__
            out[key] = [str(s) for s in v.signatures]
print(json.dumps(out))
"""


def test_the_teleoperator_kernels_compile_each_callee_once(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    tasks = ["jit:ck_frames", "jit:ck_dynamics", "jit:ck_stage", "jit:ck_handle_state",
             "jit:tt_tick"]
    res = subprocess.run([sys.executable, "-c", _SCRIPT, *tasks], env=env, check=True,
                         capture_output=True, text=True)
    sigs = json.loads(res.stdout.strip().splitlines()[-1])
    # the kernels and the callees under them were compiled here (not loaded), each once
    for name in ("constrained_kernels.stage_at", "constrained_kernels.dynamics",
                 "constrained_kernels._solve", "teleop_ticks.tick_stage", "teleop_ticks.tick_at",
                 "constrained_kernels.handle_state", "memory.f64_at",
                 "memory.f64_at_c", "memory.i64_at"):
        assert "slidingmodes.engine." + name in sigs, name
    twice = {k: v for k, v in sigs.items() if len(v) > 1}
    assert not twice, twice
