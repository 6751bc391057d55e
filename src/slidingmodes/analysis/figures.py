"""Figure helpers (matplotlib, Agg backend, PNG)."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.types import FloatArray

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def pyplot() -> ModuleType:
    """matplotlib.pyplot with the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _warm() -> None:
    """Import pyplot (Agg) and draw a small text with math into a throwaway figure: the fonts,
    the math-text parser (its grammar takes ~0.3 s to build) and the Agg renderer are then ready
    for the first real figure of the process."""
    pyplot()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1), dpi=50)
    fig.text(0.5, 0.5, "$x_r$ F")
    FigureCanvasAgg(fig).draw()


def warm_in_background() -> Callable[[], None]:
    """Start :func:`_warm` in a thread, while the caller simulates (the compiled loops and the
    FFTs run without the GIL, on the second core); returns the function that waits for it. A
    failure there is left for the real figure to report."""
    def run() -> None:
        with contextlib.suppress(Exception):
            _warm()

    th = threading.Thread(target=run, name="slidingmodes-figures-warm", daemon=True)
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
    twice); a figure already laid out by ``fig.tight_layout()`` passes False and is drawn once."""
    fig.savefig(path, dpi=110, bbox_inches="tight" if tight else None)
    pyplot().close(fig)
    return path
