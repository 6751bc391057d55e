"""Figure helpers (matplotlib, Agg backend, PNG)."""

from __future__ import annotations

import contextlib
import importlib
import io
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.types import FloatArray

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


#: the warm-up thread of :func:`warm_in_background` while it may still run (None: none started)
_warming: threading.Thread | None = None


def pyplot() -> ModuleType:
    """matplotlib.pyplot with the non-interactive Agg backend.

    Called from another thread than a warm-up of :func:`warm_in_background` still running, it
    waits for that first: the figure is drawn with the warm-up done, not beside it (matplotlib
    is not thread-safe)."""
    warming = _warming
    if warming is not None and warming is not threading.current_thread():
        warming.join()
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _warm() -> None:
    """Import pyplot (Agg) and write a small text with math as a throwaway PNG (in memory): the
    math-text parser (its grammar takes ~0.3 s to build), the Agg renderer and the PNG writer
    (Pillow's plugins, imported at its first save) are then ready for the first real figure of
    the process. (The fonts themselves are not: matplotlib keeps them per thread.)"""
    pyplot()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1), dpi=50)
    fig.text(0.5, 0.5, "$x_r$ F")
    FigureCanvasAgg(fig).print_png(io.BytesIO())


def warm_in_background(imports: Sequence[str] = ()) -> Callable[[], None]:
    """In a thread, while the caller simulates (the compiled loops and the FFTs run without the
    GIL, on the second core): import the modules ``imports`` (what the caller needs after the
    simulation, before the figures: its first use then finds them loaded), then :func:`_warm`.
    Returns the function that waits for it; :func:`pyplot` waits for it too. A failure there is
    left for the real use to report."""
    global _warming

    def run() -> None:
        for name in imports:
            with contextlib.suppress(Exception):
                importlib.import_module(name)
        with contextlib.suppress(Exception):
            _warm()

    th = threading.Thread(target=run, name="slidingmodes-figures-warm", daemon=True)
    _warming = th
    th.start()
    return th.join


def decimate(n: int, max_points: int = 20000) -> slice:
    """A slice that keeps at most ``max_points`` evenly spaced samples of ``n``."""
    step = max(1, n // max_points)
    return slice(None, None, step)


def shade(ax: Axes, t: FloatArray, mask: NDArray[np.bool_], *, color: str = "tab:orange",
          alpha: float = 0.15, label: str | None = None) -> None:
    """Shade the time intervals where ``mask`` holds."""
    from .metrics import segments

    first = True
    for a, b in segments(mask):
        ax.axvspan(t[a], t[min(b, t.size - 1)], color=color, alpha=alpha, lw=0,
                   label=label if first else None)
        first = False


def save(fig: Figure, path: Path, *, tight: bool = True) -> Path:
    """Write ``fig`` as a PNG to ``path`` and close it; returns ``path``.

    ``tight``: crop the PNG to what is drawn (``bbox_inches="tight"``, which draws the figure
    twice); a figure already laid out by ``fig.tight_layout()`` passes False and is drawn once.
    (``tight_layout`` leaves the figure a placeholder layout engine, which lays out nothing but
    for which ``savefig`` would first draw the whole figure without rendering -- the text and
    ticks laid out a second time, ~0.04 s of CPU for pzt-force-limit's two-axes figure
    (docs/performance.md): it is removed here.)"""
    if not tight:
        _drop_placeholder_layout(fig)
    fig.savefig(path, dpi=110, bbox_inches="tight" if tight else None)
    pyplot().close(fig)
    return path


def _drop_placeholder_layout(fig: Figure) -> None:
    """Remove the placeholder layout engine ``fig.tight_layout()`` leaves (it lays out nothing),
    unless the rc settings would put a real engine in its place."""
    import matplotlib
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    rc = matplotlib.rcParams
    if (isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine)
            and not rc["figure.autolayout"] and not rc["figure.constrained_layout.use"]):
        fig.set_layout_engine(None)
