"""Self-contained offline HTML reports of run folders.

``report.html`` is rebuilt from a run folder alone (see :mod:`slidingmodes.runs`): the parameters
with their units (changed ones marked when the scenario is known), versions, seed, the metrics
table with units and meanings, every ``*.png`` figure embedded as base64, a short reading of the
result, and links to the folder's other files (an animation ``*.mp4``/``*.gif`` is also shown
inline by its relative path). No JavaScript, no network resource.

The reading is generic (which metrics are defined, which boolean checks passed, the first values
with SI prefixes) plus, when the scenario class has a method
``reading(metrics: dict, params) -> str``, that method's text: ``metrics`` as stored in
``metrics.json`` (undefined values are ``None``), ``params`` the validated parameter model.

:func:`write_compare` puts two run folders side by side (for example the analytic and the MuJoCo
backend of one scenario): parameters that differ, metrics with their differences, readings and
figures paired by file name.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from pydantic import BaseModel

from ..core.types import jsonable
from ..errors import ConfigError, ParameterError, SlidingModesError
from .chatter import NO_CHATTER_FLAG
from .html import atomic_write, escape, figure_html, html_page, html_table, relative_href

REPORT_NAME = "report.html"
COMPARE_NAME = "compare.html"
_OWN_FILES = {"metrics.json", "run.json", REPORT_NAME, COMPARE_NAME}
_VIDEO = {".mp4", ".webm"}
_ANIMATION = _VIDEO | {".gif"}


# -- the folder ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunFolder:
    """What a report is built from: the contents of one run folder.

    Attributes:
        path: the folder. metrics: ``metrics.json`` (undefined values are None).
        info: ``run.json`` (scenario, params, param_units, metric_specs, versions, seed, ...).
        figures: the ``*.png`` files, sorted by name. files: every other file, sorted.
    """

    path: Path
    metrics: dict[str, Any]
    info: dict[str, Any]
    figures: tuple[Path, ...]
    files: tuple[Path, ...]

    @property
    def scenario(self) -> str:
        return str(self.info.get("scenario", "?"))

    @property
    def params(self) -> dict[str, Any]:
        p = self.info.get("params")
        return p if isinstance(p, dict) else {}

    @property
    def param_units(self) -> dict[str, str]:
        u = self.info.get("param_units")
        return {str(k): str(v) for k, v in u.items()} if isinstance(u, dict) else {}

    @property
    def metric_specs(self) -> dict[str, dict[str, str]]:
        s = self.info.get("metric_specs")
        return s if isinstance(s, dict) else {}

    def _spec(self, key: str) -> Any:
        """The spec of a flattened key (``a.b.c``): its own, else its top-level metric's."""
        specs = self.metric_specs
        return specs.get(key, specs.get(key.split(".", 1)[0], {}))

    def metric_unit(self, key: str) -> str:
        spec = self._spec(key)
        return str(spec.get("unit", "")) if isinstance(spec, dict) else ""

    def metric_meaning(self, key: str) -> str:
        spec = self._spec(key)
        return str(spec.get("description", "")) if isinstance(spec, dict) else ""


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot be read ({e.strerror})") from None


def load_run_folder(path: str | Path) -> RunFolder:
    """Read a run folder; :class:`ConfigError` naming the missing or broken file otherwise."""
    d = Path(path)
    if not d.is_dir():
        raise ConfigError(f"run folder '{d}' does not exist or is not a folder")
    for name in ("metrics.json", "run.json"):
        if not (d / name).is_file():
            raise ConfigError(
                f"'{d}' is not a run folder: {name} is missing (run folders are written by "
                "'slidingmodes run')"
            )
    metrics = _read_json(d / "metrics.json")
    info = _read_json(d / "run.json")
    if not isinstance(metrics, dict):
        raise ConfigError(f"{d / 'metrics.json'}: expected a JSON object of metrics")
    if not isinstance(info, dict):
        raise ConfigError(f"{d / 'run.json'}: expected a JSON object")
    entries = sorted(p for p in d.iterdir() if p.is_file() and not p.name.startswith("."))
    figures = tuple(p for p in entries if p.suffix.lower() == ".png")
    files = tuple(p for p in entries if p.suffix.lower() != ".png" and p.name not in _OWN_FILES)
    return RunFolder(d, metrics, info, figures, files)


