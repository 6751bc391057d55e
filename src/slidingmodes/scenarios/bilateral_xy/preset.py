"""Scenario ``bilateral-xy``: the paper's x-y experiment (Sec. III-E, Figs. 2-3; physics notes D.5).

Master: the five-bar closed chain (:mod:`slidingmodes.plants.five_bar`, base joints driven
through a stated transmission, |tau_a| <= 2 N m), its handle held by an isotropic operator
F_h = C_h (x_h - P) + B_h (x_h' - P') drawing a 4 mm circle. Slave: two decoupled geared
micro-stages 1:1000 (x and y, the stage of ``bilateral-1dof``) with a frictionless wall normal to
y at y_s = 1.0 mm (0.2 N/um) that cuts the circle flat. alpha = 20/3, beta = 1.

The controller is the same as in 1-DOF, with the master's position the handle point: per axis
k = x, y, zeta_x,k = (P_k(q) - P_0,k) - alpha x_s,k and the force coupling
zeta_F,k = F_h,k - beta F_e,k, four manifolds in ONE level on the compound plant
q = [q_1, e_1, q_2, e_2, x_s, y_s]. Its model is the five-bar's constrained model
(P = N_phi M^-1, eq. (16)) next to the stages' masses, so the hierarchy's (J P J^T) f = target
uses the handle's true operational-space inertia: no scalar nominal master mass is needed (the
prototype of physics notes D.5 used one, m_hat <= lambda_min(Lambda)). The design rule
M_v > master inertia becomes M_v > the largest eigenvalue of Lambda along the circle
(0.35 kg; M_v = 0.3 kg diverges, measured), checked before the run. The joint torques follow
from tau = J^T f through the passive-joint actuation, tau_a = J_r^T F (physics notes E.4).

Master transmission (physics notes D.5): the joints are driven through a reduction
``master_reduction`` (default 10:1, a Faulhaber 2642 with gearhead) and read by encoders of
``master_encoder_counts`` counts per motor revolution on the motor side (0: ideal), i.e. a joint
resolution 2 pi / (counts x reduction). Direct drive with 512 ppr x4 resolves 3 mrad at the joint,
45-75 um at the slave: velocity differencing at 1 ms then destroys the loop (a design-rule
warning below a 10:1 reduction).

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export bilateral-xy`` writes: a compound plant of a five-bar and two geared stages,
the operator on the handle, the wall on ``s_y``, a ``teleoperation`` objective of per-axis pairs
``m.x``-``s_x``, ``m.y``-``s_y``). The builder
(:mod:`slidingmodes.experiment.build_bilateral`) assembles it from the compound model, handle task
and actuation of :mod:`slidingmodes.plants.compound`; this module is its preset: e_x, e_F per
axis, the metrics of physics notes D.6 (2-D) and Fig. 3.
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
from slidingmodes.experiment.built import Built
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment
from slidingmodes.scenarios.bilateral_common import (
    built_sites,
    lost_packets,
    peak,
    saturation_fraction,
    transparency_flags,
    transparency_metrics,
)

AXES = ("x", "y")
FILE = "bilateral-xy"


class XYOptions(BaseModel):
    """``preset_options`` of the ``bilateral-xy`` preset."""

    model_config = ConfigDict(extra="forbid")
    metrics_start: float = 1.0


METRIC_SPECS = {
    "rms_ex_free": MetricSpec("m", "RMS |e_x|, e_x = x_m/alpha - x_s (2-D, slave units), free, "
                              "t >= metrics_start"),
    "rms_ex_contact": MetricSpec("m", "RMS |e_x| in contact (F_e_y > 0)"),
    "max_ex_free": MetricSpec("m", "max |e_x|, free"),
    "max_ex_contact": MetricSpec("m", "max |e_x|, in contact"),
    "rms_eF_free": MetricSpec("N", "RMS |e_F|, e_F = F_h - beta F_e (2-D), free"),
    "rms_eF_contact": MetricSpec("N", "RMS |e_F| in contact"),
    "max_eF_contact": MetricSpec("N", "max |e_F| in contact"),
    "peak_F_h": MetricSpec("N", "peak operator force normal to the wall, F_h_y"),
    "peak_beta_F_e": MetricSpec("N", "peak beta F_e_y"),
    "peak_force_ratio": MetricSpec("1", "peak F_h_y over peak beta F_e_y"),
    "max_penetration": MetricSpec("m", "largest y_s - y_w"),
    "contact_fraction": MetricSpec("1", "fraction of samples in contact, t >= metrics_start"),
    "max_tau": MetricSpec("N m", "largest applied joint torque |tau_a|"),
    "master_saturation": MetricSpec("1", "fraction of samples with a joint torque at its bound"),
    "slave_saturation": MetricSpec("1", "fraction of samples with a stage force at its bound"),
    "max_loop_residual": MetricSpec("m", "largest |phi| of the five-bar's loop closure"),
    "joint_resolution": MetricSpec("rad", "master joint encoder step (0: ideal)"),
    "lost_packets": MetricSpec("1", "packets lost on the link"),
    "pass": MetricSpec("1", "thresholds of physics notes D.6, 2-D ideal sensors (true = met)"),
}


def compute_metrics(traj: Any, beta: float, y_w: float, metrics_start: float,
                    bounds: list[float], joint_resolution: float) -> dict[str, Any]:
    """The metrics of physics notes D.6 (2-D) from the true signals: force scaling ``beta``,
    wall ``y_w`` [m], window t >= ``metrics_start`` [s], the command ``bounds`` [N m, N m, N, N]
    and the master's ``joint_resolution`` [rad]."""
    t = traj["t"]
    ex = np.column_stack([traj[f"e_x_{ax}"] for ax in AXES])
    eF = np.column_stack([traj[f"e_F_{ax}"] for ax in AXES])
    contact = traj["F_e_y"] > 0
    m: dict[str, Any] = transparency_metrics(t, np.linalg.norm(ex, axis=1),
                                             np.linalg.norm(eF, axis=1), contact, contact,
                                             metrics_start)
    w = t >= metrics_start
    pk_h = peak(traj["F_h_y"], w)
    pk_e = peak(beta * traj["F_e_y"], w)
    m["peak_F_h"] = pk_h
    m["peak_beta_F_e"] = pk_e
    m["peak_force_ratio"] = pk_h / pk_e if pk_e > 0 else math.nan
    m["max_penetration"] = float(max(np.max(traj["x_s_y"] - y_w), 0.0))
    m["contact_fraction"] = float(np.mean(contact[w])) if w.any() else math.nan
    m["max_tau"] = float(max(np.max(np.abs(traj["tau_a1"])), np.max(np.abs(traj["tau_a2"]))))
    b = bounds
    m["master_saturation"] = float(np.mean((np.abs(traj["tau_a1_req"]) > b[0] * (1 + 1e-12))
                                           | (np.abs(traj["tau_a2_req"]) > b[0] * (1 + 1e-12))))
    m["slave_saturation"] = max(saturation_fraction(traj, f"s_{ax}", b[2]) for ax in AXES)
    m["max_loop_residual"] = float(np.max(np.hypot(traj["phi_x"], traj["phi_y"])))
    m["joint_resolution"] = joint_resolution
    m["lost_packets"] = lost_packets(traj)
    m["pass"] = transparency_flags(m, eF_free=0.25, eF_contact=0.25)
    return m


