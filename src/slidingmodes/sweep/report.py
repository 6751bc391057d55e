"""The HTML page of a sweep folder (``<out>/report.html``), built from the folder alone.

The plan (scenario, grid, fixed values, seeds), the count of runs by status, one table row per
run (its swept values, status and error, with a link to the run's own report), the range of each
numeric metric over the finished runs, and every metric figure embedded. Written at the end of
every sweep; ``slidingmodes report <out>`` rebuilds it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..analysis.html import atomic_write, escape, figure_html, html_page, html_table, relative_href
from ..analysis.report import REPORT_NAME, format_value, si_format
from ..errors import ConfigError
from . import store
from .store import FIGURES, RESULTS, figure_name


def is_sweep_folder(path: str | Path) -> bool:
    """True when ``path`` holds a sweep (its ``sweep.json`` and ``results.parquet``)."""
    p = Path(path)
    return (p / store.PLAN_FILE).is_file() and (p / RESULTS).is_file()


def render_sweep_report(out: Path, *, base: Path | None = None) -> str:
    """The HTML text of the sweep folder ``out``; links relative to ``base`` (default ``out``)."""
    import pyarrow.parquet as pq

    try:
        plan = json.loads((out / store.PLAN_FILE).read_text(encoding="utf-8"))
        table = pq.read_table(out / RESULTS)
    except (OSError, json.JSONDecodeError, ValueError) as e:
        raise ConfigError(f"'{out}' is not a readable sweep folder: {e}") from None
    raw = (table.schema.metadata or {}).get(b"slidingmodes", b"{}")
    meta = json.loads(raw.decode("utf-8"))
    df = table.to_pandas()
    grid = plan.get("grid", {})
    swept = [*grid, *(["seed"] if plan.get("seeds") else [])]
    units = meta.get("param_units", {})
    munits = meta.get("metric_units", {})
    meanings = meta.get("metric_meanings", {})
    name = str(plan.get("scenario", "?"))
    base = out if base is None else base

    parts = [f"<h1>sweep of {escape(name)}</h1>"]
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    parts.append('<p class="sub">' + escape(" · ".join(
        [f"{len(df)} runs"] + [f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "pending")
                               if counts.get(s, 0)])) + "</p>")

    parts.append("<h2>Plan</h2>")
    rows = [[escape(k), escape(format_value(v)), escape(units.get(k, ""))] for k, v in grid.items()]
    if plan.get("seeds"):
        rows.append([escape("seed"), escape(f"0 .. {plan['seeds'] - 1}"), "1"])
    rows += [[escape(k), escape(format_value(v)) + " (fixed)", escape(units.get(k, ""))]
             for k, v in plan.get("fixed", {}).items()]
    parts.append(html_table(["parameter", "values", "unit"], rows, table_id="plan"))

    parts.append("<h2>Metrics over the finished runs</h2>")
    ok = df[df["status"] == "ok"] if len(df) else df
    mrows = []
    for m in meta.get("metric_columns", []):
        vals = [float(v) for v in ok[m].tolist() if v is not None and math.isfinite(float(v))] \
            if m in ok else []
        u = munits.get(m, "")
        cells = [si_format(f(vals), u) if vals else "undefined"
                 for f in (min, lambda v: sum(v) / len(v), max)]
        mrows.append([escape(m), *(escape(c) for c in cells), escape(f"{len(vals)}/{len(ok)}"), escape(u),
                      escape(meanings.get(m, ""))])
    parts.append(html_table(["metric", "min", "mean", "max", "defined", "unit", "meaning"], mrows,
                        table_id="metric-ranges", num_cols=(1, 2, 3, 4)))

    parts += _spread_html(out, grid)

    fig_dir = out / FIGURES
    figs = [fig_dir / figure_name(m) for m in meta.get("metric_columns", [])
            if (fig_dir / figure_name(m)).is_file()]
    parts.append(f"<h2>Figures ({len(figs)})</h2>")
    parts.append('<div class="pair">' + "".join(f"<div>{figure_html(f)}</div>" for f in figs)
                 + "</div>" if figs else "<p>No metric figures.</p>")

    parts.append("<h2>Runs</h2>")
    rrows = []
    for rec in df.to_dict("records"):
        rid = str(rec["run_id"])
        rep = store.run_dir(out, rid) / REPORT_NAME
        link = f'<a href="{relative_href(rep, base)}">{escape(rid)}</a>' if rep.is_file() else escape(rid)
        rrows.append([link, *(escape(format_value(_plain(rec.get(k)))) for k in swept),
                      escape(rec["status"]), escape(rec.get("error", ""))])
    parts.append(html_table(["run", *swept, "status", "error"], rrows, table_id="runs"))
    parts.append(f'<p>Table of every run with all parameters and metrics: '
                 f'<a href="{relative_href(out / RESULTS, base)}">{RESULTS}</a>.</p>')
    return html_page(f"sweep of {name}", "\n".join(parts))


def _spread_html(out: Path, grid: dict[str, Any]) -> list[str]:
    """The spread table (``spread.parquet``: mean, std, percentiles per grid combination)."""
    import pyarrow.parquet as pq

    try:
        sp = pq.read_table(out / store.SPREAD).to_pandas()
    except (OSError, ValueError):
        return []
    rows = []
    for rec in sp.to_dict("records"):
        u = str(rec["unit"])
        cells = [si_format(float(rec[k]), u) if math.isfinite(float(rec[k])) else "undefined"
                 for k in ("mean", "std", "p05", "median", "p95")]
        rows.append([*(escape(format_value(_plain(rec[g]))) for g in grid if g in rec),
                     escape(str(rec["metric"])), *(escape(c) for c in cells),
                     escape(str(rec["n"])), escape(u)])
    head = [*(g for g in grid), "metric", "mean", "std", "5 %", "median", "95 %", "n", "unit"]
    k = len(grid) + 1
    return ["<h2>Spread over the finished runs (spread.parquet)</h2>",
            html_table(head, rows, table_id="metric-spread", num_cols=tuple(range(k, k + 6)))]


def _plain(v: Any) -> Any:
    return v.item() if hasattr(v, "item") and callable(v.item) else v


def write_sweep_report(out: str | Path, path: str | Path | None = None) -> Path:
    """Write the sweep page (default ``out/report.html``); returns its path."""
    out = Path(out)
    target = out / REPORT_NAME if path is None else Path(path)
    atomic_write(target, render_sweep_report(out, base=target.parent))
    return target
