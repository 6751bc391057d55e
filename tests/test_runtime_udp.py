"""robot-sim and deploy over UDP on 127.0.0.1, as separate processes (short runs).

The PZT scenario at T = 2 ms (its default 50 us is refused: below the runtime's feasible
minimum) keeps these runs light. The robot side's record (what it applied) is the independent
check of what the runtime wrote.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

SETS = ["--set", "T=0.002", "--set", "D=500", "--set", "D_F=500", "--set", "substeps=120",
        "--set", "contact_time=0"]  # in contact from the start (a cell appearing inside the
#                                         stack's path, as contact_time=0.1 did, is refused)
CLI = [sys.executable, "-c", "import sys; from slidingmodes.cli import main; sys.exit(main())"]


def _robot_sim(tmp: Path, *extra: str, once: bool = True) -> tuple[subprocess.Popen[str], int]:
    proc = subprocess.Popen([*CLI, "robot-sim", "pzt-force-limit", "--port", "0",
                             *(["--once"] if once else []),
                             "--out", str(tmp / "robot"), *SETS, *extra],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert "udp://127.0.0.1:" in line, line
    port = int(line.split("udp://127.0.0.1:")[1].split(",")[0])
    return proc, port


def _deploy(port: int, out: Path, *extra: str, duration: float = 0.4) -> subprocess.Popen[str]:
    return subprocess.Popen([*CLI, "deploy", "pzt-force-limit", "--robot",
                             f"udp://127.0.0.1:{port}", "--duration", str(duration), "--out",
                             str(out), *SETS, *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen[str], timeout: float = 60) -> tuple[int, str]:
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def test_deploy_completes_and_the_robot_applied_what_was_written(tmp_path):
    sim, port = _robot_sim(tmp_path)
    rc, err = _finish(_deploy(port, tmp_path / "d"))
    sim_rc, _ = _finish(sim)
    # the runtime's design (T = 2 ms: a period a Python loop keeps) misses pzt-force-limit's pass
    # flags, which are the paper's at T = 50 us (force error < 1 mN ...): the deployed run may
    # complete and still be judged failed on them (exit 3), never for a safety stop here
    assert rc == 0 or (rc == 3 and "pass flags not met" in err), err
    assert sim_rc == 0
    rt = json.loads((tmp_path / "d" / "runtime.json").read_text())
    for key in ("cycles", "missed", "late", "max_consecutive_missed", "period_p50", "period_p99",
                "period_p999", "period_max", "compute_p50", "compute_p99", "compute_max",
                "max_torque_rate", "stop_reason"):
        assert key in rt
    assert rt["stop_reason"] == "completed"
    assert rt["cycles"] + rt["missed"] == 200
    assert rt["max_torque_rate"] <= 1000.0 * (1 + 1e-9)
    metrics = json.loads((tmp_path / "d" / "metrics.json").read_text())
    traj = pq.read_table(tmp_path / "d" / "trajectory.parquet").to_pydict()
    rec = pq.read_table(tmp_path / "robot" / "applied.parquet").to_pydict()
    # independent: what the robot applied at tick k + 1 is what the runtime wrote for state k
    written = dict(zip(np.asarray(traj["rt_seq"]).astype(int), traj["rt_command_0"]))
    fresh = np.asarray(rec["fresh"]) == 1
    seq = np.asarray(rec["seq"]).astype(int)
    u = np.asarray(rec["u_0"])
    # A state that comes late makes the runtime resend its held command under the next sequence
    # number (a missed cycle holds the last command); if that resend reaches the robot before the
    # late state's own answer, the robot applies the held command: the one written for the
    # latest earlier state. The last state's answer may be overtaken by the final command.
    order = sorted(written)
    checked = held = 0
    for k in np.nonzero(fresh)[0]:
        s = seq[k] - 1
        if s not in written or s == order[-1]:
            continue
        if u[k] == pytest.approx(written[s], rel=0, abs=1e-12):
            checked += 1
            continue
        earlier = [q for q in order if q < s]
        assert earlier, (k, s)
        assert u[k] == pytest.approx(written[earlier[-1]], rel=0, abs=1e-12), (k, s)
        held += 1
    assert checked > 150 and held <= 0.1 * checked
    from slidingmodes.experiment.files import resolve_scenario

    sets = dict(zip(SETS[1::2], SETS[1::2]))
    overrides = {k.split("=")[0]: float(k.split("=")[1]) for k in sets}
    overrides["substeps"] = int(overrides["substeps"])
    simulated = resolve_scenario("pzt-force-limit").run({**overrides, "duration": 0.4})
    assert set(simulated.trajectory) <= set(traj)  # the channels of a simulated run
    assert set(simulated.metrics) <= set(metrics)  # and the scenario's own metrics


def test_a_burst_of_25_lost_states_stops_without_a_jump(tmp_path):
    from slidingmodes.experiment.files import resolve_scenario
    from slidingmodes.runtime import RobotError
    from slidingmodes.runtime.deploy import plan
    from slidingmodes.runtime.udp import UdpRobot

    sim, port = _robot_sim(tmp_path, "--burst-at", "0.1", "--burst", "25", "--command-delay", "0")
    # a client of another layout (another period) is refused, naming both
    other = plan(resolve_scenario("pzt-force-limit"), {"T": 0.0025, "D": 500.0, "D_F": 500.0,
                                                       "substeps": 150})
    with pytest.raises(RobotError, match="layout mismatch"):
        UdpRobot("127.0.0.1", port, other.layout, other.period).read(5.0)
    rc, err = _finish(_deploy(port, tmp_path / "d", "--rate-limit", "500"))
    _finish(sim)
    assert rc == 3, err
    assert "communication_constraints_violation" in err
    rt = json.loads((tmp_path / "d" / "runtime.json").read_text())
    assert rt["stop_reason"] == "communication_constraints_violation"
    assert rt["max_consecutive_missed"] == 20
    robot = json.loads((tmp_path / "robot" / "robot.json").read_text())
    assert robot["max_command_rate"] <= 500.0 * (1 + 1e-9)  # on the robot's own record
    assert robot["end"] == "final command" and robot["command_delay"] == 0


def test_refusals_name_the_fix(tmp_path):
    from slidingmodes.cli import main

    assert main(["deploy", "pzt-force-limit", "--robot", "udp://127.0.0.1:9", "--duration",
                 "1", "--out", str(tmp_path / "a")]) == 2  # T = 50 us: infeasible
    assert main(["deploy", "pzt-force-limit", "--robot", "udp://10.0.0.1:9", "--duration",
                 "1", "--out", str(tmp_path / "b"), *SETS]) == 2  # not loopback
    for url in ("udp://127.0.0.1:99999", "udp://127.0.0.1:0", "udp://127.0.0.1:x"):
        assert main(["deploy", "pzt-force-limit", "--robot", url, "--duration", "1", "--out",
                     str(tmp_path / "c"), *SETS]) == 2, url  # was an internal error (exit 1)
    for opt in (["--rate-limit", "-1"], ["--rate-limit", "nan"], ["--max-missed", "0"],
                ["--safe-damping", "-1"], ["--safe-damping", "inf"]):
        assert main(["deploy", "pzt-force-limit", "--robot", "udp://127.0.0.1:9", "--duration",
                     "1", "--out", str(tmp_path / "d"), *SETS, *opt]) == 2, opt
    assert not any((tmp_path / x).exists() for x in "bcd")


@pytest.mark.parametrize("opt", [
    ["--port", "99999"], ["--port", "-1"], ["--loss", "nan"], ["--seed", "-1"],
    ["--burst-at", "nan", "--burst", "3"], ["--delay", "inf"], ["--jitter", "nan"],
    ["--max-duration", "-1"]])
def test_robot_sim_refuses_bad_options_before_serving(opt, tmp_path):
    """Each was an internal error (port, seed) or accepted (NaN times) before."""
    from slidingmodes.cli import main

    args = ["robot-sim", "pzt-force-limit", *SETS, "--once", "--out", str(tmp_path / "r")]
    if "--port" not in opt:
        args += ["--port", "0"]
    assert main([*args, *opt]) == 2, opt
    assert not (tmp_path / "r").exists()


def test_refusal_message_names_the_feasible_minimum(capsys, tmp_path):
    from slidingmodes.cli import main

    main(["deploy", "pzt-force-limit", "--robot", "udp://127.0.0.1:9", "--duration", "1",
          "--out", str(tmp_path / "a")])
    err = capsys.readouterr().err
    assert "0.001 s" in err and "--set T=0.001" in err


def test_ctrl_c_leaves_the_robot_with_the_safe_command(tmp_path):
    sim, port = _robot_sim(tmp_path, once=False)
    dep = _deploy(port, tmp_path / "d", duration=30.0)
    assert sim.stderr is not None
    line = sim.stderr.readline()  # "session 1: client ..."
    assert "session 1" in line
    time.sleep(0.5)
    dep.send_signal(signal.SIGINT)
    rc, err = _finish(dep)
    assert rc == 130, err
    assert "session 1 ended: final command" in sim.stderr.readline()
    sim.send_signal(signal.SIGINT)  # robot-sim: Ctrl-C ends it with 130, its record written
    sim_rc, _ = _finish(sim)
    assert sim_rc == 130
    rt = json.loads((tmp_path / "d" / "runtime.json").read_text())
    assert rt["stop_reason"] == "interrupted" and rt["safe_reached"]
    robot = json.loads((tmp_path / "robot" / "robot.json").read_text())
    assert robot["end"] == "interrupted" and robot["sessions"] == 1
    rec = pq.read_table(tmp_path / "robot" / "applied.parquet").to_pydict()
    steps = np.abs(np.diff(np.asarray(rec["u_0"])))
    assert steps.max() <= 1000.0 * 0.002 * (1 + 1e-9)  # the stop ramp: no jump