# -- formatting ----------------------------------------------------------------------------------
_PREFIXES = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"),
             (1e-12, "p"), (1e-15, "f"))
_PREFIXABLE = {"m", "N", "s", "V", "A", "Hz", "W", "J", "Pa", "rad", "N m", "Nm", "m/s", "m/s^2",
               "N/m", "m/N", "rad/s", "N s/m", "N/s"}


def format_value(v: Any) -> str:
    """A metric or parameter value as table text (6 significant digits, long lists shortened)."""
    if v is None:
        return "undefined"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else "undefined"
    if isinstance(v, list):
        if len(v) > 8:
            return "[" + ", ".join(format_value(x) for x in v[:6]) + f", … ({len(v)} values)]"
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return json.dumps(v)
    return str(v)


def si_prefix(magnitude: float, unit: str) -> tuple[float, str]:
    """Scale and prefixed unit to show values of about ``magnitude`` in ``unit``.

    ``si_prefix(4e-10, "m") == (1e-9, "nm")``: divide values by the scale. Units that take no
    prefix (``"1"``, ``"kg"``, ``"1/s"`` ...) come back unchanged with scale 1."""
    a = abs(magnitude)
    if unit not in _PREFIXABLE or not math.isfinite(a) or a == 0.0:
        return 1.0, unit
    scale, prefix = next(((s, p) for s, p in _PREFIXES if a >= s), _PREFIXES[-1])
    return scale, prefix + unit


def si_format(v: float, unit: str) -> str:
    """``v`` in ``unit`` with an SI prefix where the unit takes one: 4.08e-10 m -> '408 pm'."""
    if not math.isfinite(v):
        return "undefined"
    scale, shown = si_prefix(v, unit)
    if shown in ("", "1"):
        return f"{v:.4g}"
    return f"{v / scale:.4g} {shown}"


def flatten(prefix: str, v: Any) -> list[tuple[str, Any]]:
    """Nested dicts as dotted keys: {"a": {"b": 1}} -> [("a.b", 1)]; other values as they are."""
    if isinstance(v, dict):
        rows: list[tuple[str, Any]] = []
        for k, x in v.items():
            rows += flatten(f"{prefix}.{k}" if prefix else str(k), x)
        return rows
    return [(prefix, v)]


def _human_size(n: int) -> str:
    size = float(n)
    for unit in ("B", "kB", "MB", "GB"):
        if size < 1024 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return f"{n} B"  # pragma: no cover


# -- the scenario (optional) and the reading ---------------------------------------------------
class ReportScenario(Protocol):
    """What a report reads from the run's scenario (a scenario object of
    :mod:`slidingmodes.scenarios`): its summary, its parameter rows and its parameter model."""

    @property
    def summary(self) -> str: ...

    def describe(self) -> list[dict[str, Any]]: ...

    def parameters(self, overrides: Mapping[str, Any] | None = None) -> BaseModel: ...


#: Finds the scenario of a run folder (or None). The report code does not know where scenarios
#: live; the caller (the CLI, :func:`slidingmodes.runs.write_run`) passes this.
ScenarioLookup = Callable[[RunFolder], ReportScenario | None]


def _scenario_of(folder: RunFolder, lookup: ScenarioLookup | None) -> ReportScenario | None:
    """The scenario object of the run, or None when it cannot be found here (report still works).

    Scenarios unknown to this installation, or whose code fails to load, give None: the report
    then has no defaults and no scenario reading, and says so (:func:`scenario_note`)."""
    if lookup is None:
        return None
    try:
        return lookup(folder)
    except Exception:  # a broken scenario module must not prevent the report
        return None


def scenario_note(folder: RunFolder, sc: ReportScenario | None) -> str:
    """One line when the run's scenario is not available here, else ''."""
    if sc is not None:
        return ""
    return (f"(scenario '{folder.scenario}' is not available in this installation: defaults and "
            "the scenario's own reading are not shown)")


def _defaults(sc: ReportScenario | None) -> dict[str, Any]:
    if sc is None:
        return {}
    return {row["name"]: jsonable(row["default"]) for row in sc.describe()}


