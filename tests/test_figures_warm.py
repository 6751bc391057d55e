"""The figure helpers' warm-up thread and single-draw save (analysis/figures.py), and the run
command's malloc settings (cli/common.py): what each promises, checked against matplotlib's own
output and the process's own state. No timings."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from slidingmodes.analysis import figures
from slidingmodes.cli import common


@pytest.fixture(autouse=True)
def _no_warm_left(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(figures, "_warming", None)


def test_pyplot_waits_for_a_warm_up_still_running(monkeypatch: pytest.MonkeyPatch) -> None:
    release = threading.Event()
    order: list[str] = []

    def slow_warm() -> None:
        release.wait()
        order.append("warm-up done")

    monkeypatch.setattr(figures, "_warm", slow_warm)
    figures.warm_in_background()

    def draw() -> None:
        figures.pyplot()
        order.append("pyplot returned")

    user = threading.Thread(target=draw)
    user.start()
    user.join(0.2)  # without the wait, pyplot returns now, before the warm-up is released
    release.set()
    user.join()
    assert order == ["warm-up done", "pyplot returned"]


def test_pyplot_in_the_warm_up_thread_itself_does_not_wait_for_itself() -> None:
    wait = figures.warm_in_background()  # the real warm-up, which calls pyplot() itself
    wait()
    assert figures._warming is not None and not figures._warming.is_alive()
    assert "matplotlib.pyplot" in sys.modules


def test_the_warm_up_imports_first_what_the_caller_names_and_survives_failures(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "warm_probe_mod.py").write_text("IMPORTED_BY = __import__('threading')"
                                                ".current_thread().name\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "warm_probe_mod", raising=False)
    seen: list[bool] = []

    def warm() -> None:  # the matplotlib part runs after the imports, and after a failed one
        seen.append("warm_probe_mod" in sys.modules)
        raise RuntimeError("a warm-up failure is left for the real figure to report")

    monkeypatch.setattr(figures, "_warm", warm)
    figures.warm_in_background(imports=("no_such_module_for_the_warm_up", "warm_probe_mod"))()
    assert seen == [True]
    assert sys.modules["warm_probe_mod"].IMPORTED_BY == "slidingmodes-figures-warm"


def _laid_out_figure():  # type: ignore[no-untyped-def]
    plt = figures.pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5, 4), sharex=True)
    t = np.linspace(0.0, 1.0, 500)
    a1.plot(t, np.sin(7 * t), label="$x_r$")
    a1.set_title("$F_r$ = 0.5 N")
    a1.legend(loc="upper right", fontsize=8)
    a2.plot(t, np.cos(5 * t), "tab:red")
    a2.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def test_a_laid_out_figure_is_drawn_once_and_its_png_is_matplotlibs(tmp_path: Path) -> None:
    from PIL import Image

    ref = _laid_out_figure()
    ref.savefig(tmp_path / "ref.png", dpi=110)  # matplotlib's own: the placeholder engine kept
    figures.pyplot().close(ref)

    fig = _laid_out_figure()
    draws: list[int] = []
    original = type(fig).draw

    def counting(self, renderer):  # type: ignore[no-untyped-def]
        draws.append(1)
        return original(self, renderer)

    fig.draw = counting.__get__(fig)  # type: ignore[method-assign]
    figures.save(fig, tmp_path / "ours.png", tight=False)
    assert len(draws) == 1
    a = np.asarray(Image.open(tmp_path / "ref.png"))
    b = np.asarray(Image.open(tmp_path / "ours.png"))
    assert a.shape == b.shape and np.array_equal(a, b)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_memory_sets_glibcs_thresholds_unless_the_user_did(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import ctypes

    try:
        ctypes.CDLL(None).mallopt  # noqa: B018
    except AttributeError:
        pytest.skip("no mallopt (not glibc)")
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert common.keep_freed_memory() is False
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_")
    for v in ("MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES"):
        monkeypatch.delenv(v, raising=False)
    assert common.keep_freed_memory() is True  # glibc accepted both values
