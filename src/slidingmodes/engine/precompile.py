"""The first run's kernels compiled on both cores (issue 9, target 2).

Every kernel a run uses is compiled on its own (each is called by address or from Python:
:func:`~.kernels.step_address`, the blocks of :mod:`.parts`, the 1-DOF loop's
:func:`~.loop_kernels.loop_run`), so none waits for another: while this process compiles the
step kernel, a short-lived helper process compiles the others into numba's cache, and this
process then loads them from there. Only what is not cached yet is handed out, so a warm run
starts no helper.

:func:`start` gives the helper every kernel this process does not compile first (in the order
of :func:`order`) and starts it (``python -m slidingmodes.engine.precompile TASK ...``, its own
numba, the same cache folder);
:meth:`Helper.wait` then compiles here the helper's kernels it has not begun yet, from the end
of its list (each kernel is claimed by whichever process creates its file in the helper's claim
folder first, so none is compiled twice), and waits for the one it is compiling before this
process loads the helper's kernels: the two processes stay busy until the list is done, whatever
the costs. The world loops' kernels (:data:`JIT`: jitted functions their callers call from
Python with arguments built where they call them) are claimed by this process on their first
compile here, or waited for when the helper has begun them (:func:`_first_use`). Robust by
construction: the helper writes nothing but numba's cache files (written to a temporary file
and renamed by numba, so a kernel compiled by both processes is one of two complete files);
if it fails, is killed or is still running after :data:`TIMEOUT` s, this process compiles what
is missing itself (the run is the same, only slower); Ctrl-C stops the helper with the run (it
is killed when :meth:`Helper.wait` is interrupted and when this process exits; if this process
is killed, the helper stops after the kernel it is compiling).
No helper is started while the machine has no core to spare (the 1-minute load average above
``cores - 1 +`` :data:`FREE_CORE`): there it would only add its own work.
``SLIDINGMODES_PRECOMPILE=0`` turns the helper off (everything compiles here, in order),
``SLIDINGMODES_PRECOMPILE=1`` starts it whatever the load.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Literal

#: CPU seconds each kernel's cold compile took (2-core machine, a fresh process, empty cache;
#: ``limited`` and ``limited_box``: branch ``lim``'s split of the block, each compiled alone;
#: ``dob``, ``equivalent``: branch ``est``; the limit blocks, ``hierarchy`` and the ``mb_*``
#: kernels: branch ``coldlim``, load 3-4; the ``ck_*`` and ``tt_*`` kernels: branch ``coldck``,
#: load 8-10): only the order of the helper's list reads them
COST = {
    "loop": 6.0, "loop_init": 1.5, "step": 7.5,
    "part:manifold": 4.0, "part:hierarchy": 6.5, "part:task": 2.5, "part:limited": 6.0,
    "part:limited_box": 3.5, "part:dob": 0.7, "part:equivalent": 0.6,
    "part:interaction": 1.5, "part:terms": 1.0, "part:model": 0.5, "part:frames": 0.5,
    "part:constrained_model": 1.6, "part:constrained_manifold": 1.3, "part:compound_frames": 0.3,
    "jit:world_run": 7.0, "jit:world_init": 1.0, "jit:mb_signals": 1.5, "jit:mb_stage": 1.5,
    "jit:mb_free_stage": 0.3, "jit:mb_sample": 0.7, "jit:mb_control": 0.8,
    "jit:ck_dynamics": 2.9, "jit:ck_stage": 1.8, "jit:ck_frames": 0.6, "jit:ck_handle_state": 0.4,
    "jit:tt_tick": 2.9, "jit:tt_read": 0.2,
}
#: the world loops' kernels called from Python (task -> module, function); their argument types
#: are beside them, in their module's ``SIGNATURES`` (as their callers pass them: all arrays new
#: or Pinocchio's column-major M; the stage and tick kernels take their arrays by address, from
#: a table); a run of each built-in compiles no other signature of them
#: (tests/test_precompile_worlds.py)
JIT: dict[str, tuple[str, str]] = {
    "jit:world_init": ("world_kernels", "world_init"),
    "jit:world_run": ("world_kernels", "world_run"),
    "jit:mb_signals": ("multibody_kernels", "signals"),
    "jit:mb_stage": ("multibody_kernels", "stage"),
    "jit:mb_free_stage": ("multibody_kernels", "free_stage"),
    "jit:mb_sample": ("multibody_kernels", "sample"),
    "jit:mb_control": ("multibody_kernels", "control"),
    "jit:ck_frames": ("constrained_kernels", "frames"),
    "jit:ck_dynamics": ("constrained_kernels", "dynamics"),
    "jit:ck_stage": ("constrained_kernels", "stage_at"),
    "jit:ck_handle_state": ("constrained_kernels", "handle_state"),
    "jit:tt_tick": ("teleop_ticks", "tick_stage"),
    "jit:tt_read": ("teleop_ticks", "read"),
}
#: the kernels each world's compiled loop calls from Python, by the world's class name
WORLD_KERNELS = {
    "CoupledAxesWorld": ["jit:world_init", "jit:world_run"],
    "MultibodyWorld": ["jit:mb_signals", "jit:mb_stage", "jit:mb_free_stage", "jit:mb_sample",
                       "jit:mb_control"],
    "ConstrainedWorld": ["jit:ck_frames", "jit:ck_dynamics", "jit:ck_stage"],
    "TeleoperatorWorld": ["jit:ck_frames", "jit:ck_dynamics", "jit:ck_stage",
                          "jit:ck_handle_state", "jit:tt_tick", "jit:tt_read"],
}
#: the longest a run waits for the helper (s, wall) before it compiles the rest itself
TIMEOUT = 900.0
#: the environment variable that turns the helper off ("0") or on whatever the load ("1")
ENV = "SLIDINGMODES_PRECOMPILE"
#: a helper is started only while the 1-minute load average is at most ``cores - 1`` plus this
#: (a core to spare; on a busy machine the two processes got no more CPU than one, and the
#: helper's own imports and shared callees cost 1-5 s of CPU more)
FREE_CORE = 0.5
#: the environment variable naming the helper's run (the helper stops when that process ends)
PARENT = "SLIDINGMODES_PRECOMPILE_PARENT"
#: the environment variable naming the helper's claim folder (:func:`claim`)
CLAIMS = "SLIDINGMODES_PRECOMPILE_CLAIMS"
#: the prefix of the marker the helper leaves in its claim folder once a kernel is compiled
DONE = "done-"
#: the kernels :func:`start` has seen in this process (the cache is checked once for each)
_seen: set[str] = set()
#: the helpers started in this process and not waited for yet (a later :func:`start` for the
#: same kernels waits for them: :func:`start_early`)
_running: list[Helper] = []
#: this process's helpers: how many were started, the wall time spent waiting for them, this
#: process's CPU time when the last one started and when it was waited for
#: (tests/profile_cold_start.py prints them)
#: and how many of the helpers' kernels this process took back (:meth:`Helper.take_back`)
stats = {"helpers": 0, "waited": 0.0, "cpu_at_start": 0.0, "cpu_at_wait": 0.0, "taken": 0}


def _compile(task: str) -> None:
    """Compile (or load from the cache) the kernel ``task``."""
    from . import kernels, loop_kernels, parts

    if task == "step":
        kernels.step_address()
    elif task == "loop":
        loop_kernels.loop_run.compile(loop_kernels.loop_signatures()[0])
    elif task == "loop_init":
        loop_kernels.loop_init.compile(loop_kernels.loop_signatures()[1])
    elif task.startswith("part:"):
        parts.part_address(task[5:])
    elif task in JIT:
        dispatcher(task).compile(signature(task))
    else:
        raise ValueError(f"unknown kernel '{task}'")


def _module(task: str) -> Any:
    """The module of the :data:`JIT` kernel ``task``."""
    import importlib

    return importlib.import_module(f"{__package__}.{JIT[task][0]}")


def dispatcher(task: str) -> Any:
    """The jitted function of the :data:`JIT` kernel ``task``."""
    return getattr(_module(task), JIT[task][1])


def signature(task: str) -> tuple[Any, ...]:
    """The argument types of the :data:`JIT` kernel ``task`` (numba types), from its module's
    ``SIGNATURES`` (in :data:`~.memory.I1`'s notation)."""
    from numba.core import types

    out = []
    for t in _module(task).SIGNATURES[JIT[task][1]]:
        name, _, dims = t.partition("[")
        if not dims:
            out.append(getattr(types, name))
            continue
        axes = [d.strip() for d in dims.rstrip("]").split(",")]
        layout: Literal["C", "F", "A"] = (
            "C" if axes[-1] == "::1" else "F" if axes[0] == "::1" else "A")
        out.append(types.Array(getattr(types, name), len(axes), layout))
    return tuple(out)


def _functions(task: str) -> list[Callable[..., Any]]:
    """The Python functions whose numba cache holds ``task``."""
    from . import kernels, loop_kernels, parts

    if task == "step":
        return [kernels.step_body]
    if task == "loop":
        return [loop_kernels.loop_run.py_func]
    if task == "loop_init":
        return [loop_kernels.loop_init.py_func]
    if task.startswith("part:"):
        return [parts.body(task[5:])]
    if task in JIT:
        return [dispatcher(task).py_func]
    raise ValueError(f"unknown kernel '{task}'")


def cached(task: str) -> bool:
    """Whether numba's cache holds a current entry of ``task`` (its index exists and was written
    from the present source; numba then loads it instead of compiling)."""
    from numba.core.caching import FunctionCache

    try:
        return all(bool(FunctionCache(fn)._cache_file._load_index()) for fn in _functions(task))
    except Exception:  # an uncachable function, another numba: no helper
        return True


def package_root() -> Path:
    """The folder this package was imported from, as it was imported (not resolved): numba's
    cache files are keyed by a function's source path as imported, so a helper importing the
    package through another spelling of the folder (a symlink resolved) would compile into
    cache entries the run never looks up -- every kernel compiled twice (branch `lim` measured
    77 compiles, 115 s of CPU instead of 37 and 69 s, through a symlinked folder)."""
    return Path(os.path.abspath(__file__)).parents[2]

def claim(folder: str, task: str) -> bool:
    """Claim ``task`` in the claim folder ``folder`` (True: this process compiles it; False:
    the other did, or the folder is gone: its run has stopped waiting)."""
    try:
        fd = os.open(os.path.join(folder, task.replace(":", "_")),
                     os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:
        return False
    os.close(fd)
    return True


def order(tasks: Iterable[str], here: Iterable[str]) -> list[str]:
    """The kernels of ``tasks`` for the helper: every one this process does not compile first
    (``here``), the blocks before the world loops' kernels (:data:`JIT`), each the longest
    first (by :data:`COST`), so that what :meth:`Helper.wait` takes back from the end of the
    list is a world kernel, then the shortest: a world kernel shares its callees (the sensors,
    the references, the couplings) with the step kernel this process has just compiled, so
    here they are compiled already; the helper would compile them again (measured on
    bilateral-1dof with ``world_run`` first in the helper's list: 7 s of CPU more in all)."""
    return sorted(dict.fromkeys(t for t in tasks if t not in set(here)),
                  key=lambda t: (t in JIT, -COST.get(t, 1.0)))


class Helper:
    """A helper process compiling kernels into numba's cache (module docstring)."""

    def __init__(self, tasks: list[str], earlier: Iterable[Helper] = ()) -> None:
        self.tasks = tasks
        #: helpers started before (:func:`start_early`) that compile kernels of this run:
        #: :meth:`wait` waits for them too, :meth:`compile_others` leaves their kernels to them
        self.earlier = list(earlier)
        self.proc: subprocess.Popen[bytes] | None = None
        #: the kernels of ``tasks`` this process compiled (claimed before the helper did)
        self.taken: list[str] = []
        self.claims = ""
        if not tasks:
            return
        env = dict(os.environ)
        env[ENV] = "0"  # the helper starts no helper
        env[PARENT] = str(os.getpid())
        try:
            self.claims = tempfile.mkdtemp(prefix="slidingmodes-precompile-")
        except OSError:  # no claims: the helper compiles its list, this process waits
            self.claims = ""
        env[CLAIMS] = self.claims
        root = str(package_root())
        env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "slidingmodes.engine.precompile", *tasks],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                env=env)
        except OSError:  # no interpreter to start: compile here
            self.proc = None
            self._forget_claims()
            return
        stats["helpers"] += 1
        stats["cpu_at_start"] = time.process_time()
        atexit.register(self.stop)
        _running.append(self)
        for t in tasks:
            if t in JIT:
                _first_use(dispatcher(t), t, self)

    def claim_or_wait(self, task: str) -> None:
        """Before this process compiles ``task`` on first use: claim it (then it compiles it
        itself) or, when the helper has it, wait until the helper has compiled it (it then
        loads from the cache), or has ended, or :data:`TIMEOUT` s."""
        if task in self.taken or not self.claims:
            return
        if claim(self.claims, task):
            self.taken.append(task)
            return
        done = os.path.join(self.claims, (DONE + task).replace(":", "_"))
        t0 = time.perf_counter()
        try:
            while (self.proc is not None and self.proc.poll() is None
                   and not os.path.exists(done) and time.perf_counter() - t0 < TIMEOUT):
                time.sleep(0.01)
        except BaseException:
            self.stop()
            raise
        finally:
            stats["waited"] += time.perf_counter() - t0

    def all_tasks(self) -> list[str]:
        """The kernels this helper and the earlier ones it waits for compile."""
        return [*self.tasks, *(t for h in self.earlier for t in h.all_tasks())]

    def compile_others(self, tasks: Iterable[str]) -> None:
        """Compile here (or load) the kernels of ``tasks`` that are not the helper's."""
        theirs = set(self.all_tasks())
        for t in tasks:
            if t not in theirs:
                _compile(t)

    def take_back(self) -> bool:
        """Compile here the helper's kernels it has not begun, from the end of its list (never
        its first: it has that one from its start), while it still runs; False when one of
        them failed here (the run compiles what it needs on first use and reports it)."""
        ok = True
        for t in reversed(self.tasks[1:]):
            if not self.claims or self.proc is None or self.proc.poll() is not None:
                break
            if claim(self.claims, t):
                self.taken.append(t)
                try:
                    _compile(t)
                except Exception:
                    ok = False
        return ok

    def wait(self, timeout: float = TIMEOUT) -> bool:
        """Compile here what the helper has not begun (:meth:`take_back`), then wait until it
        has finished (True: all succeeded); stop it after ``timeout`` s or on Ctrl-C (and the
        earlier helpers it was given, likewise). Whatever it did not compile is compiled here
        on first use."""
        earlier, self.earlier = self.earlier, []
        ok = all([h.wait(timeout) for h in earlier])
        if self.proc is None:  # none started here (nothing to do, or no interpreter)
            return bool(earlier) and ok and not self.tasks
        stats["cpu_at_wait"] = time.process_time()
        t0 = time.perf_counter()
        try:
            ok = self.take_back() and ok
            stats["taken"] += len(self.taken)
            t0 = time.perf_counter()
            stats["cpu_at_wait"] = time.process_time()
            return self.proc.wait(timeout) == 0 and ok
        except subprocess.TimeoutExpired:
            self.stop()
            return False
        except BaseException:
            self.stop()
            raise
        finally:
            stats["waited"] += time.perf_counter() - t0
            self._forget_claims()
            if self in _running:
                _running.remove(self)

    def stop(self) -> None:
        """Kill the helper if it still runs (numba writes each cache file whole, by a rename)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._forget_claims()

    def _forget_claims(self) -> None:
        """Remove the claim folder (the helper, if still running, then claims nothing more)."""
        if self.claims:
            shutil.rmtree(self.claims, ignore_errors=True)
            self.claims = ""


def _first_use(fn: Any, task: str, helper: Helper) -> None:
    """Make the jitted ``fn``'s next compile (its first call with new argument types, in this
    process) claim ``task`` or wait for ``helper`` to compile it first
    (:meth:`Helper.claim_or_wait`); the hook then removes itself."""
    compile_here = type(fn).compile.__get__(fn)

    def compile_first(sig: Any) -> Any:
        fn.__dict__.pop("compile", None)
        helper.claim_or_wait(task)
        return compile_here(sig)

    fn.compile = compile_first


def start(tasks: Iterable[str], here: Iterable[str] = ()) -> Helper:
    """Start compiling, in a helper process, the kernels of ``tasks`` that are not cached, all
    but ``here`` (which this process compiles first: :func:`order`).
    Call :meth:`Helper.wait` before the first use of a kernel of ``Helper.all_tasks()``: a
    helper started earlier in this process for some of ``tasks`` (:func:`start_early`) is
    waited for with it."""
    tasks = list(dict.fromkeys(tasks))
    earlier = [h for h in _running if set(h.all_tasks()) & set(tasks)]
    mode = os.environ.get(ENV, "")
    cores = os.cpu_count() or 1
    if mode == "0" or cores < 2:
        return Helper([], earlier)
    if mode != "1" and os.getloadavg()[0] > cores - 1 + FREE_CORE:
        return Helper([], earlier)  # no core to spare: a helper would only add its own work
    tasks = [t for t in tasks if t not in _seen]
    _seen.update(tasks)  # compiled or loaded in this process from here on: checked once
    todo = [t for t in tasks if not cached(t)]
    return Helper(order(todo, here) if todo else [], earlier)


def start_early(tasks: Iterable[str], here: Iterable[str] = ()) -> None:
    """:func:`start` before the run reaches its kernels (the command line calls it once the
    scenario is resolved, before the design check and the build: their few seconds overlap
    the helper's compile). The run's own :func:`start` for these kernels then waits for this
    helper instead of starting another (and takes back what it has not begun)."""
    start(tasks, here)


def main(argv: list[str]) -> int:
    """The helper: compile the kernels named in ``argv`` in order; 0 when all compiled. It
    stops before the next kernel when the run that started it has ended (killed)."""
    status = 0
    parent = os.environ.get(PARENT, "")
    claims = os.environ.get(CLAIMS, "")
    try:
        for task in argv:
            if parent and str(os.getppid()) != parent:
                return 1
            if claims and not claim(claims, task):
                continue  # the run compiles it (or has stopped waiting)
            try:
                _compile(task)
            except Exception:  # the run compiles it itself
                status = 1
            if claims:
                claim(claims, DONE + task)  # a run waiting for it loads it now
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
