"""Transitional re-export for the compiled 1-DOF loop (``sim/fastloop.py``), which helper "engine"
moves: the trajectory is :mod:`slidingmodes.core.trajectory`. Delete this module when nothing
imports it any more (``tests/test_architecture.py`` fails then, to say so)."""

from ..core.trajectory import Trajectory

__all__ = ["Trajectory"]
