"""Ctrl-C ends the CLI promptly (issue 13.1): a subprocess running ``slidingmodes run`` gets a
real SIGINT in each phase -- loading the scenario, building it, inside the compiled loop (which
runs in chunks, so the interrupt is seen between them), writing the run folder -- and exits with
status 130 and the one word 'interrupted', no traceback, within :data:`LATENCY` seconds.

The child marks each phase on stderr (a wrapper around the phase's function); for the compiled
loop the parent waits 0.3 s after the mark, in a run made longer (:data:`RUNNING_DURATION`), so
that the signal lands inside compiled code."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

#: from the signal to the end of the process [s] (the issue's "promptly"; the machine is shared)
LATENCY = 2.5
#: simulated time of the "running" case [s] (four contact cycles: 1.26 million control steps, the
#: warm compiled loop ~0.6-1.8 s here): the default 31.4 s ended within the 1 s wait once the
#: loop got faster, so the signal arrived after the run
RUNNING_DURATION = 20 * 3.141592653589793

CHILD = textwrap.dedent("""
    import sys
    from slidingmodes import cli
    from slidingmodes.cli import common
    from slidingmodes.engine import loop_kernels
    from slidingmodes import runs
    from slidingmodes.experiment import files

    def mark(phase, fn):
        def wrapped(*a, **k):
            print("PHASE " + phase, file=sys.stderr, flush=True)
            return fn(*a, **k)
        return wrapped

    if sys.argv[1] == "warm":  # compile the loop first (cached): the run phase is compiled code
        files.load_builtin("pzt-force-limit").run({"duration": 1e-3})
    files.resolve_scenario = mark("loading", files.resolve_scenario)
    files.build_experiment = mark("building", files.build_experiment)
    loop_kernels.loop_run = mark("running", loop_kernels.loop_run)
    runs.write_run = mark("writing", runs.write_run)
    print("PHASE ready", file=sys.stderr, flush=True)
    cli.entry(sys.argv[2:])  # what the slidingmodes command runs
""")


def _interrupt_at(phase: str, wait: float, tmp_path: Path) -> tuple[int, str, float]:
    """Run the child, send SIGINT ``wait`` s after it marks ``phase``: (status, stderr,
    latency)."""
    warm = "warm" if phase == "running" else "cold"
    args = [sys.executable, "-c", CHILD, warm, "run", "pzt-force-limit", "--quiet", "--json",
            "--out", str(tmp_path / "run")]
    if phase == "running":  # a loop of ~1-2 s: the signal lands inside it however fast it runs
        args += ["--set", f"duration={RUNNING_DURATION}"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)
    assert proc.stderr is not None
    lines = []
    try:
        for line in proc.stderr:
            lines.append(line)
            if line.strip() == f"PHASE {phase}":
                time.sleep(wait)
                t0 = time.perf_counter()
                proc.send_signal(signal.SIGINT)
                break
        else:
            pytest.fail(f"phase {phase} never reached: {''.join(lines)}")
        _, rest = proc.communicate(timeout=60)
        latency = time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, "".join(lines) + rest, latency


@pytest.mark.parametrize("phase, wait", [("loading", 0.0), ("building", 0.0), ("running", 0.3),
                                         ("writing", 0.0)])
def test_sigint_ends_the_run_promptly(phase: str, wait: float, tmp_path: Path) -> None:
    rc, err, latency = _interrupt_at(phase, wait, tmp_path)
    print(f"SIGINT in {phase}: exit {rc} after {latency:.2f} s")
    assert rc == 130, err
    assert "interrupted" in err and "Traceback" not in err and "internal error" not in err, err
    assert latency < LATENCY, f"{phase}: {latency:.2f} s"
