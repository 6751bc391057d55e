"""Shared parts of the bilateral and multilateral scenarios (physics notes D.2, D.3, D.6).

Not a scenario itself. The experiments are scenario files (``scenarios/files/bilateral-1dof.toml``,
``multilateral.toml``, ``bilateral-xy.toml``: compound plants, operators, walls, coupling
objectives, the link; built by :mod:`slidingmodes.experiment.build_bilateral`); this module keeps
what their presets share -- the transparency metrics and their units -- and
:func:`make_controller`, the same controller built in Python (one level of coupling manifolds,
per-device disturbance estimate, clipped forces).

Slave stage (paper: PI M-232.17, gear 1:1000; physics notes D.3): a motor of inertia J on a
gear N and a lead screw of lead l moves the stage by r = l / (2 pi N) per motor radian; reflected
to the stage, m_s = J / r^2 = 3.95e6 kg, b_s = b_mot / r^2, F_c,s = tau_c / r, |f_s| <=
tau_max / r, and an encoder of n counts per motor revolution resolves 2 pi r / n = 0.5 nm
(:class:`~slidingmodes.sim.bilateral_world.GearedStage`; ``geared_stage`` devices in files).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..analysis import metrics as mt
from ..control.actuation import Actuation, DirectActuation
from ..control.controller import Level, SlidingModeController
from ..control.estimators import DisturbanceObserver, EquivalentControlEstimate
from ..control.reaching import Linear
from ..control.saturation import ClipSaturation
from ..core.model import ControlModel
from ..core.types import MetricSpec
from ..manifolds.base import Manifold
from ..plants.models import ConstantInertiaModel

FloatArray = Any


def make_controller(
    period: float,
    manifolds: Sequence[Manifold],
    gains: Sequence[float],
    nominal_masses: Sequence[float],
    bounds: Sequence[float],
    names: Sequence[str],
    *,
    local_estimate: bool = True,
    model: ControlModel | None = None,
    actuation: Actuation | None = None,
    command_names: Sequence[str] | None = None,
    torque_names: Sequence[str] | None = None,
) -> SlidingModeController:
    """Eq. (8) on one level holding every coupling manifold; per-device clipped forces.

    Args:
        period: control period T [s]. manifolds: the coupling manifolds (one level).
        gains: D per manifold row [1/s]. nominal_masses: the devices' m_hat [kg] (the model
            M_n = diag, unless ``model`` is given). bounds: |f| per device [N].

    ``names`` name the devices' forces (``f_<name>``) unless ``command_names`` and
    ``torque_names`` are given; ``model`` and ``actuation`` replace the constant-inertia model
    and the clipped direct forces (the x-y master).

    The unknown dynamics are estimated per device from the previous sample
    (``local_estimate=True``: the joint-level disturbance observer of eq. (7) with g = inf,
    tau_dis(k) = tau_{k-1} - M_n (v_k - v_{k-1})/T). With velocities from position differences
    and the couplings' drifts (C_x zeta_x' and -K_F (zeta_F - B_v x_m')) this is algebraically
    the same law as the modal estimate of eq. (8), d(k) = (sigma_k - sigma_{k-1})/T -
    J P tau_{k-1} (``local_estimate=False``), but each device's command then needs only its own
    disturbance estimate: tau = tau_dis + M_n A^-1 (-drift - D sigma). That is what lets the
    controller be split over a link into a master side and a slave side.

    The compound plant's masses differ by ~1e7 (0.3 kg against 3.95e6 kg), so the relative
    eigenvalues of J P J^T are ~1e-6 to 1e-9 although the modal matrix is well conditioned:
    the rank tolerance is set far below them (the modal map is exact, not damped).
    """
    b = np.asarray(bounds, dtype=float)
    return SlidingModeController(
        model or ConstantInertiaModel(np.diag(np.asarray(nominal_masses, dtype=float))),
        [Level("coupling", list(manifolds), Linear(np.asarray(gains, dtype=float)))],
        estimator=DisturbanceObserver(math.inf) if local_estimate else EquivalentControlEstimate(),
        actuation=actuation or DirectActuation(ClipSaturation(-b, b)),
        period=period,
        position_signal="q",
        command_names=list(command_names or [f"f_{n}" for n in names]),
        torque_names=list(torque_names or [f"tau_{n}" for n in names]),
        rank_tol=1e-14,
    )


# ---------------------------------------------------------------------------------------------
# metrics
def transparency_metrics(
    t: FloatArray, e_x: FloatArray, e_F: FloatArray, contact_x: FloatArray,
    contact_F: FloatArray, start: float,
) -> dict[str, float]:
    """RMS and max of e_x [m] and e_F [N], free and in contact, over t >= start."""
    w = t >= start
    fx, cx = w & ~contact_x, w & contact_x
    fF, cF = w & ~contact_F, w & contact_F
    return {
        "rms_ex_free": mt.rms(e_x, fx),
        "rms_ex_contact": mt.rms(e_x, cx),
        "max_ex_free": mt.max_abs(e_x, fx),
        "max_ex_contact": mt.max_abs(e_x, cx),
        "rms_eF_free": mt.rms(e_F, fF),
        "rms_eF_contact": mt.rms(e_F, cF),
        "max_eF_contact": mt.max_abs(e_F, cF),
    }


TRANSPARENCY_SPECS = {
    "rms_ex_free": MetricSpec("m", "RMS e_x = x_m/alpha - x_s (slave units), free (F_e = 0), "
                              "t >= metrics_start"),
    "rms_ex_contact": MetricSpec("m", "RMS e_x in contact (F_e > 0)"),
    "max_ex_free": MetricSpec("m", "max |e_x|, free"),
    "max_ex_contact": MetricSpec("m", "max |e_x|, in contact"),
    "rms_eF_free": MetricSpec("N", "RMS e_F = F_h - beta F_e, free"),
    "rms_eF_contact": MetricSpec("N", "RMS e_F in contact"),
    "max_eF_contact": MetricSpec("N", "max |e_F| in contact"),
}


def peak(x: FloatArray, mask: FloatArray) -> float:
    """max of x over mask; NaN if the mask is empty (a run shorter than metrics_start)."""
    a = np.asarray(x)[mask]
    return float(np.max(a)) if a.size else math.nan


def saturation_fraction(traj: Any, name: str, bound: float) -> float:
    """Fraction of control samples with the request of device ``name`` beyond its bound."""
    req = np.abs(traj[f"f_{name}_req"])
    return float(np.mean(req > bound * (1.0 + 1e-12)))


def lost_packets(traj: Any) -> int:
    return int(sum(np.count_nonzero(traj[k] > 0.5) for k in traj if k.startswith("lost_")))

