"""Is the fixed-step integrator stable for this world? Checked before a run (issue 13.4).

The simulator integrates the world with classical RK4 at step ``h``; RK4 is stable for a linear
mode lambda where ``|R(h lambda)| <= 1``, ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` (on the negative
real axis down to h lambda = -2.785, on the imaginary axis up to |h lambda| = 2.828). A world
names the states where its fastest modes live (:meth:`World.probe_states`: the initial state,
and for a contact the state just inside it); the check linearizes ``World.derivative`` there by
central differences, and every mode that is stable in continuous time (Re lambda <= 0) must be
stable for RK4 with the margin :data:`MARGIN` (the modes times 1.2): the amplifier lag, the
contact stiffness over the mass, the actuator dynamics are all seen this way, whatever world they
are in. A physically unstable mode (an inverted pendulum) is the plant's own, not the integrator's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.types import FloatArray
from ..errors import ParameterError

#: the modes are checked at MARGIN times their value (nonlinear plants, model spread)
MARGIN = 1.2
#: the most substeps the check will propose (beyond it the run is absurd: issue 13.8)
MAX_SUBSTEPS = 100_000


@dataclass(frozen=True)
class Mode:
    """A linear mode of the world: eigenvalue ``lam`` [1/s] at the probe state ``where``."""

    lam: complex
    where: str


def rk4_gain(z: complex) -> float:
    """|R(z)| of classical RK4 for the test equation y' = lambda y, z = h lambda."""
    return abs(1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0)


def jacobian(world: object, t: float, y: FloatArray, u: FloatArray) -> FloatArray:
    """d(derivative)/dy at (t, y, u) by central differences (one column per state)."""
    deriv = world.derivative  # type: ignore[attr-defined]
    n = y.size
    J = np.empty((n, n))
    for i in range(n):
        h = 1e-6 * max(abs(float(y[i])), 1e-9)
        yp, ym = y.copy(), y.copy()
        yp[i] += h
        ym[i] -= h
        J[:, i] = (np.asarray(deriv(t, yp, u), dtype=float)
                   - np.asarray(deriv(t, ym, u), dtype=float)) / (2.0 * h)
    return J


def modes(world: object) -> list[Mode]:
    """The linear modes of ``world`` at each of its probe states (empty when it has none or its
    derivative cannot be linearized there, e.g. a world integrated by MuJoCo)."""
    probes = getattr(world, "probe_states", None)
    if probes is None:
        return []
    out: list[Mode] = []
    n_u = int(getattr(world, "n_u", 1))
    for where, t, y in probes():
        try:
            J = jacobian(world, t, np.asarray(y, dtype=float), np.zeros(n_u))
        except NotImplementedError:
            continue
        if not np.all(np.isfinite(J)):
            continue
        out += [Mode(complex(lam), where) for lam in np.linalg.eigvals(J)]
    return out


def stable_substeps(period: float, found: Sequence[Mode]) -> int:
    """Fewest RK4 steps per ``period`` for which every continuous-stable mode is stable."""
    stable = [m.lam * MARGIN for m in found if m.lam.real <= 0.0 and abs(m.lam) > 0.0]
    if not stable:
        return 1
    n = max(1, math.ceil(period * max(abs(lam) for lam in stable) / 2.8))
    while n <= MAX_SUBSTEPS and any(rk4_gain(period / n * lam) > 1.0 + 1e-12 for lam in stable):
        n += 1
    return n


def check_integration_step(world: object, control_period: float, integration_step: float) -> None:
    """Refuse, before a run, an RK4 step that is unstable for a mode of the world.

    Raises:
        ParameterError: field ``substeps``, naming the fastest mode, where it lives and the
            smallest stable number of RK4 steps per control period.
    """
    found = modes(world)
    if not found:
        return
    h = integration_step
    bad = [m for m in found
           if m.lam.real <= 0.0 and rk4_gain(h * m.lam * MARGIN) > 1.0 + 1e-12]
    if not bad:
        return
    worst = max(bad, key=lambda m: abs(m.lam))
    n_now = max(1, round(control_period / h))
    n_min = stable_substeps(control_period, found)
    raise ParameterError(
        "substeps", n_now,
        f"at least {n_min} RK4 steps per control period (h <= {control_period / n_min:.3g} s): "
        f"the integration step h = {h:.3g} s is unstable for the world's mode "
        f"|lambda| = {abs(worst.lam):.4g} rad/s ({worst.where}; checked with a {MARGIN:g}x "
        "margin)")
