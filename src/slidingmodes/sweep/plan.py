"""The plan of a sweep: every combination of a parameter grid (x seeds), validated before running.

A :class:`SweepPlan` is built and checked entirely before any run is submitted: unknown parameter
names (valid names listed, nearest first), values out of range (each combination goes through the
scenario's parameter model), conflicting options; the scenario's own checks (a scenario file
builds its experiment, ~10 ms) run once per distinct design (:meth:`SweepPlan.designs`), not per
seed. Each planned run has a stable id made of its
swept values and a hash of its full validated parameters, so a sweep restarted with the same
output folder finds the runs it already finished.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import ParameterError, UnknownNameError
from ..experiment.scenario import Scenario

SEED = "seed"
MAX_RUNS = 100_000  # runs in one plan: each is validated (~0.1 ms) and held (~2 kB) before any runs


@dataclass(frozen=True)
class PlannedRun:
    """One run of a sweep.

    Attributes:
        run_id: folder name under ``<out>/runs/`` (swept values + an 8-hex hash of ``params``).
        overrides: what is passed to ``Scenario.run`` (the --set values, this combination's grid
            values and its seed).
        params: the full validated parameters (JSON types), as stored in ``run.json``.
        swept: this run's values of the swept parameters (grid order, then ``seed``).
    """

    run_id: str
    overrides: dict[str, Any]
    params: dict[str, Any]
    swept: dict[str, Any]


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: scenario, grid, fixed values, seeds and the list of runs.

    Attributes:
        scenario: the scenario object (sent to the workers as it is).
        scenario_ref: what the user named (a built-in name or a scenario file).
        grid: swept parameter -> its values, in the order given.
        fixed: the --set overrides common to every run.
        seeds: number of seeds (seed = 0 .. seeds-1), or None when seeds are not swept.
        runs: every combination, grid order with the seed varying fastest.
    """

    scenario: Scenario
    scenario_ref: str
    grid: dict[str, list[Any]]
    fixed: dict[str, Any]
    seeds: int | None
    runs: tuple[PlannedRun, ...]
    vary: dict[str, Distribution] = field(default_factory=dict)

    @property
    def swept_names(self) -> list[str]:
        """The swept parameters: the grid's, then ``seed`` when seeds are swept."""
        return [*self.grid, *([SEED] if self.seeds is not None else [])]

    def designs(self) -> list[dict[str, Any]]:
        """The distinct designs the plan runs, as overrides for the check before running: each
        combination of the grid and the fixed values (the seed left at its default: it only
        draws noise), with each varied parameter at the smallest and at the largest value drawn
        for it (every corner of their box)."""
        groups: dict[str, tuple[dict[str, Any], dict[str, list[float]]]] = {}
        for r in self.runs:
            base = {k: v for k, v in r.overrides.items() if k != SEED and k not in self.vary}
            key = json.dumps(base, sort_keys=True, default=str)
            _, drawn = groups.setdefault(key, (base, {n: [] for n in self.vary}))
            for n in self.vary:
                drawn[n].append(float(r.overrides[n]))
        out = []
        for base, drawn in groups.values():
            ends = [sorted({min(v), max(v)}) for v in drawn.values()]
            for corner in itertools.product(*ends):
                out.append({**base, **dict(zip(drawn, corner))})
        return out

    def describe(self) -> dict[str, Any]:
        """JSON description (stored as ``sweep.json`` and in the results' metadata)."""
        from ..core.types import jsonable

        return {
            "scenario": self.scenario.name,
            "scenario_ref": self.scenario_ref,
            "grid": jsonable(self.grid),
            "fixed": jsonable(self.fixed),
            "seeds": self.seeds,
            "vary": {n: d.text for n, d in self.vary.items()},
            "runs": len(self.runs),
        }


@dataclass(frozen=True)
class Distribution:
    """The law of a parameter drawn anew for every seed (``--vary NAME=uniform(a,b)``).

    Attributes:
        kind: ``"uniform"`` (``a`` <= value < ``b``) or ``"normal"`` (mean ``a``, standard
            deviation ``b``). a, b: its two numbers. text: as given (stored in ``sweep.json``).

    The value of seed ``s`` is drawn from that seed's own stream for this parameter,
    ``numpy.random.default_rng(SeedSequence([s, crc32(name)]))``: it depends only on the seed and
    the parameter's name (not on the other varied parameters, on the grid, or on the order of
    the runs), and is independent of the sensor noise the seed draws inside the run.
    """

    kind: str
    a: float
    b: float
    text: str

    def draw(self, seed: int, name: str) -> float:
        import zlib

        import numpy as np

        rng = np.random.default_rng(np.random.SeedSequence([int(seed),
                                                            zlib.crc32(name.encode("utf-8"))]))
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))


