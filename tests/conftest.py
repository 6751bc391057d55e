"""Shared fixtures: seeded random generators and named tolerances."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

#: tolerances for algebraic identities and for integrated trajectories
RTOL_ALGEBRA = 1e-10
RTOL_TRAJ = 1e-6


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
