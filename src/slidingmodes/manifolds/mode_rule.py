"""The hysteretic mode rule of a unilateral objective (Sec. II-D, physics notes C.2).

A unilateral objective (the force limit of the PZT experiment, a joint or distance limit) is
*active* -- enforced as a manifold sigma = 0 at its boundary -- or *released*. The one rule that
switches it, with a hysteresis ``delta`` in the unit of ``push``:

    enter when  reached  and  push >= -delta / 2
    leave when  push <= -delta

``reached``: the bound has been reached (the force limit: F_e >= F_r; a limit: its sliding
variable has reached the braking curve, sigma >= 0, within the activation distance). ``push``:
how hard the motion commanded without the objective presses against it (the force limit:
x_r - x, the position reference beyond the force-limited position; a limit: the free motion's
sigma' above the limit's own reaching law). Requiring ``push`` on entry keeps measurement noise
on the bound from toggling the mode (physics notes C.2: 4 switches instead of 32-118).
"""

from __future__ import annotations


def hysteretic_mode(active: bool, reached: bool, push: float, delta: float) -> bool:
    """The next mode (True: active) from the current one (module docstring)."""
    if not active:
        return bool(reached and push >= -0.5 * delta)
    return not push <= -delta
