"""`slidingmodes robot-sim`: a scenario's world as an emulated robot over UDP on 127.0.0.1."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import click

from .common import parse_sets, resolve


@click.command("robot-sim")
@click.argument("name")
@click.option("--port", type=click.IntRange(0, 65535), required=True,
              help="UDP port on 127.0.0.1 (0: a free one, "
              "printed).")
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="Override a scenario parameter (the same on both sides).")
@click.option("--loss", type=float, default=0.0, help="Probability of losing a state packet.")
@click.option("--burst-at", type=float, default=None, metavar="S",
              help="Time [s] of a burst of lost state packets.")
@click.option("--burst", type=int, default=0, metavar="N", help="Length of that burst.")
@click.option("--delay", type=float, default=0.0, metavar="S", help="Fixed delay [s] of each "
              "state packet.")
@click.option("--jitter", type=float, default=0.0, metavar="S",
              help="Uniform random extra delay in [0, S] of each state packet.")
@click.option("--seed", type=int, default=0, help="Seed of the random loss and jitter.")
@click.option("--command-delay", type=click.IntRange(0, 1), default=1, show_default=True,
              help="Periods from a state to the command answering it acting (1: as on a 1 kHz "
                   "arm; 0: as the simulator's zero-order hold).")
@click.option("--once", is_flag=True, help="Exit after one session.")
@click.option("--max-duration", type=float, default=None, metavar="S",
              help="End a session after S seconds of robot time.")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Folder for the record of what was applied (applied.parquet, robot.json).")
@click.option("--realtime/--no-realtime", default=True, show_default=True,
              help="Run under SCHED_FIFO priority 80 (as libfranka enforces), when permitted.")
@click.option("--overwrite", is_flag=True, help="Replace the --out folder.")
def robot_sim_cmd(name: str, port: int, sets: tuple[str, ...], loss: float,
                  burst_at: float | None, burst: int, delay: float, jitter: float, seed: int,
                  command_delay: int, once: bool, max_duration: float | None, out: Path | None,
                  overwrite: bool, realtime: bool) -> None:
    """Run scenario NAME's world (analytic, Pinocchio or MuJoCo) as a robot paced by the wall
    clock at the scenario's period, speaking the UDP protocol of docs/runtime.md on 127.0.0.1.
    Ctrl-C ends it (exit 130) after writing the record."""
    from ..runs import check_out_folder
    from ..runtime.deploy import plan
    from ..runtime.emulator import Emulator, Faults
    from ..runtime.realtime import set_realtime

    if max_duration is not None and not (math.isfinite(max_duration) and max_duration > 0):
        from ..errors import ParameterError

        raise ParameterError("--max-duration", max_duration, "a finite time > 0 [s]")
    if out is not None:
        check_out_folder(out, overwrite=overwrite)
    faults = Faults(loss=loss, burst_at=burst_at, burst=burst, delay=delay, jitter=jitter,
                    seed=seed)
    dp = plan(resolve(name), parse_sets(sets))
    emu = Emulator(dp.plant(), port, faults, delay=command_delay)
    rt_note = set_realtime() if realtime else "off (--no-realtime)"
    if rt_note is not None:
        click.echo(f"real-time scheduling: {rt_note}", err=True)
    click.echo(f"robot-sim {dp.scenario.name}: udp://127.0.0.1:{emu.port}, period "
               f"{dp.period:g} s, {dp.layout.n_command} commands", err=True)
    sys.stderr.flush()
    interrupted = False
    try:
        while True:
            if not emu.wait_session():
                break
            click.echo(f"session {emu.counters['sessions'] + 1}: client {emu.client}", err=True)
            sys.stderr.flush()
            end = emu.run_session(max_duration)
            emu.counters["end"] = end
            click.echo(f"session {emu.counters['sessions']} ended: {end} "
                       f"({emu.counters['ticks']} ticks, {emu.counters['held']} held)", err=True)
            if once:
                break
    except KeyboardInterrupt:
        interrupted = True
        emu.counters["end"] = "interrupted"
    finally:
        emu.close()
        if out is not None:
            _write_record(emu, out, overwrite)
    if interrupted:
        click.echo("interrupted", err=True)
        raise click.exceptions.Exit(130)


def _write_record(emu: object, out: Path, overwrite: bool) -> None:
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..runtime.emulator import Emulator

    if not isinstance(emu, Emulator):  # pragma: no cover - always one
        return
    if overwrite and out.is_dir():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    rec = emu.record()
    pq.write_table(pa.table(rec), out / "applied.parquet")
    info = dict(emu.counters)
    info["faults"] = {k: getattr(emu.faults, k) for k in ("loss", "burst_at", "burst", "delay",
                                                          "jitter", "seed")}
    info["period"] = emu.plant.timing.control_period
    info["command_delay"] = emu.delay
    if rec["seq"].size > 1:  # the largest change of the applied command from one tick to the next
        import numpy as np

        u = np.column_stack([rec[f"u_{i}"] for i in range(emu.layout.n_command)])
        info["max_command_rate"] = float(np.max(np.abs(np.diff(u, axis=0)))
                                         / emu.plant.timing.control_period)
    (out / "robot.json").write_text(json.dumps(info, indent=2) + "\n")
    click.echo(f"record: {out / 'applied.parquet'}", err=True)
