"""The figure helpers' warm-up thread and single-draw save (analysis/figures.py), and the run
command's malloc settings (cli/common.py): what each promises, checked against matplotlib's own
output and the kernel's page-fault count. No timings."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from slidingmodes.analysis import figures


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


_FAULTS = """
import resource, sys
import numpy as np
from slidingmodes.cli.common import keep_freed_memory
ok = keep_freed_memory() if sys.argv[1] == "1" else None
def rounds():  # six 8 MiB temporaries alive at once, then all freed, as a run's metrics do
    xs = [np.ones(2**20) for _ in range(6)]
    del xs
rounds()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    rounds()
print(ok, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


def _faults(keep: bool, **env: str) -> tuple[str, int]:
    import os
    import subprocess

    full = {k: v for k, v in os.environ.items()
            if k not in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")}
    full.update(env, NUMPY_MADVISE_HUGEPAGE="0")
    out = subprocess.run([sys.executable, "-c", _FAULTS, "1" if keep else "0"], env=full,
                         capture_output=True, text=True, check=True).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_memory_reuses_freed_pages_unless_the_user_chose() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).mallopt  # noqa: B018
    except AttributeError:
        pytest.skip("no mallopt (not glibc)")
    _, default = _faults(False)
    ok, kept = _faults(True)
    assert ok == "True"
    assert default > 10_000  # glibc's own thresholds: the freed blocks faulted in again
    assert kept < default / 10  # the same pages reused
    ok, chosen = _faults(True, MALLOC_TRIM_THRESHOLD_="131072")
    assert ok == "False"  # the user's setting wins: nothing set, the blocks given back
    assert chosen > 10 * max(kept, 1)
