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

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export multilateral`` writes): the shared-slave compound plant and its
``teleoperation`` objective, and a second ``[[cases]]`` entry for the dual-slave topology, enabled
by ``topology``; this module is its preset: the per-coupling metrics, ``pass`` and the figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis.figures import decimate, pyplot, save, shade
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import MetricSpec
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.build_couplings import Coupling
from slidingmodes.experiment.built import Built, BuiltCase, BuiltCases, BuiltSites
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment
from slidingmodes.scenarios.bilateral_common import (
    lost_packets,
    saturation_fraction,
    transparency_metrics,
)

FILE = "multilateral"
TOPOLOGIES = ("shared-slave", "dual-slave")

#: stated error bounds of each coupling (docs/bilateral.md), checked by the metric ``pass``
BOUNDS = {
    "rms_ex_free": 1e-6,
    "rms_ex_contact": 3e-6,
    "rms_eF_free": 0.2,
    "rms_eF_contact": 0.05,
    "max_eF_contact": 0.3,
}




class MultiOptions(BaseModel):
    """``preset_options`` of the ``multilateral`` preset."""

    model_config = ConfigDict(extra="forbid")
    metrics_start: float = 1.0


def case_parts(exp: Experiment, parts: Built) -> list[BuiltCase]:
    """The experiment's cases; without ``[[cases]]`` one, named after the experiment,
    unprefixed. With a single enabled case the channels carry no prefix."""
    if isinstance(parts, BuiltCases):
        cases = list(parts.cases)
    else:
        cases = [BuiltCase(exp.name, "", exp, parts)]
    if len(cases) == 1:
        c = cases[0]
        return [BuiltCase(c.name, "", c.experiment, c.parts, c.trajectory)]
    return cases


def unprefixed(traj: Trajectory, prefix: str) -> Trajectory:
    """The channels of one case (``t`` and those with ``prefix``, the prefix removed)."""
    if not prefix:
        return traj
    ch = {"t": traj["t"]}
    ch.update({k[len(prefix):]: traj[k] for k in traj if k.startswith(prefix)})
    return Trajectory(ch, {}, traj.meta)


def coupling_errors(traj: Any, top: Coupling, alpha: float, beta: float) -> dict[str, Any]:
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