def changed_params(folder: RunFolder, defaults: dict[str, Any]) -> list[str]:
    """Names of the parameters whose value differs from the scenario's default."""
    return [k for k, v in folder.params.items() if k in defaults and defaults[k] != v]


def generic_reading(folder: RunFolder, defaults: dict[str, Any], summary: str = "") -> list[str]:
    """Paragraphs read from the metrics and their specs alone (any scenario)."""
    out = []
    info = folder.info
    head = f"Run of scenario '{folder.scenario}'"
    if summary:
        head += f" ({summary})"
    bits = []
    if isinstance(info.get("wall_time_s"), (int, float)):
        bits.append(f"wall time {info['wall_time_s']:.3g} s")
    if info.get("seed") is not None:
        bits.append(f"seed {info['seed']}")
    if bits:
        head += ": " + ", ".join(bits)
    head += "."
    if defaults:
        ch = changed_params(folder, defaults)
        units = folder.param_units
        if ch:
            head += " Parameters changed from the defaults: " + ", ".join(
                f"{k} = {format_value(folder.params[k])}"
                + (f" {units[k]}" if units.get(k) not in (None, "", "1") else "")
                for k in ch
            ) + "."
        else:
            head += " All parameters at their defaults."
    out.append(head)

    rows = flatten("", folder.metrics)
    undefined = [k for k, v in rows if v is None]
    para = f"{len(rows)} metric values, {len(rows) - len(undefined)} defined."
    if undefined:
        para += (" Undefined in this run (no samples in the window they measure, or the event did "
                 "not occur): " + ", ".join(undefined) + ".")
    out.append(para)

    flags = [(k, v) for k, v in rows if isinstance(v, bool)]
    if flags:
        passed = [k for k, v in flags if v]
        failed = [k for k, v in flags if not v]
        out.append(f"Checks: {len(passed)} true ({', '.join(passed) or 'none'}), "
                   f"{len(failed)} false ({', '.join(failed) or 'none'}).")

    numeric = [(k, v) for k, v in rows
               if isinstance(v, (int, float)) and not isinstance(v, bool)][:4]
    if numeric:
        parts = []
        for k, v in numeric:
            meaning = folder.metric_meaning(k)
            parts.append(f"{k} = {si_format(float(v), folder.metric_unit(k))}"
                         + (f" ({meaning})" if meaning else ""))
        out.append("First values: " + "; ".join(parts) + ".")
    return out


def scenario_reading(folder: RunFolder, sc: ReportScenario | None) -> str | None:
    """The scenario's own reading (its ``reading(metrics, params)`` method), if it has one.

    A hook that cannot run (parameters no longer valid, an exception in the hook) yields a
    one-line note saying so instead of silently nothing."""
    if sc is None:
        return None
    hook = getattr(sc, "reading", None)
    if not callable(hook):
        return None
    try:
        params = sc.parameters(folder.params)
    except SlidingModesError as e:
        return f"(the scenario's reading is not available: the stored parameters do not validate: {e})"
    try:
        text = hook(dict(folder.metrics), params)
    except Exception as e:
        return f"(the scenario's reading failed: {type(e).__name__}: {e})"
    return str(text) if text is not None else None


def _paragraphs(texts: Iterable[str]) -> str:
    out = []
    for t in texts:
        for para in str(t).split("\n\n"):
            if para.strip():
                out.append(f"<p>{escape(para.strip())}</p>")
    return "\n".join(out)


def _files_html(folder: RunFolder, base: Path) -> str:
    if not folder.files:
        return "<p>No other files.</p>"
    items = []
    for f in folder.files:
        href = relative_href(f, base)
        items.append(f'<li><a href="{href}">{escape(f.name)}</a> ({_human_size(f.stat().st_size)})</li>')
    return "<ul>" + "".join(items) + "</ul>"


def _animations_html(folder: RunFolder, base: Path) -> str:
    out = []
    for f in folder.files:
        ext = f.suffix.lower()
        if ext not in _ANIMATION:
            continue
        href = relative_href(f, base)
        if ext in _VIDEO:
            media = f'<video controls preload="metadata" src="{href}"></video>'
        else:
            media = f'<img alt="{escape(f.name)}" src="{href}">'
        out.append(f'<figure>{media}<figcaption><a href="{href}">{escape(f.name)}</a> '
                   "(file of this folder)</figcaption></figure>")
    return "\n".join(out)


