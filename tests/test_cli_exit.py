"""The ``slidingmodes`` command ends without the interpreter's teardown (``cli.entry``): what
Python's own exit does that matters must still happen -- its exit status, every byte of stdout
and stderr, the non-daemon threads finished, the atexit handlers and ``weakref.finalize``
clean-ups run (temporary folders) -- checked here in subprocesses against what a plain
``sys.exit`` gives."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

CHILD = textwrap.dedent("""
    import atexit, sys, tempfile, threading, time
    from pathlib import Path
    from slidingmodes import cli

    marks = Path(sys.argv[1])
    atexit.register(lambda: ((marks / "atexit").write_text("ran"), sys.stdout.write("bye")))
    tmp = tempfile.TemporaryDirectory()  # removed by its weakref.finalize at exit
    (marks / "tmpdir").write_text(tmp.name)

    def late():  # a non-daemon thread still working when the command returns
        time.sleep(0.3)
        (marks / "thread").write_text("done")

    command = cli.main

    def main(argv):
        rc = command(argv)
        threading.Thread(target=late).start()
        return rc

    cli.main = main  # what cli.entry calls
    sys.stdout.write("x" * 200_000)
    cli.entry(sys.argv[2:])
""")


def _child(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    # stdout block-buffered, as for any user's pipe (PYTHONUNBUFFERED would hide a lost flush)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    return subprocess.run([sys.executable, "-c", CHILD, str(tmp_path), *args],
                          capture_output=True, text=True, timeout=300, check=False, env=env)


def test_a_command_that_succeeds_ends_as_python_would(tmp_path: Path) -> None:
    r = _child(tmp_path, "list")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("x" * 200_000)
    listed = r.stdout[200_000:]  # the command's whole output, and the atexit handler's after it
    assert "pzt-force-limit" in listed and "bilateral-xy" in listed and listed.endswith("bye")
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").read_text() == "done"
    assert not Path((tmp_path / "tmpdir").read_text()).exists()


def test_a_usage_error_keeps_its_status_and_message(tmp_path: Path) -> None:
    r = _child(tmp_path, "run", "no-such-scenario")
    assert r.returncode == 2
    assert "no-such-scenario" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").read_text() == "done"


def test_python_m_slidingmodes_is_the_same_command(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "slidingmodes", "run", "pzt-force-limit", "--set",
                        "duration=0.01", "--quiet", "--json", "--no-figures", "--out",
                        str(tmp_path / "run")], capture_output=True, text=True, timeout=300,
                       check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert (tmp_path / "run" / "run.json").is_file()
