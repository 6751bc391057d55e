"""Run-folder reports: content against the folder's own files, rebuild, compare, bad input.

The run folders come from real (shortened) runs of pzt-force-limit through the CLI. The checks
compare the HTML with the JSON and PNG files it is built from (parsed independently here), not
with the report code's own helpers.
"""

from __future__ import annotations

import base64
import json
import shutil
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.analysis.report import si_format, si_prefix
from slidingmodes.cli import main

# the load cell appears at the reference's trough (clear of the stack), x_r = 20 + cos(20 t) um
# 40 times the paper's reference speed: the manifold's slope C 10 times the paper's keeps the lag
# x_r'/C (29 nm at C = 800) inside the free-motion flag's 5 nm (2.9 nm)
SHORT = ["--set", "duration=0.4", "--set", "x_r_omega=20", "--set", "C=8000", "--set", "contact_time=0.157",
         "--quiet"]


class PageParser(HTMLParser):
    """Tables (by id: rows of cell texts), images (src) and links (href) of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.images: list[str] = []
        self.links: list[str] = []
        self.videos: list[str] = []
        self._table: str | None = None
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self._n = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table":
            self._n += 1
            self._table = a.get("id") or f"table{self._n}"
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(a.get("src") or "")
        elif tag == "video":
            self.videos.append(a.get("src") or "")
        elif tag == "a":
            self.links.append(a.get("href") or "")

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None and self._table is not None:
            self.tables[self._table].append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> PageParser:
    p = PageParser()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def flat(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(flat(v, key))
        else:
            out[key] = v
    return out


def cell_value(text: str) -> float | None:
    """A metrics-table cell back to a number (None for 'undefined')."""
    if text == "undefined":
        return None
    if text in ("true", "false"):
        return float(text == "true")
    return float(text)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("report-runs")
    out = {}
    for label, fr in (("limited", "11.5"), ("free", "22.5")):
        d = base / label
        assert main(["run", "pzt-force-limit", "--set", f"F_r={fr}", *SHORT, "--out", str(d)]) == 0
        out[label] = d
    return out


def test_run_writes_report_with_metrics_params_and_embedded_figures(runs: dict[str, Path]) -> None:
    d = runs["limited"]
    page = parse(d / "report.html")
    metrics = flat(json.loads((d / "metrics.json").read_text()))
    info = json.loads((d / "run.json").read_text())

    rows = page.tables["metrics"]
    assert rows[0] == ["metric", "value", "unit", "meaning"]
    body = {r[0]: r for r in rows[1:]}
    assert list(body) == list(metrics)
    for key, v in metrics.items():
        shown = cell_value(body[key][1])
        if v is None:
            assert shown is None, key
        else:
            assert_allclose(shown, float(v), rtol=1e-5, atol=0.0, err_msg=key)  # 6 digits shown
        assert body[key][2] == info["metric_specs"][key]["unit"]
        assert body[key][3] == info["metric_specs"][key]["description"]

    prow = {r[0]: r for r in page.tables["params"][1:]}
    assert set(prow) == set(info["params"])
    assert prow["F_r"][2] == "N" and float(prow["F_r"][1]) == 11.5
    assert float(prow["duration"][1]) == 0.4 and float(prow["duration"][3]) == pytest.approx(10 * np.pi)
    versions = {r[0]: r[1] for r in page.tables["versions"][1:]}
    assert versions == info["versions"]
    run_rows = {r[0]: r[1] for r in page.tables["run"][1:]}
    assert run_rows["seed"] == str(info["seed"])

    pngs = sorted(d.glob("*.png"))
    assert pngs, "the run wrote no figure"
    data_imgs = [s for s in page.images if s.startswith("data:image/png;base64,")]
    assert len(data_imgs) == len(pngs)
    for src, png in zip(data_imgs, pngs):  # embedded bytes are exactly the figure files
        assert base64.b64decode(src.split(",", 1)[1]) == png.read_bytes()
    assert not any(s.startswith(("http:", "https:")) for s in page.images + page.links)
    text = (d / "report.html").read_text()
    assert "<script" not in text and "Parameters changed from the defaults" in text


def test_report_command_rebuilds_from_folder_alone(runs: dict[str, Path], tmp_path: Path) -> None:
    src = runs["free"]
    d = tmp_path / "copy"
    d.mkdir()
    for f in ["metrics.json", "run.json", *[p.name for p in src.glob("*.png")]]:
        shutil.copy(src / f, d / f)
    (d / "anim.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")  # stand-in for an animation
    (d / "frames.gif").write_bytes(b"GIF89a")
    assert main(["report", str(d)]) == 0
    page = parse(d / "report.html")
    ref = parse(src / "report.html")
    assert page.tables["metrics"] == ref.tables["metrics"]
    assert [s for s in page.images if s.startswith("data:")] == \
        [s for s in ref.images if s.startswith("data:")]
    assert "anim.mp4" in page.links and "frames.gif" in page.links
    assert page.videos == ["anim.mp4"] and "frames.gif" in page.images


def test_compare_puts_two_runs_side_by_side(runs: dict[str, Path], tmp_path: Path) -> None:
    a, b = runs["limited"], runs["free"]
    out = tmp_path / "cmp.html"
    assert main(["report", str(a), "--compare", str(b), "--out", str(out),
                 "--labels", "F_r 11.5,F_r 22.5"]) == 0
    page = parse(out)
    head, *rows = page.tables["metrics"]
    assert head[:4] == ["metric", "F_r 11.5", "F_r 22.5", "F_r 22.5 − F_r 11.5"]
    ma, mb = flat(json.loads((a / "metrics.json").read_text())), \
        flat(json.loads((b / "metrics.json").read_text()))
    for r in rows:
        va, vb = ma.get(r[0]), mb.get(r[0])  # a flag may exist in one run only
        if (isinstance(va, (int, float)) and isinstance(vb, (int, float))
                and not isinstance(va, bool) and not isinstance(vb, bool)):  # flags: no difference
            assert_allclose(float(r[3]), float(vb) - float(va), rtol=1e-5, atol=1e-12,
                            err_msg=r[0])
    differ = {r[0]: r for r in page.tables["params-differ"][1:]}
    assert set(differ) == {"F_r"}
    assert float(differ["F_r"][1]) == 11.5 and float(differ["F_r"][2]) == 22.5
    n_png = len(list(a.glob("*.png"))) + len(list(b.glob("*.png")))
    assert len([s for s in page.images if s.startswith("data:image/png")]) == n_png
    # default output: compare.html inside the first folder
    assert main(["report", str(a), "--compare", str(b)]) == 0
    assert (a / "compare.html").is_file()


def test_scenario_reading_hook_is_used(runs: dict[str, Path], tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from slidingmodes.experiment.files import ExperimentScenario

    seen: dict[str, Any] = {}

    def reading(self: Any, metrics: dict[str, Any], params: Any) -> str:
        seen["metrics"], seen["F_r"] = metrics, params.F_r
        return f"Force held at {params.F_r} N with RMS error {metrics['rms_force_error_limited']:.3g} N."

    monkeypatch.setattr(ExperimentScenario, "reading", reading, raising=False)
    out = tmp_path / "r.html"
    assert main(["report", str(runs["limited"]), "--out", str(out)]) == 0
    text = out.read_text()
    m = json.loads((runs["limited"] / "metrics.json").read_text())
    assert seen["metrics"] == m and seen["F_r"] == 11.5
    assert f"Force held at 11.5 N with RMS error {m['rms_force_error_limited']:.3g} N." in text

    def broken(self: Any, metrics: dict[str, Any], params: Any) -> str:
        raise KeyError("no_such_metric")

    monkeypatch.setattr(ExperimentScenario, "reading", broken, raising=False)
    assert main(["report", str(runs["limited"]), "--out", str(out)]) == 2  # exists: refused
    assert main(["report", str(runs["limited"]), "--out", str(out), "--overwrite"]) == 0
    assert "the scenario&#x27;s reading failed: KeyError" in out.read_text()


def test_report_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err
    d = tmp_path / "empty"
    d.mkdir()
    assert main(["report", str(d)]) == 2
    assert "metrics.json is missing" in capsys.readouterr().err
    (d / "metrics.json").write_text('{"a": 1,\n "b": }')
    (d / "run.json").write_text("{}")
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err
    assert "metrics.json: invalid JSON at line 2" in err and "Traceback" not in err
    (d / "metrics.json").write_text('{"a": 1}')
    assert main(["report", str(d), "--labels", "x,y"]) == 2
    assert "--compare" in capsys.readouterr().err
    assert main(["report", str(d), "--compare", str(d), "--labels", "only-one"]) == 2
    assert "two names" in capsys.readouterr().err
    (d / "broken.png").write_bytes(b"not a png")
    assert main(["report", str(d)]) == 0  # minimal folder: still a report, the bad image named
    assert "broken.png: not a PNG image" in (d / "report.html").read_text()


def test_report_of_a_scenario_unknown_here(runs: dict[str, Path], tmp_path: Path) -> None:
    d = tmp_path / "foreign"
    shutil.copytree(runs["free"], d)
    info = json.loads((d / "run.json").read_text())
    info["scenario"] = "made-elsewhere"
    (d / "run.json").write_text(json.dumps(info))
    assert main(["report", str(d)]) == 0
    page = parse(d / "report.html")
    text = (d / "report.html").read_text()
    assert "scenario &#x27;made-elsewhere&#x27; is not available in this installation" in text
    assert all(r[3] == "" for r in page.tables["params"][1:])  # no defaults known
    assert len(page.tables["metrics"]) == len(flat(json.loads((d / "metrics.json").read_text()))) + 1


def test_si_prefixes() -> None:
    assert si_format(4.079e-10, "m") == "407.9 pm"
    assert si_format(-0.55e-6, "m") == "-550 nm"
    assert si_format(17.0, "N") == "17 N"
    assert si_format(1e7, "N/m") == "10 MN/m"
    assert si_format(3.0, "1") == "3"
    assert si_format(2500.0, "1/s") == "2500 1/s"  # no prefix on a reciprocal unit
    assert si_format(float("nan"), "m") == "undefined"
    assert si_prefix(2e-5, "m") == (1e-6, "µm")
    assert si_prefix(0.0, "m") == (1.0, "m")
