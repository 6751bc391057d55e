"""Where a cold start's compile time goes: ``slidingmodes run ARGS`` in this process with a
listener on numba's compile events; prints the CPU and wall time in all, the number of
compiles and the inclusive compile time of each function (wall), largest first (the first-run
helper processes of ``engine/precompile.py``: how many, their CPU time, the wall time this
process waited for them; their compiles are not listed); then the
exclusive wall time of each compiler pass (a callee compiled while its caller is typed is
subtracted from the caller) and inside LLVM (numba's LLVM lock: optimization, machine code), in
all and per pass and function.

Not collected by pytest. With an empty numba cache (a new folder), for example::

    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python tests/profile_cold_start.py pzt-force-limit \\
        --quiet --no-figures --out /tmp/cold-pzt
"""

from __future__ import annotations

import collections
import os
import resource
import sys
import time

from numba.core import event

t0w, t0c = time.perf_counter(), time.process_time()
from slidingmodes.cli import cli  # noqa: E402

with event.install_recorder("numba:compile") as rec, \
        event.install_recorder("numba:run_pass") as passes, \
        event.install_recorder("numba:llvm_lock") as llvm:
    try:
        cli.main(args=["run", *sys.argv[1:]], standalone_mode=False)
    except SystemExit:
        pass
    except Exception as exc:  # a failed run (exit 3) still compiled everything
        print(f"the run ended with {type(exc).__name__}: {exc}")
wall, cpu = time.perf_counter() - t0w, time.process_time() - t0c
try:  # a source without engine/precompile.py (an A/B against an older main): no helpers
    from slidingmodes.engine.precompile import stats as ps
except ImportError:
    ps = {"helpers": 0, "waited": 0.0, "cpu_at_start": 0.0, "cpu_at_wait": 0.0}
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
helper_cpu = kids.ru_utime + kids.ru_stime
print(f"HELPERS {ps['helpers']}  their cpu {helper_cpu:.1f} s  waited for them "
      f"{ps['waited']:.1f} s wall  (this process's cpu {ps['cpu_at_start']:.1f} s at the start, "
      f"{ps['cpu_at_wait']:.1f} s at the wait)")
if ps["helpers"] == 1:  # both processes on a core of their own: the CPU times' critical path
    idle_wait = max(0.0, ps["cpu_at_start"] + helper_cpu - ps["cpu_at_wait"])
    print(f"  on two idle cores: about {cpu + idle_wait:.1f} s wall (cpu here + the wait)")
starts: dict[tuple[int, str], float] = {}
inclusive: dict[str, float] = collections.defaultdict(float)
n = 0
for ts, ev in rec.buffer:
    key = id(ev.data["dispatcher"]), str(ev.data["args"])
    if ev.is_start:
        starts[key] = ts
        continue
    n += 1
    fn = getattr(ev.data["dispatcher"], "py_func", None)
    inclusive[fn.__qualname__ if fn else str(ev.data["dispatcher"])] += ts - starts.pop(key, ts)
print(f"TOTAL wall {wall:.1f} s  cpu {cpu:.1f} s  compiles {n}  load {os.getloadavg()[0]:.1f}")
for name, sec in sorted(inclusive.items(), key=lambda kv: -kv[1])[:25]:
    print(f"  {sec:7.1f} s  {name}")

# exclusive wall time per compiler pass (nested passes -- a callee compiled while its caller is
# typed -- subtracted) and the time inside LLVM (numba's LLVM lock: optimization, machine code)
merged = sorted([(ts, ev.data["name"], ev.is_start) for ts, ev in passes.buffer]
                + [(ts, "", ev.is_start) for ts, ev in llvm.buffer], key=lambda r: r[0])
by_pass: dict[str, float] = collections.defaultdict(float)
by_function: dict[str, float] = collections.defaultdict(float)
stack: list[list] = []  # [pass name, qualname, start, nested time]
for ts, label, is_start in merged:
    if is_start:
        name, _, qual = label.partition(" [")
        if not label:  # LLVM: under the function whose pass holds the lock
            name, qual = "(LLVM)", stack[-1][1] if stack else "?"
        stack.append([name, qual.rstrip("]"), ts, 0.0])
    elif stack:
        name, qual, start, nested = stack.pop()
        by_pass[name] += ts - start - nested
        by_function[f"{name} of {qual}"] += ts - start - nested
        if stack:
            stack[-1][3] += ts - start
print("exclusive wall time per compiler pass (a callee's compile inside its caller's typing "
      "subtracted) and in LLVM (optimization, machine code):")
for name, sec in sorted(by_pass.items(), key=lambda kv: -kv[1])[:10]:
    print(f"  {sec:7.1f} s  {name}")
print("... per pass and function:")
for name, sec in sorted(by_function.items(), key=lambda kv: -kv[1])[:25]:
    print(f"  {sec:7.1f} s  {name}")