_DIST = re.compile(r"^\s*(uniform|normal)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$")


def parse_vary(items: Sequence[str]) -> dict[str, Distribution]:
    """``["mass_scale=uniform(0.9,1.1)"]`` -> ``{"mass_scale": Distribution("uniform", ...)}``."""
    out: dict[str, Distribution] = {}
    for item in items:
        name, _, text = item.partition("=")
        name = name.strip()
        m = _DIST.match(text)
        if not name or m is None:
            raise ParameterError("--vary", item, "PARAM=uniform(LOW,HIGH) or "
                                 "PARAM=normal(MEAN,STD) (for example mass_scale=uniform(0.9,1.1))")
        if name in out:
            raise ParameterError(f"--vary {name}", item, "each parameter once")
        try:
            a, b = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise ParameterError(f"--vary {name}", text, "two numbers in the parentheses") from None
        kind = m.group(1)
        if not (math.isfinite(a) and math.isfinite(b)) or (kind == "uniform" and not a < b) \
                or (kind == "normal" and not b > 0):
            raise ParameterError(f"--vary {name}", text, "uniform(LOW,HIGH) with LOW < HIGH, or "
                                 "normal(MEAN,STD) with STD > 0 (finite numbers)")
        out[name] = Distribution(kind, a, b, f"{kind}({a:g},{b:g})")
    return out


def parse_grid_values(name: str, text: str) -> list[Any]:
    """The values of ``--grid NAME=TEXT``: a JSON list without its brackets (``8,11.5,15``,
    ``true,false``, ``[1,2],[3,4]``, ``"a","b"``) or plain comma-separated words (``a,b``)."""
    text = text.strip()
    if not text:
        raise ParameterError(f"--grid {name}", text, "at least one value: NAME=v1,v2,...")
    try:
        values = json.loads("[" + text + "]")
    except json.JSONDecodeError:
        values = []
        for word in text.split(","):
            word = word.strip()
            if not word:
                raise ParameterError(f"--grid {name}", text,
                                     "comma-separated values without empty items") from None
            try:
                values.append(json.loads(word))
            except json.JSONDecodeError:
                values.append(word)
    if not values:
        raise ParameterError(f"--grid {name}", text, "at least one value: NAME=v1,v2,...")
    return list(values)


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["F_r=8,11.5", "T=1e-4,5e-5"]`` -> ``{"F_r": [8, 11.5], "T": [1e-4, 5e-5]}``."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        if "=" not in item:
            raise ParameterError("--grid", item, "PARAM=v1,v2,... (for example F_r=8,11.5,15)")
        name, text = item.split("=", 1)
        name = name.strip()
        if not name:
            raise ParameterError("--grid", item, "PARAM=v1,v2,... with a parameter name")
        if name in grid:
            raise ParameterError(f"--grid {name}", item,
                                 "each parameter once: give all its values in one --grid")
        grid[name] = parse_grid_values(name, text)
    return grid


