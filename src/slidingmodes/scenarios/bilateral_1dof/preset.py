"""Scenario ``bilateral-1dof``: a 1-DOF master / slave pair with a wall (Sec. III-E; physics notes D).

The master (0.3 kg axis) is held by an operator, an impedance C_h + B_h s following the intended
stroke x_h = 4 mm (1 - cos(2 pi t / 20 s)) that the controller does not know. The slave is a
geared micro-stage 1:1000 (3.95e6 kg reflected) that meets a wall (x_w = 0.8 mm, 0.2 N/um) when
x_m / alpha passes it. The controller enforces the position coupling zeta_x = x_m - alpha x_s and
the force coupling zeta_F = F_h - beta F_e (consistent formulation, physics notes D.2) as ONE
level of eq. (8); the 2x2 modal map is the hierarchy's (J P J^T) f = target. Sensors sample every
100 us and are averaged over the 1 ms control period, velocities are differences of the averages,
the output is held (ZOH) for 1 ms. ``manifold=literal`` uses the paper's printed force manifold
(40) instead, which fails (docs/bilateral.md). A link with delay and packet loss can split the
controller into a master side and a slave side.

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export bilateral-1dof`` writes: a compound plant of an axis and a geared stage,
an operator, a wall, a ``teleoperation`` objective, the link); this module is its preset: the
channels e_x and e_F, the metrics of physics notes D.6 and the figure.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis.figures import decimate, pyplot, save, shade
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, MetricSpec
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.build_couplings import Coupling
from slidingmodes.experiment.built import Built
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment
from slidingmodes.scenarios.bilateral_common import (
    TRANSPARENCY_SPECS,
    built_sites,
    lost_packets,
    peak,
    saturation_fraction,
    transparency_flags,
    transparency_metrics,
)

FILE = "bilateral-1dof"


class PairOptions(BaseModel):
    """``preset_options`` of the ``bilateral-1dof`` preset."""

    model_config = ConfigDict(extra="forbid")
    metrics_start: float = 1.0


METRIC_SPECS: dict[str, MetricSpec] = {
    **TRANSPARENCY_SPECS,
    "peak_F_h": MetricSpec("N", "peak operator force F_h, t >= metrics_start"),
    "peak_beta_F_e": MetricSpec("N", "peak beta F_e, t >= metrics_start"),
    "peak_force_ratio": MetricSpec("1", "peak F_h over peak beta F_e (1 = transparent)"),
    "max_penetration": MetricSpec("m", "largest slave penetration x_s - x_w into the wall"),
    "contact_fraction": MetricSpec("1", "fraction of samples in contact, t >= metrics_start"),
    "master_saturation": MetricSpec("1", "fraction of samples with |f_m| at its bound"),
    "slave_saturation": MetricSpec("1", "fraction of samples with |f_s| at its bound"),
    "lost_packets": MetricSpec("1", "packets lost on the link (both directions)"),
    "pass": MetricSpec("1", "thresholds of physics notes D.6 for ideal sensors (true = met)"),
}


def compute_metrics(traj: Any, beta: float, x_w: float, metrics_start: float,
                    bounds: list[float], names: tuple[str, str] = ("m", "s")) -> dict[str, Any]:
    """The metrics of physics notes D.6 from the true signals of the trajectory (channels e_x,
    e_F, F_h, F_e, x_s, f_<m>_req, f_<s>_req): force scaling ``beta`` [1], wall ``x_w`` [m],
    window t >= ``metrics_start`` [s], the devices' force ``bounds`` [N] and ``names``."""
    t = traj["t"]
    e_x = traj["e_x"]
    e_F = traj["e_F"]
    contact = traj["F_e"] > 0
    m: dict[str, Any] = transparency_metrics(t, e_x, e_F, contact, contact, metrics_start)
    w = t >= metrics_start
    pk_h = peak(traj["F_h"], w)
    pk_e = peak(beta * traj["F_e"], w)
    m["peak_F_h"] = pk_h
    m["peak_beta_F_e"] = pk_e
    m["peak_force_ratio"] = pk_h / pk_e if pk_e > 0 else math.nan
    m["max_penetration"] = float(max(np.max(traj[f"x_{names[1]}"] - x_w), 0.0))
    m["contact_fraction"] = float(np.mean(contact[w])) if w.any() else math.nan
    m["master_saturation"] = saturation_fraction(traj, names[0], bounds[0])
    m["slave_saturation"] = saturation_fraction(traj, names[1], bounds[1])
    m["lost_packets"] = lost_packets(traj)
    m["pass"] = transparency_flags(m, eF_free=0.2, eF_contact=0.05)
    return m


CHANNELS = {
    "t": ("s", "time of the control sample"),
    "x_m": ("m", "master position (true; the handle)"),
    "x_s": ("m", "slave position (true)"),
    "v_m": ("m/s", "master velocity (true)"),
    "v_s": ("m/s", "slave velocity (true)"),
    "F_h": ("N", "force of the operator on the master (true)"),
    "F_e": ("N", "force of the slave on the wall (true)"),
    "x_h": ("m", "operator's intended path (unknown to the controller)"),
    "e_x": ("m", "x_m/alpha - x_s (slave units)"),
    "e_F": ("N", "F_h - beta F_e"),
    "f_m": ("N", "applied master force (after the bound)"),
    "f_s": ("N", "applied slave force (after the bound)"),
    "f_m_req": ("N", "requested master force"),
    "f_s_req": ("N", "requested slave force"),
    "x_m_meas": ("m", "measured master position (averaged, quantized)"),
    "x_s_meas": ("m", "measured slave position"),
    "F_h_meas": ("N", "measured operator force"),
    "F_e_meas": ("N", "measured environment force"),
    "sigma_coupling_0": ("m/s", "position sliding variable sigma_x (central site)"),
    "sigma_coupling_1": ("m/s", "force sliding variable sigma_F (central site)"),
    "zeta_x": ("m", "measured x_m - alpha x_s"),
    "zeta_F": ("N", "measured F_h - beta F_e (literal: Z_m x_m + beta F_e)"),
    "lost_master_slave": ("1", "packet master -> slave lost, value held (split runs)"),
    "lost_slave_master": ("1", "packet slave -> master lost, value held (split runs)"),
    "saturated": ("1", "1 when a force bound was active"),
    "fault": ("1", "0 ok; 1 non-finite measurement; 2 non-finite command (held)"),
}


