"""The results of a sweep: one table row per run, one figure per numeric metric.

``results.parquet`` columns, one row per planned run (in plan order):

- ``run_id`` (folder under ``runs/``), ``status`` ("ok", "failed", or "pending" for a run not
  done when the table was written), ``error`` (one line, "" when ok);
- the parameters: the swept ones first (grid order, then ``seed``, then the parameters drawn per
  seed by ``--vary``), then every other parameter
  (list values as JSON text); SI units, listed in the file's metadata;
- the numeric metrics, flattened (``a.b`` for nested dicts, ``a.0 ...`` for short lists; a metric
  whose name is also a parameter's gets the prefix ``metric.``); undefined values are NaN;
- ``wall_time_s``, ``n_warnings``, ``finished`` (UTC ISO), ``host``.

``spread.parquet``: the spread of every numeric metric over the finished runs, one row per
(combination of the grid, metric): the grid values, ``metric``, ``unit``, ``n`` (runs where it is
defined), ``mean``, ``std`` (ddof = 1; NaN for one run), ``min``, ``p05``, ``median``, ``p95``,
``max`` (booleans as fractions of true).

The schema metadata key ``slidingmodes`` holds JSON: the sweep plan, ``param_units``,
``metric_units`` and ``metric_meanings`` (by column). Figures: ``figures/<metric>.png``, the
metric against the first swept parameter, one line per combination of the other swept
parameters, the mean over seeds with error bars of one standard deviation (ddof = 1) and the
single runs as dots; failed runs are left out and counted in the title.
"""

from __future__ import annotations

import json
import math
import os
import textwrap
from pathlib import Path
from typing import Any

from . import store
from .plan import SEED, SweepPlan
from .store import FIGURES, RESULTS, SPREAD, figure_name

_MAX_LIST = 32  # longer list metrics stay in the run's metrics.json only


def flatten_numeric(metrics: dict[str, Any]) -> dict[str, float | int | bool]:
    """The numeric leaves of a metrics dict: nested dicts as ``a.b``, short lists as ``a.0``...
    ``None`` (an undefined metric) becomes NaN; text is left out."""
    out: dict[str, float | int | bool] = {}

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else str(k), x)
        elif isinstance(v, list):
            if len(v) <= _MAX_LIST:
                for i, x in enumerate(v):
                    walk(f"{prefix}.{i}", x)
        elif v is None:
            out[prefix] = math.nan
        elif isinstance(v, (bool, int, float)):
            out[prefix] = v
    walk("", metrics)
    return out


_OWN_COLUMNS = ("run_id", "status", "error", "wall_time_s", "n_warnings", "finished", "host")


def _column(metric: str, reserved: set[str]) -> str:
    """The table column of a metric: its name, or ``metric.<name>`` when that name is taken."""
    return f"metric.{metric}" if metric in reserved else metric


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def collect(plan: SweepPlan, out: Path) -> tuple[Any, dict[str, Any]]:
    """The results table (a pandas DataFrame) and its metadata, from the run folders."""
    import numpy as np
    import pandas as pd

    param_names = list(plan.runs[0].params) if plan.runs else []
    swept = [*plan.swept_names, *plan.vary]  # the varied parameters right after the seed
    rest = [p for p in param_names if p not in swept]
    param_units = {row["name"]: row["unit"] for row in plan.scenario.describe()}
    metric_units: dict[str, str] = {}
    meanings: dict[str, str] = {}
    records: list[dict[str, Any]] = []
    metric_cols: list[str] = []
    reserved = {*param_names, *_OWN_COLUMNS}
    for r in plan.runs:
        folder = store.run_dir(out, r.run_id)
        marker = store.read_marker(folder)
        rec: dict[str, Any] = {"run_id": r.run_id,
                               "status": marker["status"] if marker else "pending",
                               "error": str(marker.get("error", "")) if marker else ""}
        for p in [*swept, *rest]:
            v = r.params.get(p)
            rec[p] = json.dumps(v) if isinstance(v, (list, dict)) else v
        metrics: dict[str, Any] = {}
        if marker and marker["status"] == "ok":
            m = _read_json(folder / "metrics.json")
            metrics = flatten_numeric(m) if isinstance(m, dict) else {}
            info = _read_json(folder / "run.json")
            specs = info.get("metric_specs", {}) if isinstance(info, dict) else {}
            for key in metrics:
                spec = specs.get(key.split(".", 1)[0], {}) if isinstance(specs, dict) else {}
                metric_units.setdefault(_column(key, reserved), str(spec.get("unit", "")))
                meanings.setdefault(_column(key, reserved), str(spec.get("description", "")))
        for key, v in metrics.items():
            col = _column(key, reserved)
            if col not in metric_cols:
                metric_cols.append(col)
            rec[col] = v
        rec["wall_time_s"] = float(marker.get("wall_time_s", math.nan)) if marker else math.nan
        rec["n_warnings"] = int(marker.get("n_warnings", 0)) if marker else 0
        rec["finished"] = str(marker.get("finished", "")) if marker else ""
        rec["host"] = str(marker.get("host", "")) if marker else ""
        records.append(rec)
    cols = ["run_id", "status", "error", *swept, *rest, *metric_cols,
            "wall_time_s", "n_warnings", "finished", "host"]
    df = pd.DataFrame.from_records(records, columns=cols)
    for c in metric_cols:
        vals = [rec.get(c) for rec in records]
        present = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
        complete = len(present) == len(vals)
        if complete and present and all(isinstance(v, bool) for v in present):
            df[c] = np.array(vals, dtype=bool)
        elif complete and present and all(isinstance(v, int) and not isinstance(v, bool)
                                          for v in present):
            df[c] = np.array(vals, dtype=np.int64)
        else:
            df[c] = np.array([math.nan if v is None else float(v) for v in vals], dtype=float)
    meta = {"sweep": plan.describe(), "param_units": param_units,
            "metric_units": metric_units, "metric_meanings": meanings,
            "metric_columns": metric_cols}
    return df, meta


