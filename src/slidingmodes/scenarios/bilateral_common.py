"""Shared parts of the bilateral and multilateral scenarios (physics notes D.2, D.3, D.6).

Not a scenario itself. The experiments are the files of their homes (``bilateral_1dof/``,
``multilateral/``, ``bilateral_xy/``: compound plants, operators, walls, coupling objectives, the
link; built by :mod:`slidingmodes.experiment.build_bilateral`); this module keeps what their
presets share: the transparency metrics and their units, and the built parts they read.

Slave stage (paper: PI M-232.17, gear 1:1000; physics notes D.3): a motor of inertia J on a
gear N and a lead screw of lead l moves the stage by r = l / (2 pi N) per motor radian; reflected
to the stage, m_s = J / r^2 = 3.95e6 kg, b_s = b_mot / r^2, F_c,s = tau_c / r, |f_s| <=
tau_max / r, and an encoder of n counts per motor revolution resolves 2 pi r / n = 0.5 nm
(:class:`~slidingmodes.sim.bilateral_world.GearedStage`; ``geared_stage`` devices in files).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..analysis import metrics as mt
from ..analysis.metrics import BoolArray
from ..core.types import FloatArray, MetricSpec
from ..errors import ConfigError
from ..experiment.built import Built, BuiltSites


# ---------------------------------------------------------------------------------------------
# metrics
def transparency_metrics(
    t: FloatArray, e_x: FloatArray, e_F: FloatArray, contact_x: BoolArray,
    contact_F: BoolArray, start: float,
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


def transparency_flags(m: dict[str, Any], eF_free: float, eF_contact: float) -> dict[str, bool]:
    """The pass table of a bilateral pair (physics notes D): tracking within 1 um free and 3 um in
    contact, the force error's RMS within ``eF_free`` / ``eF_contact`` [N] and its peak in
    contact within 0.3 N, the peak force ratio within 2 %. A flag whose measured value is
    undefined (NaN: its phase, e.g. contact, never happened in the metric window) is left out,
    not failed."""
    checks = {
        "rms_ex_free < 1 um": (m["rms_ex_free"], 1e-6),
        "rms_ex_contact < 3 um": (m["rms_ex_contact"], 3e-6),
        f"rms_eF_free < {eF_free:g} N": (m["rms_eF_free"], eF_free),
        f"rms_eF_contact < {eF_contact:g} N": (m["rms_eF_contact"], eF_contact),
        "max_eF_contact < 0.3 N": (m["max_eF_contact"], 0.3),
        "peak_force_ratio within 2 %": (abs(m["peak_force_ratio"] - 1.0), 0.02),
    }
    return {k: bool(v < b) for k, (v, b) in checks.items() if math.isfinite(v)}


def peak(x: FloatArray, mask: BoolArray) -> float:
    """max of x over mask; NaN if the mask is empty (a run shorter than metrics_start)."""
    a = np.asarray(x)[mask]
    return float(np.max(a)) if a.size else math.nan


def saturation_fraction(traj: Any, name: str, bound: float) -> float:
    """Fraction of control samples with the request of device ``name`` beyond its bound."""
    req = np.abs(traj[f"f_{name}_req"])
    return float(np.mean(req > bound * (1.0 + 1e-12)))


def lost_packets(traj: Any) -> int:
    return int(sum(np.count_nonzero(traj[k] > 0.5) for k in traj if k.startswith("lost_")))


def built_sites(parts: Built, preset: str) -> BuiltSites:
    """The parts of a compound-plant experiment (a clear error for any other)."""
    if not isinstance(parts, BuiltSites):
        raise ConfigError(f"preset '{preset}' needs a compound plant (plant.type = 'compound') "
                          "without [[cases]]")
    return parts
