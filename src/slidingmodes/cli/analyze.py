"""``slidingmodes analyze``: the linearized sampled closed loop of a scenario in each mode, and
the check ``run`` makes before it simulates (:func:`check_design`)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import click

from .common import fmt, parse_sets, resolve


def _num(x: float) -> str:
    return fmt(x) if math.isfinite(x) else ("inf" if x > 0 else "nan")


@click.command("analyze")
@click.argument("name")
@click.option("--set", "sets", multiple=True, metavar="PARAM=VALUE",
              help="Override a documented parameter (repeatable).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the analysis as one JSON object on stdout, nothing else.")
@click.option("--no-limits", is_flag=True,
              help="Skip the stability limits (bisection on the linear model).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Folder for analysis.json and the figure analysis.png.")
@click.option("--overwrite", is_flag=True,
              help="Replace analysis.json / analysis.png already in --out.")
def analyze_cmd(name: str, sets: tuple[str, ...], as_json: bool, no_limits: bool,
                out: Path | None, overwrite: bool) -> None:
    """Linearized sampled closed loop of scenario NAME (or FILE) in each of its modes: spectral
    radius, poles, gain / phase / delay margins at the actuator inputs (python-control), and the
    largest stable T, contact stiffness, link delay and nominal-mass error."""
    from ..linearize.precheck import analyze_finite

    if out is not None:
        _check_analysis_folder(out, overwrite)
    defaults = resolve(name).parameters({}).model_dump()
    res = analyze_finite(name, parse_sets(sets), defaults, limits=not no_limits)
    data = res.to_json()
    if out is not None:
        from ..analysis.linear.figure import draw

        out.mkdir(parents=True, exist_ok=True)
        (out / "analysis.json").write_text(json.dumps(data, indent=1))
        if res.modes:
            draw(res.scenario, res.modes, out / "analysis.png", impedance=_impedance(name, sets))
    if as_json:
        click.echo(json.dumps(data))
        return
    click.echo(f"{res.scenario}: " + ("no mode could be linearized" if not res.modes else
                                      "stable in every linear mode" if res.stable else "UNSTABLE"))
    for m in res.modes:
        mg = ", ".join(f"u{g.actuator}: GM {_num(g.gain_margin)} PM {_num(g.phase_margin)} deg "
                       f"DM {_num(g.delay_margin)} s" for g in m.margins)
        click.echo(f"  {m.name:18s} rho = {m.spectral_radius:.6f} "
                   f"{'stable' if m.stable else 'UNSTABLE'}  {mg}")
    for k, why in res.not_linear.items():
        click.echo(f"  {k:18s} not linearized: {why}")
    for lm in res.limits:
        click.echo(f"  limit {lm.parameter} ({lm.side}, mode {lm.mode}): {_num(lm.value)} "
                   f"{lm.unit} (nominal {fmt(lm.nominal)})")
    if out is not None:
        click.echo(f"analysis folder: {out}")


#: the files ``analyze --out`` writes
ANALYSIS_FILES = ("analysis.json", "analysis.png")


def _check_analysis_folder(out: Path, overwrite: bool) -> None:
    """Refuse (exit 2, before any analysis) an --out that is a file, or that holds an earlier
    analysis, without --overwrite (nothing is overwritten silently)."""
    from ..errors import ParameterError

    if out.exists() and not out.is_dir():
        raise ParameterError("--out", str(out), "a folder (this is a file)")
    present = [f for f in ANALYSIS_FILES if (out / f).exists()]
    if present and not overwrite:
        raise ParameterError("--out", str(out), "a folder without an earlier analysis (it holds "
                             f"{', '.join(present)})", hint="--overwrite replaces them")


def _impedance(name: str, sets: tuple[str, ...]) -> dict[str, float] | None:
    """The operator's and environment's figures of a 1-DOF bilateral scenario (None otherwise)."""
    p = resolve(name).parameters(parse_sets(sets)).model_dump()
    keys = ("C_h", "B_h", "alpha", "beta", "k_e")
    if not all(isinstance(p.get(k), (int, float)) for k in keys) or "x_w" not in p:
        return None
    return {k: float(p[k]) for k in keys}


def check_design(name: str, overrides: dict[str, Any]) -> None:
    """Refuse (exit 2) a design whose linearized sampled loop is unstable in some mode
    (:func:`slidingmodes.linearize.precheck.check_before_run`); a note on stderr when the
    analysis itself cannot be made. A design checked before with the same parameters and code
    is not analysed again (:mod:`slidingmodes.analysis.verdicts`)."""
    from ..analysis import verdicts
    from ..core.types import jsonable
    from ..errors import ParameterError, SlidingModesError

    sc = resolve(name)
    key = verdicts.design_key(sc.name, getattr(sc, "source", None),
                              jsonable(sc.parameters(overrides).model_dump()))
    known = verdicts.lookup(key)
    if known is not None:
        if known[0] == verdicts.NOTE:
            print(f"note: no linear check before the run ({known[1]})", file=sys.stderr)
        return
    from ..linearize.precheck import check_before_run

    defaults = sc.parameters({}).model_dump()
    try:
        check_before_run(name, overrides, defaults)
    except ParameterError:
        raise
    except SlidingModesError as e:  # the model cannot be made: say so, and run
        print(f"note: no linear check before the run ({e})", file=sys.stderr)
        verdicts.record(key, verdicts.NOTE, str(e))
        return
    verdicts.record(key, verdicts.STABLE)
