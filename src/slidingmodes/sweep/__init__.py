"""Sweeps and Monte Carlo studies: every combination of a parameter grid, run on Dask.

``slidingmodes sweep`` is a thin layer over :func:`run_sweep`. Dask is imported only when a sweep
runs, so the core imports without it.
"""

from .resolve import resolve_scenario

__all__ = ["resolve_scenario"]
