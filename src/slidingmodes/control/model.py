"""Transitional re-export for the compiled 1-DOF loop (``sim/fastloop.py``), which helper "engine"
moves: the nominal models are :mod:`slidingmodes.plants.models`, their contract
:mod:`slidingmodes.core.model`. Delete this module when nothing imports it any more
(``tests/test_architecture.py`` fails then, to say so)."""

from ..plants.models import ConstantInertiaModel, LinearForce

__all__ = ["ConstantInertiaModel", "LinearForce"]
