"""The divergence screen of channels that are columns of one time-major state array (a loop's
``(n, n_x)`` record: x, v, u_p, h of the PZT) gives the verdict the same channels give as
arrays of their own (each screened and, when needed, looked at sample by sample)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slidingmodes.analysis.health import EXPLODED, divergence
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec

NAMES = ("x", "v", "u_p", "h")
UNITS = ("m", "m/s", "V", "m")


def _both(state: np.ndarray) -> tuple[Trajectory, Trajectory]:
    """The trajectory with the state's columns as views, and with each column copied."""
    n = state.shape[0]
    specs = {"t": ChannelSpec("s", "time"),
             **{k: ChannelSpec(u, k) for k, u in zip(NAMES, UNITS)}}
    t = np.arange(n) * 0.01
    views = Trajectory({"t": t, **{k: state[:, i] for i, k in enumerate(NAMES)}}, specs)
    copies = Trajectory({"t": t, **{k: state[:, i].copy() for i, k in enumerate(NAMES)}},
                        specs)
    assert views["v"].base is state and copies["v"].base is None
    return views, copies


def _state(n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(9)
    return np.ascontiguousarray(rng.standard_normal((n, 4)) * [1e-6, 1e-3, 50.0, 1e-7])


@pytest.mark.parametrize("case", ["sound", "nan_v", "inf_x", "huge_h", "huge_u_p",
                                  "huge_u_p_and_x", "nan_before_huge"])
def test_columns_screened_together_give_each_channels_verdict(case: str) -> None:
    warnings.simplefilter("error")  # the screens must not warn
    s = _state()
    if case == "nan_v":
        s[123, 1] = np.nan
    elif case == "inf_x":
        s[50, 0] = -np.inf
    elif case == "huge_h":  # a position beyond EXPLODED: a divergence
        s[200:, 3] = 2 * EXPLODED
    elif case == "huge_u_p":  # a voltage beyond EXPLODED is not a position: no divergence
        s[10, 2] = 5 * EXPLODED
    elif case == "huge_u_p_and_x":
        s[10, 2] = 5 * EXPLODED
        s[300:, 0] = -3 * EXPLODED
    elif case == "nan_before_huge":
        s[30, 1] = np.nan
        s[20:, 3] = 2 * EXPLODED
    views, copies = _both(s)
    want = divergence(copies)
    assert divergence(views) == want
    expected = {"sound": None, "nan_v": "'v' became non-finite", "inf_x": "'x' became non-finite",
                "huge_h": "'h' became beyond", "huge_u_p": None,
                "huge_u_p_and_x": "'x' became beyond", "nan_before_huge": "'h' became beyond"}
    if expected[case] is None:
        assert want is None
    else:
        assert want is not None and expected[case] in want
