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
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from ..analysis.figures import decimate, pyplot, save, shade
from ..environment.contact import UnilateralSpring
from ..environment.operator import HarmonicPath, Operator
from ..manifolds.base import ChannelSpec
from ..manifolds.bilateral import bilateral_pair
from ..sim.bilateral_world import AxisDevice, CoupledAxesWorld
from ..sim.link import simulate_sites
from ..sim.simulate import Timing
from .base import MetricSpec, RunResult, Scenario, param
from .bilateral_common import (
    TRANSPARENCY_SPECS,
    TeleopParams,
    lost_packets,
    make_controller,
    make_sensors,
    make_sites,
    peak,
    saturation_fraction,
    slave_stage,
    transparency_metrics,
)
from .registry import register


class Bilateral1DofParams(TeleopParams):
    """Parameters of ``bilateral-1dof`` (physics notes D.3)."""

    manifold: Literal["consistent", "literal"] = param(
        "consistent", "1", "force manifold: 'consistent' (physics notes D.2) or 'literal' (the "
        "paper's (40), fails)")
    C_m: float = param(5000.0, "N/m", "C_m of the literal manifold Z_m x_m + beta F_e", gt=0)
    Q_m: float = param(25.0, "N s/m", "Q_m of the literal manifold", gt=0)
    stroke: float = param(4e-3, "m", "amplitude of x_h = stroke (1 - cos(2 pi t / path_period))",
                          gt=0)
    x_w: float = param(0.8e-3, "m", "wall position at the slave")
    k_e: float = param(2e5, "N/m", "wall stiffness (0.2 N/um)", ge=0)
    c_e: float = param(0.0, "N s/m", "wall damping", ge=0)
    duration: float = param(40.0, "s", "simulated time", gt=0)

    @model_validator(mode="after")
    def _check(self) -> Bilateral1DofParams:
        # the pair's builder validates alpha + gamma != 0 and M_v; the common checks the timing,
        # the link and the sampled gains
        bilateral_pair(self.alpha, self.beta, gamma=self.gamma_value, C_x=self.C_x, M_v=self.M_v,
                       B_v=self.B_v, manifold=self.manifold, C_m=self.C_m, Q_m=self.Q_m)
        self.axis_checks(self.k_e)
        return self


def build(p: Bilateral1DofParams) -> dict[str, Any]:
    """World, sites, sensors and timing (inspectable before running)."""
    st = slave_stage(p)
    op = Operator(p.C_h, p.B_h, HarmonicPath.stroke(p.stroke, p.path_period))
    world = CoupledAxesWorld([
        AxisDevice("m", p.master_mass, p.master_damping, p.master_coulomb, p.coulomb_speed,
                   operator=op),
        AxisDevice("s", st["mass"], st["damping"], st["coulomb"], p.coulomb_speed,
                   wall=UnilateralSpring(p.x_w, p.k_e, p.c_e)),
    ])
    nominal = [p.master_mass * p.master_mass_scale, st["mass"] * p.slave_mass_scale]
    bounds = [p.master_force_limit, st["force_limit"]]

    def factory() -> Any:
        mans = bilateral_pair(p.alpha, p.beta, gamma=p.gamma_value, C_x=p.C_x, M_v=p.M_v,
                              B_v=p.B_v, manifold=p.manifold, C_m=p.C_m, Q_m=p.Q_m)
        return make_controller(p, mans, [p.D_x, p.D_F], nominal, bounds, world.names)

    sites, link = make_sites(p, world, factory)
    sensors = make_sensors(p, world, [p.master_resolution, st["resolution"]])
    timing = Timing(p.T, p.sensor_period / p.substeps, p.duration)
    return {"world": world, "sites": sites, "link": link, "sensors": sensors, "timing": timing,
            "stage": st, "bounds": bounds}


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