def _metric_rows(folder: RunFolder) -> list[list[str]]:
    return [[escape(k), escape(format_value(v)), escape(folder.metric_unit(k)),
             escape(folder.metric_meaning(k))] for k, v in flatten("", folder.metrics)]


def _actuator_table(folder: RunFolder) -> str:
    """Per actuator: at the bound, chattering index, oscillation frequency (the ``actuators``
    metric of :func:`~slidingmodes.analysis.chatter.add_actuator_health`); empty without it."""
    acts = folder.metrics.get("actuators")
    if not isinstance(acts, dict) or not acts:
        return ""
    rows = []
    for name, h in acts.items():
        h = h if isinstance(h, dict) else {}
        sat, ci, f = (h.get(k) for k in ("saturation_fraction", "chattering_index",
                                         "oscillation_frequency"))
        rows.append([escape(name),
                     escape(f"{100 * sat:.3g} %" if isinstance(sat, (int, float)) else "?"),
                     escape(f"{ci:.3g} /s" if isinstance(ci, (int, float)) else "?"),
                     escape(f"{f:.4g} Hz" if isinstance(f, (int, float)) else "?")])
    note = (f'<p class="sub">Chattering index: total variation of the command per second over its '
            f"range (a smooth stroke scores about 2 / its period, full-range chattering at f Hz "
            f"scores 2 f); the flag '{NO_CHATTER_FLAG}' joins the pass flags.</p>")
    return ('<h2 id="actuators">Actuators</h2>' + note
            + html_table(["actuator", "at the bound", "chattering index", "oscillation"], rows,
                         table_id="actuators", num_cols=(1, 2, 3)))


def _param_table(folder: RunFolder, defaults: dict[str, Any]) -> str:
    units = folder.param_units
    rows, classes = [], []
    for k, v in folder.params.items():
        d = defaults.get(k, None)
        rows.append([escape(k), escape(format_value(v)), escape(units.get(k, "")),
                     escape(format_value(d)) if k in defaults else ""])
        classes.append("changed" if k in defaults and d != v else "")
    return html_table(["parameter", "value", "unit", "default"], rows, table_id="params",
                  row_classes=classes, num_cols=(1, 3))


def _versions_table(info: dict[str, Any]) -> str:
    v = info.get("versions")
    if not isinstance(v, dict) or not v:
        return "<p>No versions recorded.</p>"
    return html_table(["package", "version"], [[escape(k), escape(x)] for k, x in v.items()],
                  table_id="versions")


# -- the single report ---------------------------------------------------------------------------
def render_report(folder: RunFolder, *, base: Path | None = None,
                  lookup: ScenarioLookup | None = None) -> str:
    """The HTML text of a run folder's report; links are relative to ``base`` (the folder).
    ``lookup`` finds the run's scenario (defaults, reading); without it the report says so."""
    base = folder.path if base is None else base
    sc = _scenario_of(folder, lookup)
    defaults = _defaults(sc)
    summary = str(getattr(sc, "summary", "")) if sc is not None else ""
    info = folder.info
    parts = [f"<h1>{escape(folder.scenario)}</h1>"]
    sub = [x for x in (summary, f"run folder {folder.path.name}",
                       f"created {info['created']}" if info.get("created") else "") if x]
    parts.append(f'<p class="sub">{escape(" · ".join(sub))}</p>')

    parts.append('<h2 id="reading">Reading</h2>')
    parts.append(_paragraphs(generic_reading(folder, defaults, summary)))
    note = scenario_note(folder, sc)
    if note:
        parts.append(f'<p class="note">{escape(note)}</p>')
    own = scenario_reading(folder, sc)
    if own:
        parts.append('<div id="scenario-reading">' + _paragraphs([own]) + "</div>")

    parts.append('<h2>Metrics</h2>')
    parts.append(html_table(["metric", "value", "unit", "meaning"], _metric_rows(folder),
                        table_id="metrics", num_cols=(1,)))
    parts.append(_actuator_table(folder))

    parts.append(f"<h2>Figures ({len(folder.figures)})</h2>")
    parts.append("\n".join(figure_html(f) for f in folder.figures) or "<p>No figures in this run "
                 "folder (runs written with --no-figures, or a sweep run without --figures).</p>")
    anim = _animations_html(folder, base)
    if anim:
        parts.append("<h2>Animations</h2>")
        parts.append(anim)

    parts.append("<h2>Parameters</h2>")
    if defaults:
        parts.append('<p class="sub">Highlighted: changed from the default.</p>')
    parts.append(_param_table(folder, defaults))

    parts.append("<h2>Run</h2>")
    run_rows = [[escape("scenario"), escape(folder.scenario)],
                [escape("seed"), escape(format_value(info.get("seed")))],
                [escape("wall time"), escape(f"{info['wall_time_s']:.3f} s"
                                     if isinstance(info.get("wall_time_s"), (int, float)) else "?")],
                [escape("created (UTC)"), escape(info.get("created", "?"))]]
    parts.append(html_table(["", ""], run_rows, table_id="run"))
    parts.append("<h3>Versions</h3>")
    parts.append(_versions_table(info))
    extra = info.get("extra")
    if isinstance(extra, dict) and extra:
        parts.append("<details><summary>extra (run.json)</summary><pre>"
                     + escape(json.dumps(extra, indent=2)) + "</pre></details>")

    parts.append("<h2>Files</h2>")
    parts.append(_files_html(folder, base))
    return html_page(f"{folder.scenario}: {folder.path.name}", "\n".join(parts))