def pair_of(couplings: list[Coupling]) -> Coupling:
    """The experiment's single master/slave coupling (a ``teleoperation`` objective)."""
    cps = couplings
    if len(cps) != 1 or cps[0].n_masters != 1 or cps[0].n_slaves != 1:
        raise ConfigError("preset 'bilateral-1dof' needs one teleoperation objective with one "
                          "master and one slave")
    return cps[0]


def add_errors(traj: Trajectory, cp: Coupling) -> Trajectory:
    """The true e_x = x_m/alpha - x_s [m] and e_F = F_h - beta F_e [N] of a pair."""
    m, s = cp.masters[0], cp.slaves[0]
    e_x = traj[f"x_{m}"] / cp.alpha - traj[f"x_{s}"]
    e_F = traj[cp.master_forces[0]] - cp.beta * traj[cp.slave_forces[0]]
    return traj.with_channels({"e_x": e_x, "e_F": e_F}, {
        "e_x": ChannelSpec("m", "x_m/alpha - x_s (slave units, true)"),
        "e_F": ChannelSpec("N", "F_h - beta F_e (true)")})


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """e_x, e_F and the metrics of physics notes D.6; the figure's data in ``meta``."""
    o = preset_options(PairOptions, FILE, options)
    sites = built_sites(parts, FILE)
    cp = pair_of(sites.couplings)
    traj = add_errors(traj, cp)
    wall = sites.walls.get(cp.slaves[0])
    x_w = wall.x_e if wall is not None else math.inf
    traj.meta["teleoperation"] = {"alpha": cp.alpha, "beta": cp.beta, "x_w": x_w,
                                  "manifold": cp.force_manifold, "delay": sites.link.delay}
    metrics = compute_metrics(traj, cp.beta, x_w, o.metrics_start, sites.bounds,
                              (cp.masters[0], cp.slaves[0]))
    return Finished(traj, metrics, dict(METRIC_SPECS))


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """Positions, forces and errors of the pair against time."""
    info = result.trajectory.meta.get("teleoperation", {})
    return [pair_figure(result.trajectory, info, outdir / "bilateral_1dof.png",
                        f"1-DOF bilateral control ({info.get('manifold', '?')} manifold, "
                        f"delay {float(info.get('delay', 0.0)) * 1e3:g} ms)")]


def pair_figure(tr: Any, info: dict[str, Any], path: Path, title: str) -> Path:
    """Positions (slave units), forces and errors against time; ``info``: alpha, beta and the
    wall x_w of the pair (the trajectory's ``meta["teleoperation"]``)."""
    alpha, beta = float(info.get("alpha", 1.0)), float(info.get("beta", 1.0))
    x_w = float(info.get("x_w", math.inf))
    plt = pyplot()
    s = decimate(tr.n)
    t = tr["t"][s]
    c = tr["F_e"][s] > 0
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    a1.plot(t, tr["x_h"][s] / alpha * 1e3, color="0.6", ls=":", lw=1,
            label=r"intended $x_h/\alpha$")
    a1.plot(t, tr["x_m"][s] / alpha * 1e3, "tab:blue", lw=1.2, label=r"master $x_m/\alpha$")
    a1.plot(t, tr["x_s"][s] * 1e3, "tab:red", ls="--", lw=1.2, label="slave $x_s$")
    if math.isfinite(x_w):
        a1.axhline(x_w * 1e3, color="k", lw=0.8, label="wall")
    shade(a1, t, c, label="contact")
    a1.set_ylabel("position [mm, slave units]")
    a1.legend(loc="upper right", fontsize=8)
    a1.set_title(title)
    a2.plot(t, tr["F_h"][s], "tab:blue", lw=1.2, label="operator $F_h$")
    a2.plot(t, beta * tr["F_e"][s], "tab:red", ls="--", lw=1.2, label=r"$\beta F_e$")
    shade(a2, t, c)
    a2.set_ylabel("force [N]")
    a2.legend(loc="upper right", fontsize=8)
    a3.plot(t, tr["e_x"][s] * 1e6, "tab:purple", lw=1, label=r"$e_x$ [µm]")
    a3b = a3.twinx()
    a3b.plot(t, tr["e_F"][s], "tab:green", lw=1, label=r"$e_F$ [N]")
    a3.set_ylabel(r"$e_x = x_m/\alpha - x_s$ [µm]", color="tab:purple")
    a3b.set_ylabel(r"$e_F = F_h - \beta F_e$ [N]", color="tab:green")
    a3.set_xlabel("time [s]")
    fig.tight_layout()
    return save(fig, path)


PRESET = Preset(FILE, finish, figures, CHANNELS)