CHANNELS = {
    "t": ("s", "time of the control sample"),
    "x_m_x, x_m_y": ("m", "master position: the handle point minus its home P_0 (true)"),
    "x_s_x, x_s_y": ("m", "slave stage positions (true)"),
    "F_h_x, F_h_y": ("N", "force of the operator on the handle (true)"),
    "F_e_x, F_e_y": ("N", "force of the slave on the wall (true; x is always 0)"),
    "x_h_x, x_h_y": ("m", "operator's intended circle minus P_0 (unknown to the controller)"),
    "v_m_x, v_m_y, v_s_x, v_s_y": ("m/s", "velocities (true)"),
    "e_x_x, e_x_y": ("m", "x_m/alpha - x_s per axis (slave units)"),
    "e_F_x, e_F_y": ("N", "F_h - beta F_e per axis"),
    "q_0 .. q_3": ("rad", "five-bar joints q_1, e_1, q_2, e_2 (true)"),
    "p_handle_x, p_handle_y": ("m", "absolute handle position"),
    "phi_x, phi_y": ("m", "loop-closure residual of the five-bar"),
    "tau_a1, tau_a2": ("N m", "applied joint torques (tau_a1_req, tau_a2_req: requested)"),
    "f_s_x, f_s_y": ("N", "applied stage forces (f_s_x_req ...: requested)"),
    "q_a1_meas ... F_e_y_meas": ("rad, m, N", "measurements (averaged, quantized)"),
    "sigma_coupling_0..3": ("m/s", "sliding variables: position x, y, force x, y"),
    "zeta_x_x, zeta_x_y, zeta_F_x, zeta_F_y": ("m, N", "measured coupling errors"),
}


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """e_x, e_F per axis, the metrics, the figure's data in ``meta`` and the home point in the
    run's extra."""
    o = preset_options(XYOptions, FILE, options)
    sites = built_sites(parts, FILE)
    cps = sites.couplings
    fb = sites.plant.five_bar
    if len(cps) != 1 or fb is None or cps[0].slaves != ["s_x", "s_y"]:
        raise ConfigError("preset 'bilateral-xy' needs a five-bar master and one teleoperation "
                          "objective coupling m.x, m.y with s_x, s_y")
    cp = cps[0]
    extra, specs = {}, {}
    for ax in AXES:
        extra[f"e_x_{ax}"] = traj[f"x_m_{ax}"] / cp.alpha - traj[f"x_s_{ax}"]
        extra[f"e_F_{ax}"] = traj[f"F_h_{ax}"] - cp.beta * traj[f"F_e_{ax}"]
        specs[f"e_x_{ax}"] = ChannelSpec("m", f"x_m_{ax}/alpha - x_s_{ax} (true)")
        specs[f"e_F_{ax}"] = ChannelSpec("N", f"F_h_{ax} - beta F_e_{ax} (true)")
    traj = traj.with_channels(extra, specs)
    wall = sites.walls.get("s_y")
    y_w = wall.x_e if wall is not None else math.inf
    traj.meta["teleoperation"] = {"alpha": cp.alpha, "beta": cp.beta, "y_w": y_w}
    metrics = compute_metrics(traj, cp.beta, y_w, o.metrics_start, sites.bounds,
                              fb.resolution)
    return Finished(traj, metrics, dict(METRIC_SPECS),
                    extra={"home": np.asarray(fb.home).tolist()})


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """The x-y paths (slave units) and the forces against time (paper Fig. 3)."""
    plt = pyplot()
    tr = result.trajectory
    info = tr.meta.get("teleoperation", {})
    beta, y_w = float(info.get("beta", 1.0)), float(info.get("y_w", math.inf))
    s = decimate(tr.n)
    a = float(info.get("alpha", 1.0))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5.5),
                                 gridspec_kw={"width_ratios": [1, 1.4]})
    a1.plot(tr["x_h_x"][s] / a * 1e3, tr["x_h_y"][s] / a * 1e3, color="0.6", ls=":", lw=1,
            label=r"intended $x_h/\alpha$")
    a1.plot(tr["x_m_x"][s] / a * 1e3, tr["x_m_y"][s] / a * 1e3, "tab:blue", lw=1.4,
            label=r"scaled master $x_m/\alpha$")
    a1.plot(tr["x_s_x"][s] * 1e3, tr["x_s_y"][s] * 1e3, "tab:red", ls="--", lw=1.2,
            label="slave $x_s$")
    if math.isfinite(y_w):
        a1.axhline(y_w * 1e3, color="k", lw=0.8, label="wall")
    a1.set_aspect("equal")
    a1.set_xlabel("x [mm, slave units]")
    a1.set_ylabel("y [mm, slave units]")
    a1.set_title("position tracking in the x-y plane (cf. paper Fig. 3)")
    a1.legend(fontsize=8, loc="lower right")
    t = tr["t"][s]
    c = tr["F_e_y"][s] > 0
    a2.plot(t, tr["F_h_x"][s], "tab:cyan", lw=1.0, label="$F_{h,x}$")
    a2.plot(t, tr["F_h_y"][s], "tab:blue", lw=1.2, label="$F_{h,y}$")
    a2.plot(t, beta * tr["F_e_y"][s], "tab:red", ls="--", lw=1.2, label=r"$\beta F_{e,y}$")
    shade(a2, t, c, label="contact")
    a2.set_xlabel("time [s]")
    a2.set_ylabel("force [N]")
    a2.set_title("operator and environment forces")
    a2.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return [save(fig, outdir / "fig3_bilateral_xy.png")]


PRESET = Preset(FILE, finish, figures, CHANNELS)
