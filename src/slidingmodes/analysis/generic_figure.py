"""The figure of an experiment without a preset: sliding variables, errors and commands."""

from __future__ import annotations

from pathlib import Path

from ..core.results import RunResult
from .figures import decimate, pyplot, save


def generic_figure(result: RunResult, outdir: Path) -> list[Path]:
    """Three panels against time: every sigma_* channel, every e_* channel, every command."""
    plt = pyplot()
    tr = result.trajectory
    s = decimate(tr.n)
    t = tr["t"][s]
    groups = [
        ("sliding variables", [k for k in tr if k.startswith("sigma_")]),
        ("errors (measured)", [k for k in tr if k.startswith("e_")]),
        ("applied generalized forces", [k for k in tr if k.startswith("tau_") or k == "f"]),
    ]
    groups = [(title, keys) for title, keys in groups if keys]
    if not groups:
        return []
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 2.6 * len(groups)), sharex=True,
                             squeeze=False)
    for ax, (title, keys) in zip(axes[:, 0], groups):
        for k in keys[:12]:
            unit = tr.specs[k].unit if k in tr.specs else ""
            ax.plot(t, tr[k][s], lw=1, label=f"{k} [{unit}]" if unit else k)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(result.scenario)
    fig.tight_layout()
    return [save(fig, outdir / "experiment.png")]