def write_table(df: Any, meta: dict[str, Any], path: Path) -> Path:
    """Write ``df`` as parquet (zstd) with ``meta`` as JSON under the metadata key ``slidingmodes``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    md = dict(table.schema.metadata or {})
    md[b"slidingmodes"] = json.dumps(meta).encode("utf-8")
    table = table.replace_schema_metadata(md)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def spread(df: Any, plan: SweepPlan, meta: dict[str, Any]) -> Any:
    """The spread table of ``spread.parquet`` (module docstring) from the results table."""
    import numpy as np
    import pandas as pd

    grid = list(plan.grid)
    ok = df[df["status"] == "ok"]
    groups = list(ok.groupby(grid, sort=False, dropna=False)) if grid else [((), ok)]
    rows = []
    for key, sel in groups:
        gv = dict(zip(grid, key if isinstance(key, tuple) else (key,)))
        for m in meta["metric_columns"]:
            v = sel[m].astype(float).to_numpy() if m in sel else np.zeros(0)
            v = v[np.isfinite(v)]
            q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0]) if v.size else np.full(5, math.nan)
            rows.append({**gv, "metric": m, "unit": meta["metric_units"].get(m, ""),
                         "n": int(v.size), "mean": float(np.mean(v)) if v.size else math.nan,
                         "std": float(np.std(v, ddof=1)) if v.size > 1 else math.nan,
                         "min": q[0], "p05": q[1], "median": q[2], "p95": q[3], "max": q[4]})
    cols = [*grid, "metric", "unit", "n", "mean", "std", "min", "p05", "median", "p95", "max"]
    return pd.DataFrame.from_records(rows, columns=cols)


def write_results(plan: SweepPlan, out: Path, *, figures: bool = True) -> tuple[Path, list[Path]]:
    """Write ``results.parquet``, ``spread.parquet`` and (``figures``) one figure per numeric
    metric; the sweep's ``report.html`` is :func:`.report.write_sweep_report`, written from these
    files."""
    df, meta = collect(plan, out)
    path = write_table(df, meta, out / RESULTS)
    write_table(spread(df, plan, meta), {"sweep": plan.describe()}, out / SPREAD)
    figs = plot_metrics(df, plan, meta, out / FIGURES) if figures else []
    return path, figs


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def plot_metrics(df: Any, plan: SweepPlan, meta: dict[str, Any], outdir: Path) -> list[Path]:
    """One PNG per numeric metric against the first swept parameter (see module docstring)."""
    import numpy as np

    from ..analysis.figures import pyplot, save
    from ..analysis.report import si_prefix

    swept = plan.swept_names
    if not swept or df.empty:
        return []
    x_name = swept[0]
    others = [n for n in swept[1:] if n != SEED]
    x_values = list(dict.fromkeys(df[x_name].tolist()))
    numeric_x = all(_is_number(v) for v in x_values)
    pos = {v: (float(v) if numeric_x else float(i)) for i, v in enumerate(x_values)}
    groups = list(dict.fromkeys(tuple(row) for row in df[others].itertuples(index=False))) \
        if others else [()]
    ok = df[df["status"] == "ok"]
    n_failed = int((df["status"] == "failed").sum())
    n_pending = int((df["status"] == "pending").sum())
    outdir.mkdir(parents=True, exist_ok=True)
    # the rows of each (group, x value), found once: a table of 1000 seeds filtered anew for every
    # metric and value was most of the figures' time
    rows: list[dict[Any, Any]] = []
    for g in groups:
        keep = np.ones(len(ok), dtype=bool)
        for name, v in zip(others, g):
            keep &= (ok[name] == v).to_numpy()
        by_x: dict[Any, list[int]] = {}
        for i, v in enumerate(ok[x_name].tolist()):
            if keep[i]:
                by_x.setdefault(v, []).append(i)
        rows.append({v: np.asarray(ix, dtype=np.intp) for v, ix in by_x.items()})
    plt = pyplot()
    paths = []
    for metric in meta["metric_columns"]:
        unit = meta["metric_units"].get(metric, "")
        col = ok[metric].astype(float) if metric in ok else None
        finite = col[np.isfinite(col)] if col is not None else col
        scale, shown = si_prefix(float(np.max(np.abs(finite))) if finite is not None and len(finite)
                                 else 0.0, unit)
        values = col.to_numpy() if col is not None else np.full(len(ok), np.nan)
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        drew = False
        for g, g_rows in zip(groups, rows):
            xs, means, stds = [], [], []
            for v in x_values:
                vals = values[g_rows.get(v, np.zeros(0, dtype=np.intp))]
                vals = vals[np.isfinite(vals)]
                if vals.size == 0:
                    continue
                xs.append(pos[v])
                means.append(float(np.mean(vals)) / scale)
                stds.append(float(np.std(vals, ddof=1)) / scale if vals.size > 1 else 0.0)
                if plan.seeds is not None and x_name != SEED:
                    ax.plot(np.full(vals.size, pos[v]), vals / scale, ".", color="0.5",
                            alpha=0.5, ms=4, zorder=1)
            if not xs:
                continue
            label = ", ".join(f"{n}={v}" for n, v in zip(others, g)) or None
            ax.errorbar(xs, means, yerr=stds if any(stds) else None, marker="o", ms=4,
                        capsize=3, lw=1.3, label=label, zorder=2)
            drew = True
        if not drew:
            ax.text(0.5, 0.5, "no finite value in any run", ha="center", va="center",
                    transform=ax.transAxes, color="0.4")
        if numeric_x:
            xv = np.array([float(v) for v in x_values])
            if np.all(xv > 0) and xv.max() / xv.min() >= 50:
                ax.set_xscale("log")
        else:
            ax.set_xticks([pos[v] for v in x_values], [str(v) for v in x_values])
        xunit = meta["param_units"].get(x_name, "")
        ax.set_xlabel(x_name + (f" [{xunit}]" if xunit not in ("", "1") else ""))
        ax.set_ylabel(metric + (f" [{shown}]" if shown not in ("", "1") else ""))
        title = metric
        notes = [f"{n_failed} failed" if n_failed else "", f"{n_pending} pending" if n_pending else ""]
        notes = [x for x in notes if x]
        if plan.seeds is not None and x_name != SEED:
            notes.insert(0, f"mean ± std over {plan.seeds} seeds")
        if notes:
            title += " (" + ", ".join(notes) + ")"
        meaning = meta["metric_meanings"].get(metric, "")
        if meaning:
            title += "\n" + textwrap.shorten(meaning, 80, placeholder=" …")
        ax.set_title(title, fontsize=9)
        if drew and others:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        # fixed margins (room for tick labels, the axis labels and a two-line title): the figure
        # is drawn once (a tight layout or a tight crop each draws it once more)
        fig.subplots_adjust(left=0.15, right=0.97, bottom=0.12, top=0.87)
        paths.append(save(fig, outdir / figure_name(metric), tight=False))
    return paths