def compute_metrics(traj: Any, p: Bilateral1DofParams, bounds: list[float]) -> dict[str, Any]:
    """The metrics of the issue / physics notes D.6 from the true signals of the trajectory."""
    t = traj["t"]
    e_x = traj["e_x"]
    e_F = traj["e_F"]
    contact = traj["F_e"] > 0
    m: dict[str, Any] = transparency_metrics(t, e_x, e_F, contact, contact, p.metrics_start)
    w = t >= p.metrics_start
    pk_h = peak(traj["F_h"], w)
    pk_e = peak(p.beta * traj["F_e"], w)
    m["peak_F_h"] = pk_h
    m["peak_beta_F_e"] = pk_e
    m["peak_force_ratio"] = pk_h / pk_e if pk_e > 0 else math.nan
    m["max_penetration"] = float(max(np.max(traj["x_s"] - p.x_w), 0.0))
    m["contact_fraction"] = float(np.mean(contact[w])) if w.any() else math.nan
    m["master_saturation"] = saturation_fraction(traj, "m", bounds[0])
    m["slave_saturation"] = saturation_fraction(traj, "s", bounds[1])
    m["lost_packets"] = lost_packets(traj)
    ratio = m["peak_force_ratio"]
    m["pass"] = {
        "rms_ex_free < 1 um": bool(m["rms_ex_free"] < 1e-6),
        "rms_ex_contact < 3 um": bool(m["rms_ex_contact"] < 3e-6),
        "rms_eF_free < 0.2 N": bool(m["rms_eF_free"] < 0.2),
        "rms_eF_contact < 0.05 N": bool(m["rms_eF_contact"] < 0.05),
        "max_eF_contact < 0.3 N": bool(m["max_eF_contact"] < 0.3),
        "peak_force_ratio within 2 %": bool(abs(ratio - 1.0) < 0.02),
    }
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


def run_pair(p: Bilateral1DofParams, progress: Any = None, name: str = "bilateral-1dof") -> Any:
    """Build and simulate; returns (trajectory with e_x and e_F, parts)."""
    parts = build(p)
    traj = simulate_sites(parts["world"], parts["sites"], parts["sensors"], parts["timing"],
                          link=parts["link"], seed=p.seed, progress=progress,
                          meta={"scenario": name})
    e_x = traj["x_m"] / p.alpha - traj["x_s"]
    e_F = traj["F_h"] - p.beta * traj["F_e"]
    traj = traj.with_channels({"e_x": e_x, "e_F": e_F}, {
        "e_x": ChannelSpec("m", "x_m/alpha - x_s (slave units, true)"),
        "e_F": ChannelSpec("N", "F_h - beta F_e (true)")})
    return traj, parts


@register
class Bilateral1Dof(Scenario):
    name = "bilateral-1dof"
    summary = "1-DOF bilateral master/slave with a wall: position and force transparency"
    Params = Bilateral1DofParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return CHANNELS

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        traj, parts = run_pair(p, progress, self.name)
        return RunResult(self.name, p, traj, compute_metrics(traj, p, parts["bounds"]),
                         METRIC_SPECS)

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        p: Any = result.params
        return [pair_figure(result.trajectory, p, outdir / "bilateral_1dof.png",
                            f"1-DOF bilateral control ({p.manifold} manifold, "
                            f"delay {p.delay * 1e3:g} ms)")]


def pair_figure(tr: Any, p: Any, path: Path, title: str) -> Path:
    """Positions (slave units), forces and errors against time."""
    plt = pyplot()
    s = decimate(tr.n)
    t = tr["t"][s]
    c = tr["F_e"][s] > 0
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    a1.plot(t, tr["x_h"][s] / p.alpha * 1e3, color="0.6", ls=":", lw=1,
            label=r"intended $x_h/\alpha$")
    a1.plot(t, tr["x_m"][s] / p.alpha * 1e3, "tab:blue", lw=1.2, label=r"master $x_m/\alpha$")
    a1.plot(t, tr["x_s"][s] * 1e3, "tab:red", ls="--", lw=1.2, label="slave $x_s$")
    a1.axhline(p.x_w * 1e3, color="k", lw=0.8, label="wall")
    shade(a1, t, c, label="contact")
    a1.set_ylabel("position [mm, slave units]")
    a1.legend(loc="upper right", fontsize=8)
    a1.set_title(title)
    a2.plot(t, tr["F_h"][s], "tab:blue", lw=1.2, label="operator $F_h$")
    a2.plot(t, p.beta * tr["F_e"][s], "tab:red", ls="--", lw=1.2, label=r"$\beta F_e$")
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
