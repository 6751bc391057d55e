"""A model that stops a run midway is a failed run (exit 3, the reason said), not a set-up error.

`panda-contact --set force_ref=1e4` asks 10 kN of the table: the torques saturate, the hand
tips over and the orientation task reaches its chart's singularity at pi rad, where the frame
task raises a ModelError. That was exit 1 ("error: ..."), the code of a bad configuration."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

from slidingmodes.cli import main


def test_a_run_the_model_stops_midway_exits_3(tmp_path: Path) -> None:
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        rc = main(["run", "panda-contact", "--set", "force_ref=1e4", "--set", "duration=2",
                   "--quiet", "--no-figures", "--out", str(tmp_path / "r")])
    text = err.getvalue()
    assert rc == 3, text
    assert "run failed: panda-contact: the simulation stopped: frame 'panda_hand_tcp'" in text
    assert "singular at pi rad" in text
