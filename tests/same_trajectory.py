"""The comparison the engine's tests make between a compiled run and its reference: the same
channels, specs and metadata, NaN where the reference has NaN, and every channel within ``rtol``
of the reference, with an absolute floor ``atol(key, scale)`` (``scale``: the channel's largest
finite magnitude)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def assert_same_trajectory(comp, ref, rtol: float,
                           atol: Callable[[str, float], float]) -> None:
    assert list(comp) == list(ref)
    assert comp.specs == ref.specs
    assert comp.meta == ref.meta
    for key in ref:
        a, r = np.asarray(comp[key], dtype=float), np.asarray(ref[key], dtype=float)
        assert a.shape == r.shape, key
        assert np.array_equal(np.isnan(a), np.isnan(r)), key
        scale = float(np.nanmax(np.abs(r))) if np.any(np.isfinite(r)) else 0.0
        np.testing.assert_allclose(a, r, rtol=rtol, atol=atol(key, scale), err_msg=key)