def _label(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


def run_id(scenario_name: str, swept: Mapping[str, Any], params: Mapping[str, Any]) -> str:
    """Stable folder name of a run: its swept values and a hash of its full parameters.

    The hash covers every validated parameter, so changing a --set value or a scenario default
    makes new runs instead of reusing results computed with other parameters."""
    blob = json.dumps({"scenario": scenario_name, "params": params}, sort_keys=True,
                      separators=(",", ":"))
    digest = hashlib.sha1(blob.encode("utf-8")).hexdigest()[:8]
    readable = "_".join(f"{k}={_label(v)}" for k, v in swept.items())
    readable = re.sub(r"[^A-Za-z0-9._=+-]+", "-", readable)[:80].strip("-_")
    return f"{readable}-{digest}" if readable else digest


def build_plan(
    scenario: Scenario,
    grid: Mapping[str, Sequence[Any]],
    *,
    fixed: Mapping[str, Any] | None = None,
    seeds: int | None = None,
    scenario_ref: str | None = None,
    vary: Mapping[str, Distribution] | None = None,
) -> SweepPlan:
    """Every combination of ``grid`` (x seeds), each validated by the scenario's parameter model
    (:meth:`Scenario.model_parameters`), and every distinct design of the plan
    (:meth:`SweepPlan.designs`: the seed at its default, each varied parameter at the smallest and
    the largest value drawn) by the scenario's full :meth:`Scenario.parameters`.

    Args:
        scenario: the scenario to sweep.
        grid: parameter name -> values (at least one value each; names must be parameters).
        fixed: overrides applied to every run (``--set``); may not name a swept parameter.
        seeds: sweep ``seed`` over 0 .. seeds-1 (the scenario needs a ``seed`` parameter when
            seeds > 1); None leaves the seed at its default or fixed value.
        scenario_ref: what the user named (default: ``scenario.name``).
        vary: parameters drawn anew for every seed (:class:`Distribution`; needs ``seeds``);
            each drawn value is validated by the parameter model like a ``--set`` value and
            recorded in the run's parameters.

    Raises:
        UnknownNameError: a grid or fixed name that is not a parameter (valid names, nearest first).
        ParameterError: a value out of range (its field named), duplicate values, conflicts.
    """
    fixed = dict(fixed or {})
    fields = scenario.Params.model_fields
    vary = dict(vary or {})
    for name in [*grid, *fixed, *vary]:
        if name not in fields:
            raise UnknownNameError(f"parameter of '{scenario.name}'", name, fields)
    for name in vary:
        if name in grid or name in fixed or name == SEED:
            raise ParameterError(f"--vary {name}", vary[name].text,
                                 "a parameter that is not also given by --grid or --set (nor "
                                 "the seed)")
    for name in grid:
        if name in fixed:
            raise ParameterError(name, fixed[name], f"either --grid {name}=... or --set {name}=..., "
                                 "not both")
        if len(grid[name]) == 0:
            raise ParameterError(f"--grid {name}", [], "at least one value")
    if seeds is not None:
        if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
            raise ParameterError("--seeds", seeds, "an integer >= 1")
        if SEED not in fields:
            if seeds > 1:
                raise ParameterError(
                    "--seeds", seeds,
                    f"1: scenario '{scenario.name}' has no '{SEED}' parameter to vary")
            seeds = None
        elif SEED in grid or SEED in fixed:
            raise ParameterError("--seeds", seeds,
                                 f"no --seeds when '{SEED}' is given by --grid or --set")
    if vary and seeds is None:
        raise ParameterError("--vary", ", ".join(vary), "--seeds N with it: each seed draws "
                             "its own values")
    names = list(grid)
    value_lists = [list(grid[n]) for n in names]
    total = math.prod(len(v) for v in value_lists) * (seeds if seeds is not None else 1)
    if total > MAX_RUNS:
        what = " x ".join([*(f"{len(v)} {n}" for n, v in zip(names, value_lists)),
                           *([f"{seeds} seeds"] if seeds is not None else [])])
        raise ParameterError("--seeds" if seeds is not None and not names else "--grid", total,
                             f"at most {MAX_RUNS} runs in one sweep (this plan: {what}); split "
                             "it into several sweeps with their own --out")
    seed_values: list[int | None] = list(range(seeds)) if seeds is not None else [None]
    runs: list[PlannedRun] = []
    seen: dict[str, dict[str, Any]] = {}
    from ..core.types import jsonable

    for combo in itertools.product(*value_lists):
        for seed in seed_values:
            overrides = {**fixed, **dict(zip(names, combo))}
            if seed is not None:
                overrides[SEED] = seed
                overrides.update({n: d.draw(seed, n) for n, d in vary.items()})
            # the model's names and ranges for every run (the full check: per design, below)
            p = scenario.model_parameters(overrides)
            params = jsonable(p.model_dump())
            swept = {n: params[n] for n in names}
            if seed is not None:
                swept[SEED] = seed
            rid = run_id(scenario.name, swept, params)
            if rid in seen:
                raise ParameterError(
                    "--grid", swept, f"distinct values: {swept} and {seen[rid]} are the same run "
                    "after validation")
            seen[rid] = dict(zip(names, combo))
            runs.append(PlannedRun(rid, jsonable(overrides), params, swept))
    plan = SweepPlan(scenario, scenario_ref or scenario.name,
                     {n: list(v) for n, v in zip(names, value_lists)}, jsonable(fixed),
                     seeds, tuple(runs), vary)
    for design in plan.designs():  # the scenario's own checks (a file's experiment built)
        scenario.parameters(design)
    return plan
