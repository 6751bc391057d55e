"""Real-time scheduling of this process (Linux ``SCHED_FIFO``), as libfranka enforces for its
control thread: without it a loaded machine delays the loop's wake-ups by milliseconds."""

from __future__ import annotations

import os

DEFAULT_PRIORITY = 80


def set_realtime(priority: int = DEFAULT_PRIORITY) -> str | None:
    """Run this process under ``SCHED_FIFO`` at ``priority`` (1-99); None when it worked, else
    why not (the loop then runs at normal priority)."""
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return "real-time scheduling is not available on this system"
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (OSError, ValueError) as e:
        return f"real-time scheduling refused ({e}); running at normal priority"
    return None
