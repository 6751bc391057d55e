"""Scenario ``multilateral``: three devices coupled by manifolds of the bilateral kind (Sec. III-E).

Two topologies, each N = 3 devices with the N x N modal map (:mod:`slidingmodes.manifolds.
multilateral`), the devices of the 1-DOF pair (0.3 kg masters held by operators C_h + B_h s,
geared micro-stages 1:1000 as slaves, physics notes D.3):

* ``shared-slave``: two masters share one slave. The slave follows (w_1 x_m1 + w_2 x_m2)/alpha;
  operator i feels w_i beta F_e. Operator 1 strokes 4 mm, operator 2 3.5 mm (same 20 s period);
  the wall at 0.8 mm (0.2 N/um) is met when the weighted combination passes 5.33 mm.
* ``dual-slave``: one master drives two slaves. Both follow x_m/alpha; the operator feels
  beta (F_e1 + F_e2). Slave 1 meets a wall at 0.8 mm (0.2 N/um), slave 2 one
  (0.1 N/um) at 0.83 mm: the operator feels one wall, then both.

``topology=both`` (default) runs both; the channels are then prefixed ``shared_`` / ``dual_``.
Errors (true signals, t >= metrics_start): per slave j, e_x,j = sum_i w_i x_mi/alpha - x_sj
[m] (contact: F_e,j > 0); per master i, e_F,i = F_h,i - w_i beta sum_j F_e,j [N] (contact: any
F_e,j > 0). Their bounds (docs/bilateral.md) are checked in the metric ``pass``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from ..analysis.figures import decimate, pyplot, save, shade
from ..environment.contact import UnilateralSpring
from ..environment.operator import HarmonicPath, Operator
from ..manifolds.base import ChannelSpec
from ..manifolds.multilateral import Topology, coupled_manifolds
from ..sim.bilateral_world import AxisDevice, CoupledAxesWorld
from ..sim.link import simulate_sites
from ..sim.simulate import Timing
from ..sim.trajectory import Trajectory
from .base import MetricSpec, RunResult, Scenario, param
from .bilateral_common import (
    TeleopParams,
    lost_packets,
    make_controller,
    make_sensors,
    make_sites,
    saturation_fraction,
    slave_stage,
    transparency_metrics,
)
from .registry import register

TOPOLOGIES = ("shared-slave", "dual-slave")
PREFIX = {"shared-slave": "shared_", "dual-slave": "dual_"}

#: stated error bounds of each coupling (docs/bilateral.md), checked by the metric ``pass``
BOUNDS = {
    "rms_ex_free": 1e-6,
    "rms_ex_contact": 3e-6,
    "rms_eF_free": 0.2,
    "rms_eF_contact": 0.05,
    "max_eF_contact": 0.3,
}


class MultilateralParams(TeleopParams):
    """Parameters of ``multilateral`` (SI units; the device and controller fields are those of
    ``bilateral-1dof``)."""

    topology: Literal["both", "shared-slave", "dual-slave"] = param(
        "both", "1", "which coupling to run: two masters / one slave, one master / two slaves, "
        "or both")
    gamma: float | None = param(0.0, "1", "slave weight of the force modes (0: each master's "
                                "virtual tool is its own; must be 0 with two masters)")
    weight_1: float = param(0.6, "1", "share w_1 of master 1 (w_2 = 1 - w_1), shared-slave",
                            gt=0, lt=1)
    stroke_1: float = param(4e-3, "m", "stroke amplitude of operator 1 (x_h = A (1 - cos wt))",
                            gt=0)
    stroke_2: float = param(3.5e-3, "m", "stroke amplitude of operator 2 (shared-slave)", gt=0)
    x_w_1: float = param(0.8e-3, "m", "wall of slave 1 (and of the shared slave)")
    k_e_1: float = param(2e5, "N/m", "stiffness of wall 1", ge=0)
    x_w_2: float = param(0.83e-3, "m", "wall of slave 2 (dual-slave)")
    k_e_2: float = param(1e5, "N/m", "stiffness of wall 2 (dual-slave)", ge=0)
    duration: float = param(20.0, "s", "simulated time (each topology)", gt=0)

    @model_validator(mode="after")
    def _check(self) -> MultilateralParams:
        for kind in self.kinds:
            top = topology(self, kind)
            coupled_manifolds(top, self.alpha, self.beta, gamma=self.gamma_value, C_x=self.C_x,
                              M_v=self.M_v, B_v=self.B_v)
        k_felt = max(self.k_e_1, self.k_e_1 + self.k_e_2 if "dual-slave" in self.kinds else 0.0)
        self.axis_checks(k_felt)
        return self

    @property
    def kinds(self) -> list[str]:
        return list(TOPOLOGIES) if self.topology == "both" else [self.topology]

    @property
    def gamma_value(self) -> float:
        return 0.0 if self.gamma is None else float(self.gamma)


def topology(p: MultilateralParams, kind: str) -> Topology:
    if kind == "shared-slave":
        return Topology(2, 1, (p.weight_1, 1.0 - p.weight_1))
    return Topology(1, 2)


def build(p: MultilateralParams, kind: str) -> dict[str, Any]:
    """World, sites, sensors and timing of one topology."""
    top = topology(p, kind)
    st = slave_stage(p)
    devices = []
    strokes = [p.stroke_1, p.stroke_2]
    for i, name in enumerate(top.masters):
        op = Operator(p.C_h, p.B_h, HarmonicPath.stroke(strokes[i], p.path_period))
        devices.append(AxisDevice(name, p.master_mass, p.master_damping, p.master_coulomb,
                                  p.coulomb_speed, operator=op))
    walls = [(p.x_w_1, p.k_e_1), (p.x_w_2, p.k_e_2)]
    for j, name in enumerate(top.slaves):
        devices.append(AxisDevice(name, st["mass"], st["damping"], st["coulomb"],
                                  p.coulomb_speed, wall=UnilateralSpring(*walls[j])))
    world = CoupledAxesWorld(devices)
    M, S = top.n_masters, top.n_slaves
    nominal = [p.master_mass * p.master_mass_scale] * M + [st["mass"] * p.slave_mass_scale] * S
    bounds = [p.master_force_limit] * M + [st["force_limit"]] * S
    gains = [p.D_x] * S + [p.D_F] * M

    def factory() -> Any:
        mans = coupled_manifolds(top, p.alpha, p.beta, gamma=p.gamma_value, C_x=p.C_x,
                                 M_v=p.M_v, B_v=p.B_v)
        return make_controller(p, mans, gains, nominal, bounds, world.names)

    sites, link = make_sites(p, world, factory)
    sensors = make_sensors(p, world, [p.master_resolution] * M + [st["resolution"]] * S)
    timing = Timing(p.T, p.sensor_period / p.substeps, p.duration)
    return {"top": top, "world": world, "sites": sites, "link": link, "sensors": sensors,
            "timing": timing, "bounds": bounds, "walls": walls[:S]}


def coupling_errors(traj: Any, top: Topology, alpha: float, beta: float) -> dict[str, Any]:
    """e_x per slave [m] and e_F per master [N] from the true signals (module docstring)."""
    w = top.weights
    combo = sum(wi * traj[f"x_{m}"] for wi, m in zip(w, top.masters)) / alpha
    Fe = [traj[top.environment_force(j)] for j in range(top.n_slaves)]
    Fsum = np.sum(Fe, axis=0)
    out: dict[str, Any] = {}
    for j, s in enumerate(top.slaves):
        out[f"e_x{s[1:]}"] = (combo - traj[f"x_{s}"], Fe[j] > 0)
    for i, _ in enumerate(top.masters):
        out[f"e_F{top.masters[i][1:]}"] = (traj[top.operator_force(i)] - w[i] * beta * Fsum,
                                           Fsum > 0)
    return out


def topology_metrics(traj: Any, p: MultilateralParams, parts: dict[str, Any]) -> dict[str, Any]:
    top: Topology = parts["top"]
    t = traj["t"]
    errs = coupling_errors(traj, top, p.alpha, p.beta)
    out: dict[str, Any] = {}
    passed = {}
    zero = np.zeros_like(t)
    for name, (e, contact) in errs.items():
        if name.startswith("e_x"):
            m = transparency_metrics(t, e, zero, contact, contact, p.metrics_start)
            keys = ["rms_ex_free", "rms_ex_contact", "max_ex_free", "max_ex_contact"]
        else:
            m = transparency_metrics(t, zero, e, contact, contact, p.metrics_start)
            keys = ["rms_eF_free", "rms_eF_contact", "max_eF_contact"]
        out[name] = {k: m[k] for k in keys}
        for k in keys:
            if k in BOUNDS:
                passed[f"{name}.{k}"] = bool(m[k] < BOUNDS[k])
    w = t >= p.metrics_start
    Fsum = np.sum([traj[top.environment_force(j)] for j in range(top.n_slaves)], axis=0)
    ratios = {}
    for i, mname in enumerate(top.masters):
        pk_e = float(np.max(top.weights[i] * p.beta * Fsum[w]))
        pk_h = float(np.max(traj[top.operator_force(i)][w]))
        ratios[f"F_h{mname[1:]}"] = pk_h / pk_e if pk_e > 0 else float("nan")
        passed[f"peak_force_ratio.F_h{mname[1:]}"] = bool(abs(ratios[f"F_h{mname[1:]}"] - 1) < 0.02)
    out["peak_force_ratio"] = ratios
    out["contact_fraction"] = {s: float(np.mean(traj[top.environment_force(j)][w] > 0))
                               for j, s in enumerate(top.slaves)}
    out["saturation"] = {d: saturation_fraction(traj, d, b)
                         for d, b in zip(parts["world"].names, parts["bounds"])}
    out["lost_packets"] = lost_packets(traj)
    out["pass"] = passed
    return out


METRIC_SPECS = {
    "shared-slave": MetricSpec("(nested)", "two masters / one slave: per coupling e_x [m] "
                               "(e_x: slave; rms/max free and contact) and e_F [N] (e_F1, e_F2: "
                               "masters), peak_force_ratio [1], contact_fraction [1], saturation "
                               "[1], pass (bounds of docs/bilateral.md)"),
    "dual-slave": MetricSpec("(nested)", "one master / two slaves: e_x1, e_x2 [m], e_F [N], "
                             "peak_force_ratio, contact_fraction, saturation, pass"),
    "all_pass": MetricSpec("1", "every stated bound met by every coupling"),
}


CHANNELS = {
    "t": ("s", "time of the control sample"),
    "x_<device>": ("m", "device position (true): m1, m2, s (shared) or m, s1, s2 (dual)"),
    "v_<device>": ("m/s", "device velocity (true)"),
    "F_h<i>": ("N", "force of operator i on its master (true)"),
    "x_h<i>": ("m", "intended path of operator i"),
    "F_e<j>": ("N", "force of slave j on its wall (true)"),
    "f_<device>": ("N", "applied force of the device (f_<device>_req: requested)"),
    "<label>_meas": ("m or N", "measured signal"),
    "sigma_coupling_<k>": ("m/s", "sliding variables (position rows first, then force rows)"),
    "zeta_x<j>, zeta_F<i>": ("m, N", "measured coupling errors"),
    "prefix shared_ / dual_": ("", "with topology=both, every channel of a topology but t"),
}


@register
class Multilateral(Scenario):
    name = "multilateral"
    summary = "multilateral control: two masters sharing a slave, one master driving two slaves"
    Params = MultilateralParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return CHANNELS

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        kinds = p.kinds
        channels: dict[str, Any] = {}
        specs: dict[str, ChannelSpec] = {}
        metrics: dict[str, Any] = {}
        meta: dict[str, Any] = {"scenario": self.name, "topologies": kinds}
        for n, kind in enumerate(kinds):
            parts = build(p, kind)

            def prog(f: float, n: int = n) -> None:
                if progress is not None:
                    progress((n + f) / len(kinds))

            traj = simulate_sites(parts["world"], parts["sites"], parts["sensors"],
                                  parts["timing"], link=parts["link"], seed=p.seed,
                                  progress=prog, meta={"scenario": self.name})
            metrics[kind] = topology_metrics(traj, p, parts)
            pre = PREFIX[kind] if len(kinds) > 1 else ""
            channels["t"] = traj["t"]
            specs["t"] = traj.specs["t"]
            for k in traj:
                if k != "t":
                    channels[pre + k] = traj[k]
                    if k in traj.specs:
                        specs[pre + k] = traj.specs[k]
            meta.update({k: v for k, v in traj.meta.items() if k != "scenario"})
        metrics["all_pass"] = all(all(metrics[k]["pass"].values()) for k in kinds)
        return RunResult(self.name, p, Trajectory(channels, specs, meta), metrics, METRIC_SPECS)

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        p: Any = result.params
        tr = result.trajectory
        plt = pyplot()
        kinds = p.kinds
        fig, axes = plt.subplots(2, len(kinds), figsize=(7 * len(kinds), 7), squeeze=False,
                                 sharex=True)
        s = decimate(tr.n)
        t = tr["t"][s]
        for c, kind in enumerate(kinds):
            pre = PREFIX[kind] if len(kinds) > 1 else ""
            top = topology(p, kind)
            a1, a2 = axes[0, c], axes[1, c]
            combo = sum(w * tr[f"{pre}x_{m}"][s] for w, m in zip(top.weights, top.masters))
            for m in top.masters:
                a1.plot(t, tr[f"{pre}x_{m}"][s] / p.alpha * 1e3, lw=1.1,
                        label=rf"$x_{{{m}}}/\alpha$")
            if top.n_masters > 1:
                a1.plot(t, combo / p.alpha * 1e3, "k:", lw=1.0, label=r"$\sum w_i x_{mi}/\alpha$")
            Fsum = np.sum([tr[f"{pre}{top.environment_force(j)}"][s]
                           for j in range(top.n_slaves)], axis=0)
            for sl in top.slaves:
                a1.plot(t, tr[f"{pre}x_{sl}"][s] * 1e3, ls="--", lw=1.2, label=rf"$x_{{{sl}}}$")
            for x_w, _ in build_walls(p, top):
                a1.axhline(x_w * 1e3, color="0.3", lw=0.8)
            shade(a1, t, Fsum > 0, label="contact")
            a1.set_ylabel("position [mm, slave units]")
            a1.set_title(f"{kind}: positions")
            a1.legend(fontsize=7, loc="upper right")
            for i, m in enumerate(top.masters):
                a2.plot(t, tr[f"{pre}{top.operator_force(i)}"][s], lw=1.1,
                        label=rf"$F_{{h{m[1:]}}}$")
                a2.plot(t, top.weights[i] * p.beta * Fsum, ls="--", lw=1.0,
                        label=rf"$w_{{{i + 1}}}\beta\sum F_e$" if top.n_masters > 1
                        else r"$\beta\sum F_e$")
            for j in range(top.n_slaves):
                a2.plot(t, tr[f"{pre}{top.environment_force(j)}"][s], ":", lw=1.0,
                        label=top.environment_force(j))
            a2.set_ylabel("force [N]")
            a2.set_xlabel("time [s]")
            a2.set_title(f"{kind}: forces")
            a2.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        return [save(fig, outdir / "multilateral.png")]


def build_walls(p: MultilateralParams, top: Topology) -> list[tuple[float, float]]:
    walls = [(p.x_w_1, p.k_e_1), (p.x_w_2, p.k_e_2)]
    return walls[: top.n_slaves]