def write_report(run_dir: str | Path, out: str | Path | None = None, *,
                 lookup: ScenarioLookup | None = None) -> Path:
    """Write ``report.html`` of a run folder (or to ``out``); returns its path. ``lookup``: as
    in :func:`render_report`."""
    folder = load_run_folder(run_dir)
    path = folder.path / REPORT_NAME if out is None else Path(out)
    text = render_report(folder, base=path.parent, lookup=lookup)
    atomic_write(path, text)
    return path


# -- two folders side by side --------------------------------------------------------------------
def _difference(a: Any, b: Any) -> tuple[str, str]:
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))
    if not numeric:
        return ("", "") if a == b else ("differs", "")
    fa, fb = float(a), float(b)
    rel = f"{(fb - fa) / abs(fa):+.3g}" if fa != 0 else ""
    return f"{fb - fa:+.6g}", rel


def render_compare(a: RunFolder, b: RunFolder, labels: tuple[str, str], *, base: Path,
                   lookup: ScenarioLookup | None = None) -> str:
    """HTML putting two run folders side by side; links relative to ``base``; ``lookup`` as in
    :func:`render_report`."""
    la, lb = labels
    sc_a, sc_b = _scenario_of(a, lookup), _scenario_of(b, lookup)
    parts = [f"<h1>{escape(la)} vs {escape(lb)}</h1>"]
    parts.append('<p class="sub">' + escape(f"{la}: {a.scenario} ({a.path.name}) · "
                                        f"{lb}: {b.scenario} ({b.path.name})") + "</p>")
    links = []
    for lab, f in ((la, a), (lb, b)):
        rep = f.path / REPORT_NAME
        if rep.is_file():
            links.append(f'<a href="{relative_href(rep, base)}">report of {escape(lab)}</a>')
    if links:
        parts.append("<p>" + " · ".join(links) + "</p>")

    parts.append("<h2>Readings</h2>")
    cols = []
    for lab, f, sc in ((la, a, sc_a), (lb, b, sc_b)):
        texts = generic_reading(f, _defaults(sc), str(getattr(sc, "summary", "")) if sc else "")
        own = scenario_reading(f, sc)
        extra = [x for x in (scenario_note(f, sc), own) if x]
        cols.append(f"<div><h3>{escape(lab)}</h3>" + _paragraphs([*texts, *extra]) + "</div>")
    parts.append('<div class="pair">' + "".join(cols) + "</div>")

    parts.append("<h2>Metrics</h2>")
    ma, mb = dict(flatten("", a.metrics)), dict(flatten("", b.metrics))
    keys = list(ma) + [k for k in mb if k not in ma]
    rows = []
    for k in keys:
        va, vb = ma.get(k), mb.get(k)
        diff, rel = _difference(va, vb)
        unit = a.metric_unit(k) or b.metric_unit(k)
        meaning = a.metric_meaning(k) or b.metric_meaning(k)
        rows.append([escape(k), escape(format_value(va) if k in ma else "—"),
                     escape(format_value(vb) if k in mb else "—"), escape(diff), escape(rel), escape(unit),
                     escape(meaning)])
    parts.append(html_table(["metric", la, lb, f"{lb} − {la}", "relative", "unit", "meaning"], rows,
                        table_id="metrics", num_cols=(1, 2, 3, 4)))

    parts.append("<h2>Parameters that differ</h2>")
    pa, pb = a.params, b.params
    units = {**b.param_units, **a.param_units}
    pkeys = list(pa) + [k for k in pb if k not in pa]
    differ = [k for k in pkeys if pa.get(k, "—") != pb.get(k, "—")]
    same = [k for k in pkeys if k not in differ]
    if differ:
        parts.append(html_table(["parameter", la, lb, "unit"],
                            [[escape(k), escape(format_value(pa.get(k, "—"))),
                              escape(format_value(pb.get(k, "—"))), escape(units.get(k, ""))]
                             for k in differ], table_id="params-differ", num_cols=(1, 2)))
    else:
        parts.append("<p>None: both runs have the same parameters.</p>")
    if same:
        parts.append(f"<details><summary>{len(same)} equal parameters</summary>"
                     + html_table(["parameter", "value", "unit"],
                              [[escape(k), escape(format_value(pa[k])), escape(units.get(k, ""))]
                               for k in same], num_cols=(1,)) + "</details>")

    parts.append("<h2>Figures</h2>")
    names = sorted({f.name for f in a.figures} | {f.name for f in b.figures})
    by_a = {f.name: f for f in a.figures}
    by_b = {f.name: f for f in b.figures}
    if not names:
        parts.append("<p>No figures in either folder.</p>")
    parts.append(f'<div class="pair"><h3>{escape(la)}</h3><h3>{escape(lb)}</h3></div>' if names else "")
    for n in names:
        cells = [(figure_html(by[n]) if n in by else f'<p class="note">no {escape(n)} here</p>')
                 for by in (by_a, by_b)]
        parts.append('<div class="pair">' + "".join(f"<div>{c}</div>" for c in cells) + "</div>")
    anims = [_animations_html(a, base), _animations_html(b, base)]
    if any(anims):
        parts.append("<h2>Animations</h2>")
        parts.append('<div class="pair">' + "".join(f"<div>{x}</div>" for x in anims) + "</div>")

    parts.append("<h2>Versions</h2>")
    parts.append('<div class="pair">' + "".join(
        f"<div><h3>{escape(lab)}</h3>{_versions_table(f.info)}</div>" for lab, f in ((la, a), (lb, b)))
        + "</div>")
    parts.append("<h2>Files</h2>")
    parts.append('<div class="pair">' + "".join(
        f"<div><h3>{escape(lab)}</h3>{_files_html(f, base)}</div>" for lab, f in ((la, a), (lb, b)))
        + "</div>")
    return html_page(f"{la} vs {lb}", "\n".join(parts))


def write_compare(run_dir: str | Path, other_dir: str | Path, out: str | Path | None = None, *,
                  labels: tuple[str, str] | None = None,
                  lookup: ScenarioLookup | None = None) -> Path:
    """Write the side-by-side page of two run folders (default ``run_dir/compare.html``).

    Args:
        run_dir, other_dir: the two run folders (left, right).
        out: the HTML file to write. labels: column titles (default: the folder names).
        lookup: finds each run's scenario (as in :func:`render_report`).
    """
    a, b = load_run_folder(run_dir), load_run_folder(other_dir)
    if labels is None:
        labels = (a.path.name, b.path.name)
        if labels[0] == labels[1]:
            labels = (f"A: {labels[0]}", f"B: {labels[1]}")
    elif len(labels) != 2 or not all(str(x).strip() for x in labels):
        raise ParameterError("labels", labels, "two non-empty labels, e.g. 'analytic,mujoco'")
    path = a.path / COMPARE_NAME if out is None else Path(out)
    atomic_write(path, render_compare(a, b, (str(labels[0]), str(labels[1])), base=path.parent,
                                      lookup=lookup))
    return path
