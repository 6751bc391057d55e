"""The boundary of a stability predicate by bisection (the limits of the linear analysis)."""

from __future__ import annotations

import math
from collections.abc import Callable


def bisect_bracket(stable: Callable[[float], bool], a: float, b: float, *, rtol: float = 2e-3,
                   geometric: bool = True, max_iter: int = 40) -> tuple[float, float] | None:
    """The final bracket ``(a_k, b_k)`` of the boundary between ``a`` and ``b``, with
    ``stable(a_k) == stable(a)`` and ``stable(b_k) == stable(b)``, to relative width ``rtol``;
    None when ``stable(a) == stable(b)``. Geometric midpoints when both ends are positive."""
    s_a = stable(a)
    if s_a == stable(b):
        return None
    for _ in range(max_iter):
        if abs(b - a) <= rtol * max(abs(a), abs(b)):
            break
        mid = math.sqrt(a * b) if (geometric and a > 0 and b > 0) else 0.5 * (a + b)
        if stable(mid) == s_a:
            a = mid
        else:
            b = mid
    return a, b


def bisect_limit(stable: Callable[[float], bool], lo: float, hi: float, *, rtol: float = 2e-3,
                 geometric: bool = True, max_iter: int = 40) -> float:
    """The boundary between ``stable(lo)`` and ``stable(hi)`` (either order of lo, hi) to
    relative tolerance ``rtol`` (the middle of the final bracket); nan when the two ends agree."""
    br = bisect_bracket(stable, lo, hi, rtol=rtol, geometric=geometric, max_iter=max_iter)
    return math.nan if br is None else 0.5 * (br[0] + br[1])
