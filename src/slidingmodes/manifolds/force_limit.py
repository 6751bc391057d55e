"""The force-limited position manifold of the paper's PZT experiment (Sec. II-D, physics notes C.2).

Position mode (alpha = 0):  sigma = G dx + dx',     dx = x - x_r
Force mode   (alpha = 1):  sigma = G dx + dx' - theta_F,  theta_F = theta_Feq - eta_F D_F sigma_F,
                            sigma_F = F_e - F_r, theta_Feq = G dx - x_r'
                       =>   sigma = x' + eta_F D_F (F_e - F_r)        (admittance-type force manifold)

On sigma = 0 in force mode sigma_F' = -k_e eta_F D_F sigma_F: the force converges to F_r with the
pole -eta_F D_F k_e, whatever k_e is, and the motion gives way. alpha is a force *limit*, not
"alpha = 1 whenever in contact" (which would push the stack past x_r for a high F_r).

The stack's speed in the force manifold is the backward difference of the measured position,
x'_k = (x_k - x_{k-1}) / T = e'_k + (x_r,k - x_r,k-1) / T, not e'_k + x_r'(t_k): the latter carries
the reference's bias x_r'' T / 2 into a manifold that has no reference in it, a force error of
x_r'' T / (2 eta_F D_F) (A w^2 T / (2 eta_F D_F): 2.1 N with T = 20 us at 1e4 rad/s, 0.05 N at
1000 rad/s; docs/limits.md). The mode logic, with hysteresis delta_x and overrun band delta_F:

    push = x_r + x_r' / G - x     (where the position manifold sends the stack within 1 / G)
    enter force mode when F_e >= F_r and push >= -delta_x / 2,   or when overrun
    leave force mode when push <= -delta_x and not overrun
    overrun: F_e >= F_r + delta_F,  or  F_e > delta_F and F_e + x' / (eta_F D_F) >= F_r + delta_F
             and push >= -delta_x / 2  (the prediction only while the reference pushes: with
             1 nm position noise x' = (x_k - x_{k-1}) / T carries 28 um/s of noise, 0.06 N of
             predicted force, which re-entered force mode after a release in 3 of 100 noisy
             Monte Carlo seeds)

The push condition on entry stops sensor noise on F_e from toggling the mode. Its x_r' / G term
(0.6 nm in the paper's run) matters only for a fast reference: x_r - x alone released force mode
while a reference faster than the stack came back up into the cell. The overrun band delta_F
(default 0.1 N, the tolerance of the pass flag) makes the limit safe whatever x_r - x says: a
force beyond F_r + delta_F is not noise, and neither is a contact the force manifold predicts
beyond it, F_e + x' / (eta_F D_F) being where sigma = x' + eta_F D_F (F_e - F_r) = 0 would bring
the force if the stack kept its speed for 1 / (eta_F D_F k_e) (the manifold's own braking
curve). Entering there, not at F_e >= F_r, leaves the force loop the distance to F_r + delta_F to
stop a fast stack in; a slow one (x' < eta_F D_F delta_F = 48 um/s in the paper's design) still
enters at F_e >= F_r as before.

How fast a reference may be is bounded by the sampling: the contact is seen only at the samples,
so the check refuses approach speeds v >= F_r / (c_e + k_e (1.5 T + tau_a)) (the refusal in
experiment/schema_sampling.py; with this rule a conservative bound, docs/limits.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.model import Context, TaskMap
from ..core.types import ChannelSpec, FloatArray
from ..errors import ParameterError
from ..references import Constant, Reference
from .base import Manifold, ManifoldEval, error_rate
from .mode_rule import hysteretic_mode
from .tracking import ERROR_RATES


@dataclass
class _ForceLimitState:
    mode: int = 0
    e_prev: FloatArray | None = None
    r_prev: float | None = None
    sigma_pos_prev: float | None = None
    sigma_force_prev: float | None = None


class ForceLimitedTracking(Manifold):
    """Position tracking with a force limit and hysteretic mode logic (1-D task).

    Args:
        task: 1-D task map (the stack position x [m]).
        reference: position reference x_r(t) [m].
        G: manifold slope C [1/s] (paper: 800).
        force_signal: name of the measured contact force signal [N].
        F_r: force limit [N], a constant or a 1-D Reference.
        eta_F: force-manifold compliance [m/N] (paper: 0.25 um/N = 2.5e-7 m/N).
        D_F: force-manifold gain [1/s] (paper: 1900); eta_F D_F [m/(N s)] is the admittance.
        delta_x: mode-switch hysteresis [m] (20 nm).
        delta_F: overrun band [N] (0.1): from F_r + delta_F on (measured, or predicted by the
            force manifold, module docstring) force mode is entered whatever the push and not
            released.
        error_rate: ``"difference"`` (backward difference of the error) or ``"velocity"``.
    """

    def __init__(
        self,
        task: TaskMap,
        reference: Reference,
        G: float,
        *,
        force_signal: str,
        F_r: float | Reference,
        eta_F: float,
        D_F: float,
        delta_x: float = 20e-9,
        delta_F: float = 0.1,
        error_rate: str = "difference",
        name: str = "x",
    ) -> None:
        if task.dim != 1 or reference.dim != 1:
            raise ParameterError("task", task.dim, "a 1-D task and reference")
        for fname, val, allowed in (
            ("G", G, "G > 0 [1/s]"),
            ("eta_F", eta_F, "eta_F > 0 [m/N]"),
            ("D_F", D_F, "D_F > 0 [1/s]"),
        ):
            if not (val > 0) or not math.isfinite(val):
                raise ParameterError(fname, val, allowed)
        if not (delta_x >= 0):
            raise ParameterError("delta_x", delta_x, "delta_x >= 0 [m]")
        if not (delta_F >= 0) or not math.isfinite(delta_F):
            raise ParameterError("delta_F", delta_F, "delta_F >= 0 [N]")
        if error_rate not in ERROR_RATES:
            raise ParameterError("error_rate", error_rate, f"one of {ERROR_RATES}")
        self.task = task
        self.reference = reference
        self.G = float(G)
        self.force_signal = force_signal
        self.F_r: Reference = F_r if isinstance(F_r, Reference) else Constant([float(F_r)])
        self.eta_F = float(eta_F)
        self.D_F = float(D_F)
        self.delta_x = float(delta_x)
        self.delta_F = float(delta_F)
        self.error_rate = error_rate
        self.name = name
        self.dim = 1

    def new_state(self) -> _ForceLimitState:
        return _ForceLimitState()

    def evaluate(self, ctx: Context, state: Any) -> ManifoldEval:
        te = self.task.compute(ctx)
        r, rd, rdd = self.reference.evaluate(ctx.t)
        e = self.task.error(te.x, r)
        ed = error_rate(e, state.e_prev, te.J, ctx.v, rd, ctx.dt, self.error_rate)
        state.e_prev = e
        F = float(np.asarray(ctx.signals[self.force_signal]).ravel()[0])
        Fr, Frd, _ = self.F_r.evaluate(ctx.t)
        x = float(te.x[0])
        xr = float(r[0])
        # mode logic (module docstring): the shared hysteretic rule with push = x_r + x_r'/G - x
        # and the overrun band
        k = self.eta_F * self.D_F
        sigma_pos = self.G * float(e[0]) + float(ed[0])
        # the stack's speed x' = e' + r' with the reference's own backward difference, so that
        # the reference cancels and the force manifold sees (x_k - x_{k-1}) / T
        if self.error_rate == "difference" and ctx.dt is not None and state.r_prev is not None:
            rate_r = (xr - state.r_prev) / ctx.dt
        else:
            rate_r = float(rd[0])
        state.r_prev = xr
        sigma_force = float(ed[0]) + rate_r + k * (F - float(Fr[0]))
        # the overrun band: beyond F_r + delta_F, or in contact and pushed predicted beyond it
        # by the force manifold (F + x' / k >= F_r + delta_F), the limit is on whatever the push
        # (the prediction only while the push is on: sensor noise on x' cannot re-enter)
        push = xr - x + float(rd[0]) / self.G
        overrun = F >= Fr[0] + self.delta_F or (F > self.delta_F
                                                and sigma_force >= k * self.delta_F
                                                and push >= -0.5 * self.delta_x)
        state.mode = int(hysteretic_mode(state.mode == 1, F >= Fr[0], push, self.delta_x)
                         or overrun)
        if state.mode == 1:
            sigma = sigma_force
            drift = -k * float(Frd[0])  # F_e' is unknown: left to the estimate
            prev = state.sigma_force_prev
        else:
            sigma = sigma_pos
            drift = self.G * float(ed[0]) + float(te.Jdot_v[0]) - float(rdd[0])
            prev = state.sigma_pos_prev
        state.sigma_pos_prev = sigma_pos
        state.sigma_force_prev = sigma_force
        channels = {
            "force_mode": float(state.mode),
            f"e_{self.name}_0": float(e[0]),
            "sigma_F": F - float(Fr[0]),
            "F_r": float(Fr[0]),
        }
        return ManifoldEval(
            np.array([sigma]),
            te.J,
            np.array([drift]),
            sigma_prev=None if prev is None else np.array([prev]),
            channels=channels,
        )

    def channel_specs(self) -> dict[str, ChannelSpec]:
        return {
            "force_mode": ChannelSpec("1", "force-limited mode alpha (0 position, 1 force)"),
            f"e_{self.name}_0": ChannelSpec(self.task.unit, "position error x - x_r (measured)"),
            "sigma_F": ChannelSpec("N", "force error F_e - F_r (measured)"),
            "F_r": ChannelSpec("N", "force limit F_r"),
        }