def topology_metrics(traj: Any, top: Coupling, metrics_start: float, devices: list[str],
                     bounds: list[float]) -> dict[str, Any]:
    """The metrics of one topology: per coupling error, peak force ratios, contact fractions,
    saturation per device, lost packets and ``pass`` (the bounds of :data:`BOUNDS`); ``top``: a
    built coupling (:class:`~slidingmodes.experiment.build_bilateral.Coupling`), ``devices`` and
    ``bounds`` [N]: the world's device names and force bounds."""
    t = traj["t"]
    errs = coupling_errors(traj, top, top.alpha, top.beta)
    out: dict[str, Any] = {}
    passed = {}
    zero = np.zeros_like(t)
    for name, (e, contact) in errs.items():
        if name.startswith("e_x"):
            m = transparency_metrics(t, e, zero, contact, contact, metrics_start)
            keys = ["rms_ex_free", "rms_ex_contact", "max_ex_free", "max_ex_contact"]
        else:
            m = transparency_metrics(t, zero, e, contact, contact, metrics_start)
            keys = ["rms_eF_free", "rms_eF_contact", "max_eF_contact"]
        out[name] = {k: m[k] for k in keys}
        for k in keys:
            if k in BOUNDS:
                passed[f"{name}.{k}"] = bool(m[k] < BOUNDS[k])
    w = t >= metrics_start
    Fsum = np.sum([traj[top.environment_force(j)] for j in range(top.n_slaves)], axis=0)
    ratios = {}
    for i, mname in enumerate(top.masters):
        pk_e = float(np.max(top.weights[i] * top.beta * Fsum[w]))
        pk_h = float(np.max(traj[top.operator_force(i)][w]))
        ratios[f"F_h{mname[1:]}"] = pk_h / pk_e if pk_e > 0 else float("nan")
        passed[f"peak_force_ratio.F_h{mname[1:]}"] = bool(abs(ratios[f"F_h{mname[1:]}"] - 1) < 0.02)
    out["peak_force_ratio"] = ratios
    out["contact_fraction"] = {s: float(np.mean(traj[top.environment_force(j)][w] > 0))
                               for j, s in enumerate(top.slaves)}
    out["saturation"] = {d: saturation_fraction(traj, d, b) for d, b in zip(devices, bounds)}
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


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """Per-case (topology) metrics and ``all_pass``; the figure's data in ``meta``."""
    o = preset_options(MultiOptions, FILE, options)
    metrics: dict[str, Any] = {}
    info = []
    cases = case_parts(exp, parts)
    for c in cases:
        cp = c.parts
        if not isinstance(cp, BuiltSites) or len(cp.couplings) != 1:
            raise ConfigError("preset 'multilateral' needs one teleoperation objective per case")
        top = cp.couplings[0]
        metrics[c.name] = topology_metrics(unprefixed(traj, c.prefix), top, o.metrics_start,
                                           cp.world.names, cp.bounds)
        info.append({"name": c.name, "prefix": c.prefix, "masters": top.masters,
                     "slaves": top.slaves, "weights": list(top.weights), "alpha": top.alpha,
                     "beta": top.beta, "operator_forces": top.master_forces,
                     "environment_forces": top.slave_forces,
                     "walls": [cp.walls[n].x_e for n in top.slaves if n in cp.walls]})
    metrics["all_pass"] = all(all(metrics[c.name]["pass"].values()) for c in cases)
    traj.meta["multilateral"] = info
    return Finished(traj, metrics, dict(METRIC_SPECS))


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """Positions (slave units) and forces of each topology, side by side."""
    tr = result.trajectory
    cases = tr.meta.get("multilateral", [])
    plt = pyplot()
    fig, axes = plt.subplots(2, max(1, len(cases)), figsize=(7 * max(1, len(cases)), 7),
                             squeeze=False, sharex=True)
    s = decimate(tr.n)
    t = tr["t"][s]
    for c, case in enumerate(cases):
        pre = case["prefix"]
        masters, slaves, weights = case["masters"], case["slaves"], case["weights"]
        alpha, beta = case["alpha"], case["beta"]
        a1, a2 = axes[0, c], axes[1, c]
        combo = sum(w * tr[f"{pre}x_{m}"][s] for w, m in zip(weights, masters))
        for m in masters:
            a1.plot(t, tr[f"{pre}x_{m}"][s] / alpha * 1e3, lw=1.1,
                    label=rf"$x_{{{m}}}/\alpha$")
        if len(masters) > 1:
            a1.plot(t, combo / alpha * 1e3, "k:", lw=1.0, label=r"$\sum w_i x_{mi}/\alpha$")
        Fsum = np.sum([tr[f"{pre}{f}"][s] for f in case["environment_forces"]], axis=0)
        for sl in slaves:
            a1.plot(t, tr[f"{pre}x_{sl}"][s] * 1e3, ls="--", lw=1.2, label=rf"$x_{{{sl}}}$")
        for x_w in case["walls"]:
            a1.axhline(x_w * 1e3, color="0.3", lw=0.8)
        shade(a1, t, Fsum > 0, label="contact")
        a1.set_ylabel("position [mm, slave units]")
        a1.set_title(f"{case['name']}: positions")
        a1.legend(fontsize=7, loc="upper right")
        for i, m in enumerate(masters):
            a2.plot(t, tr[f"{pre}{case['operator_forces'][i]}"][s], lw=1.1,
                    label=rf"$F_{{h{m[1:]}}}$")
            a2.plot(t, weights[i] * beta * Fsum, ls="--", lw=1.0,
                    label=rf"$w_{{{i + 1}}}\beta\sum F_e$" if len(masters) > 1
                    else r"$\beta\sum F_e$")
        for f in case["environment_forces"]:
            a2.plot(t, tr[f"{pre}{f}"][s], ":", lw=1.0, label=f)
        a2.set_ylabel("force [N]")
        a2.set_xlabel("time [s]")
        a2.set_title(f"{case['name']}: forces")
        a2.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return [save(fig, outdir / "multilateral.png")]


PRESET = Preset(FILE, finish, figures, CHANNELS)
