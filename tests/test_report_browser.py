"""The report in a real headless browser (Debian's chromium): figures render, metrics are there.

The screenshot is searched for the figure file's own pixels (the figure is shown at its natural
size), and the region found must hold many distinct colours; a copy of the report with the
image data broken is the control that the check fails on a blank image. ``--dump-dom`` gives the
page as the browser parsed it: its metrics table must have one row per metric of metrics.json.

chromium missing: the test installs it with apt-get when it can (root, apt-get present) and is
skipped, with the reason, only when that fails. ``.ci/run`` installs it beforehand.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg

from slidingmodes.cli import main
from test_report import SHORT, flat, parse

BROWSER_TIMEOUT = 120  # [s] per chromium invocation
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
         "--force-device-scale-factor=1"]


def _find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None


@pytest.fixture(scope="session")
def chromium() -> str:
    path = _find_chromium()
    if path is None and shutil.which("apt-get") and hasattr(os, "geteuid") and os.geteuid() == 0:
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        log = subprocess.run("apt-get update -qq && apt-get install -y -qq chromium", shell=True,
                             capture_output=True, text=True, env=env, timeout=900)
        path = _find_chromium()
        if path is None:
            pytest.skip("chromium is not installed and apt-get could not install it: "
                        + (log.stderr or log.stdout)[-300:])
    if path is None:
        pytest.skip("chromium is not installed and cannot be installed here (needs root and "
                    "apt-get): apt-get install -y chromium")
    return path


def _browser(chromium: str, url: str, *extra: str) -> subprocess.CompletedProcess[str]:
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        return subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}", *extra, url],
                              capture_output=True, text=True, timeout=BROWSER_TIMEOUT)


def _rgb255(path: Path) -> np.ndarray:
    a = mpimg.imread(str(path))
    if a.dtype != np.uint8:
        a = np.round(a * 255.0)
    return np.asarray(a[..., :3], dtype=np.int16)


def find_figure(shot: np.ndarray, fig: np.ndarray) -> tuple[int, int] | None:
    """Top-left corner where the screenshot shows the figure's pixels, or None.

    Candidates are the screenshot pixels with the colour of the figure's most saturated pixel;
    a candidate matches when 99 % of the figure's pixels are within 8/255 of the screenshot's."""
    h, w = fig.shape[:2]
    sat = fig.max(axis=2) - fig.min(axis=2)
    fy, fx = np.unravel_index(int(np.argmax(sat)), sat.shape)
    colour = fig[fy, fx]
    ys, xs = np.nonzero(np.all(np.abs(shot - colour) <= 2, axis=2))
    for sy, sx in list(zip(ys, xs))[:3000]:
        y0, x0 = int(sy - fy), int(sx - fx)
        if y0 < 0 or x0 < 0 or y0 + h > shot.shape[0] or x0 + w > shot.shape[1]:
            continue
        region = shot[y0:y0 + h, x0:x0 + w]
        if np.mean(np.all(np.abs(region - fig) <= 8, axis=2)) > 0.99:
            return y0, x0
    return None


def distinct_colours(a: np.ndarray) -> int:
    flat_rgb = (a[..., 0].astype(np.int64) << 16) | (a[..., 1].astype(np.int64) << 8) | a[..., 2]
    return int(np.unique(flat_rgb).size)


def test_report_renders_in_headless_chromium(chromium: str, tmp_path: Path) -> None:
    d = tmp_path / "run"
    assert main(["run", "pzt-force-limit", "--set", "F_r=11.5", *SHORT, "--out", str(d)]) == 0
    report = d / "report.html"
    pngs = sorted(d.glob("*.png"))
    assert pngs
    figs = [_rgb255(p) for p in pngs]
    width = max(1200, max(f.shape[1] for f in figs) + 200)
    height = 900 + sum(f.shape[0] + 60 for f in figs) + 1500

    def screenshot(page: Path, name: str) -> np.ndarray:
        shot_path = tmp_path / name
        res = _browser(chromium, page.resolve().as_uri(), f"--window-size={width},{height}",
                       f"--screenshot={shot_path}")
        assert shot_path.is_file(), f"chromium wrote no screenshot: {res.stderr[-500:]}"
        return _rgb255(shot_path)

    shot = screenshot(report, "shot.png")
    for png, fig in zip(pngs, figs):
        at = find_figure(shot, fig)
        assert at is not None, f"{png.name} not found rendered in the screenshot"
        y0, x0 = at
        region = shot[y0:y0 + fig.shape[0], x0:x0 + fig.shape[1]]
        assert distinct_colours(region) > 100, f"{png.name}: region nearly blank"

    # control: the same page with the image data broken must fail the same check
    broken = d / "broken.html"
    broken.write_text(report.read_text().replace("data:image/png;base64,iVBOR",
                                                 "data:image/png;base64,AAAA"))
    shot_b = screenshot(broken, "broken.png")
    assert all(find_figure(shot_b, fig) is None for fig in figs)

    # the DOM as the browser built it: one metrics row per metric, with its unit
    res = _browser(chromium, report.resolve().as_uri(), "--dump-dom")
    assert res.returncode == 0, res.stderr[-500:]
    dom = tmp_path / "dom.html"
    dom.write_text(res.stdout)
    page = parse(dom)
    metrics = flat(json.loads((d / "metrics.json").read_text()))
    specs = json.loads((d / "run.json").read_text())["metric_specs"]
    rows = {r[0]: r for r in page.tables["metrics"][1:]}
    assert list(rows) == list(metrics)
    assert all(rows[k][2] == specs[k]["unit"] for k in metrics)
