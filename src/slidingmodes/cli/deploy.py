"""`slidingmodes deploy`: a scenario's controller on the real-time runtime against a robot."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import click

from .common import FailedRun, parse_sets, resolve


@click.command("deploy")
@click.argument("name")
@click.option("--robot", "robot", required=True, metavar="URL",
              help="The robot: udp://127.0.0.1:PORT (slidingmodes robot-sim).")
@click.option("--duration", type=float, required=True, metavar="S",
              help="Run time [s] on the robot's clock (sets the scenario's duration).")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="Folder for runtime.json, trajectory.parquet, metrics.json, run.json.")
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="Override a scenario parameter (the same as the robot's).")
@click.option("--rate-limit", type=float, default=1000.0, show_default=True,
              help="Largest command rate [command unit/s] (N m/s for torques).")
@click.option("--max-missed", type=int, default=20, show_default=True,
              help="Consecutive missed cycles that stop the run.")
@click.option("--safe-damping", type=float, default=0.0, show_default=True,
              help="Joint damping K_d of the safe command (0: zero torque with gravity "
                   "compensation).")
@click.option("--realtime/--no-realtime", default=True, show_default=True,
              help="Run under SCHED_FIFO priority 80 (as libfranka enforces), when permitted.")
@click.option("--overwrite", is_flag=True, help="Replace the --out folder.")
def deploy_cmd(name: str, robot: str, duration: float, out: Path, sets: tuple[str, ...],
               rate_limit: float, max_missed: int, safe_damping: float, overwrite: bool,
               realtime: bool) -> None:
    """Run scenario NAME's controller on the runtime against ROBOT for --duration seconds.

    Exit status 0 when it completed; 3 on a safety stop (runtime.json stop_reason:
    communication_constraints_violation, controller_fault, watchdog_timeout) or when the
    deployed run failed (diverged: metrics.json says why); 1 when the robot
    cannot be reached or fails; 130 when interrupted (the robot is left with the safe command);
    2 for bad input (nothing ran)."""
    from ..analysis.health import run_failure
    from ..core.types import jsonable
    from ..runs import check_out_folder, write_run
    from ..runtime.deploy import deployed_metrics, deployed_trajectory, plan, runtime_summary, warm_controller
    from ..runtime.loop import Runtime, RuntimeConfig
    from ..runtime.realtime import set_realtime
    from ..runtime.safety import COMPLETED, INTERRUPTED
    from ..runtime.udp import UdpRobot, parse_robot_url

    _check_options(rate_limit, max_missed, safe_damping)
    check_out_folder(out, overwrite=overwrite)
    host, port = parse_robot_url(robot)
    dp = plan(resolve(name), parse_sets(sets), duration=duration)
    cfg = RuntimeConfig(dp.period, duration, rate_limit=rate_limit, max_missed=max_missed)
    ctrl = warm_controller(dp)
    rt_note = set_realtime() if realtime else "off (--no-realtime)"
    if rt_note is not None:
        click.echo(f"real-time scheduling: {rt_note}", err=True)
    rob = UdpRobot(host, port, dp.layout, dp.period)
    rt = Runtime(ctrl, rob, cfg, dp.safe(safe_damping), measurements=list(dp.layout.measurements),
                 n_state=dp.layout.n_state, adapt=dp.adapt if dp.sites else None)
    t0 = time.perf_counter()
    res = rt.run(tau_init=dp.tau_init, u_init=dp.u_init)
    wall = time.perf_counter() - t0
    summary = runtime_summary(dp, res, rate_limit=rate_limit, duration=duration)
    summary["robot"] = robot
    summary["realtime"] = rt_note is None
    traj = deployed_trajectory(dp, ctrl, res)
    try:
        result = deployed_metrics(dp, traj)
    except Exception as e:  # a stopped run may be too short for the scenario's metrics
        from ..core.results import RunResult

        result = RunResult(dp.scenario.name, dp.params, traj,
                           {"status": "not computed", "reason": f"{type(e).__name__}: {e}"}, {})
    result.wall_time = wall
    result.extra["runtime"] = {k: summary[k] for k in ("stop_reason", "cycles", "missed")}
    write_run(dp.scenario, result, out, figures=False, report=False, overwrite=overwrite)
    (out / "runtime.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    click.echo(f"{dp.scenario.name}: {summary['stop_reason']} after {summary['cycles']} cycles "
               f"({summary['missed']} missed, {summary['late']} late); period p99 "
               f"{summary['period_p99'] * 1e3:.3f} ms, compute p99 "
               f"{summary['compute_p99'] * 1e3:.3f} ms, max command rate "
               f"{summary['max_torque_rate']:.1f}/s; the robot held instead of "
               f"{summary['dropped']} commands")
    click.echo(f"run folder: {out}")
    if res.stop_reason == INTERRUPTED:
        click.echo("interrupted (the robot holds the safe command)", err=True)
        raise click.exceptions.Exit(130)
    if res.stop_reason != COMPLETED:
        raise FailedRun(f"safety stop: {res.stop_reason}: {res.message} (run folder: {out})")
    failure = run_failure(result)
    if failure is not None:  # completed, but the deployed run itself failed (diverged ...)
        raise FailedRun(f"{failure} (run folder: {out})")


def _check_options(rate_limit: float, max_missed: int, safe_damping: float) -> None:
    """The runtime's options, named as the user typed them, before anything is built."""
    from ..errors import ParameterError

    if not (math.isfinite(rate_limit) and rate_limit > 0):
        raise ParameterError("--rate-limit", rate_limit, "a finite rate > 0 [command unit/s] "
                             "(N m/s for torques; the Franka interface's is 1000)")
    if max_missed < 1:
        raise ParameterError("--max-missed", max_missed, "an integer >= 1")
    if not (math.isfinite(safe_damping) and safe_damping >= 0):
        raise ParameterError("--safe-damping", safe_damping, "a finite damping >= 0 [N m s/rad] "
                             "(0: zero torque with gravity compensation)")
