"""Scenario ``fivebar-task``: the five-bar's handle tracks a circle while its loop closure holds.

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export fivebar-task`` writes); this module is its preset: the channels, the
metrics and the figure.

The x-y master of Section III-E (physics notes §D.5): a five-bar closed chain with two actuated
base joints (|tau_a| <= 2 N m) and two passive elbows, simulated with its Lagrange multipliers
(eqs. (15)-(16), Baumgarte-stabilized, optional projection). The controller's model is the
constrained one (P = N_phi M^-1, a0 = -J~_phi J_phi' v), so one task level on the handle
position realizes eq. (36) with J_T = J_xT N_phi; the torque is mapped to the two motors by
tau_a = S_a (tau + J_phi^T mu) (physics notes §E.4). Discrete time (eq. (8)) with the
previous-sample equivalent-control estimate by default; the joint friction is unknown to the
model.

The handle starts at home P_0 = (0, 0.313) m at rest and follows the circle
P_0 + r (-sin w t, cos w t - 1) below home (where J_r is well conditioned: its singular values stay
within 0.095-0.16 m/rad for r <= 4 cm; above home the distal link of chain 1 soon stretches out),
so the reference starts with speed r w: the initial transient is the designed one,
e'' + (G + D) e' + G D e = 0. The builder checks before the run that the whole circle lies in the
workspace, away from singular postures
(:func:`~slidingmodes.experiment.build_checks.check_five_bar_workspace`).
``max_constraint_error`` is the largest loop-closure residual |phi| over the run, in metres.

Pass flags (a false one fails the run, exit 3; a flag whose samples the run lacks is left out):
the loop closed (``max_constraint_error`` < 1 um), the handle on its designed transient and then
its circle after the settling time (``max_tracking_deviation`` < 0.1 mm), the handle level never
singular (no rank loss), the motor torques at their bound in under 1 % of the samples, and the
shared "no chattering" flag.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import decimate, pyplot, save
from slidingmodes.analysis.health import threshold_flags
from slidingmodes.control.constrained_actuation import ConstrainedActuation
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, FloatArray, MetricSpec
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.built import Built, BuiltRun
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment
from slidingmodes.scenarios.panda_plane.preset import designed_error, sampled_rate
from slidingmodes.sim.constrained_world import ConstrainedWorld

FILE = "fivebar-task"




class FiveBarOptions(BaseModel):
    """``preset_options`` of the ``fivebar-task`` preset."""

    model_config = ConfigDict(extra="forbid")
    settle_time: float = 0.5
    G: float = 20.0
    D: float = 50.0
    T: float = 1e-3


METRIC_SPECS = {
    "max_constraint_error": MetricSpec("m", "largest loop-closure residual |phi| over the run"),
    "rms_tracking_error": MetricSpec("m", "RMS |p_handle - p_ref| for t >= settle_time (true p)"),
    "max_tracking_error": MetricSpec("m", "max |p_handle - p_ref| for t >= settle_time"),
    "max_tracking_error_all": MetricSpec("m", "max |p_handle - p_ref| over the whole run"),
    "max_tracking_deviation": MetricSpec(
        "m", "max |(p_handle - p_ref) - e_designed| for t >= settle_time; e_designed: the designed "
        "transient from the initial error and sigma (poles -G, -D' = ln(1 - D T) / T)"),
    "max_abs_tau_a": MetricSpec("N m", "largest applied motor torque |tau_a,i|"),
    "saturated_samples": MetricSpec("1", "control samples with the torque bound active"),
    "max_abs_lambda": MetricSpec("N", "largest constraint force |lambda| (handle joint)"),
    "max_handle_speed": MetricSpec("m/s", "largest handle speed"),
    "projections": MetricSpec("1", "integration steps that ended with a projection"),
    "fault_samples": MetricSpec("1", "samples with a sensor or command fault (command held)"),
    "rank_loss_samples": MetricSpec("1", "samples where the task level lost rank"),
}


def designed_tracking(traj: Any, G: float, D: float, T: float) -> FloatArray:
    """The designed handle error (n, 2): e'' + (G + D') e' + G D' e = 0 per axis from the first
    sample's error and sigma (D' the sampled law's rate; D T >= 1 reaches sigma = 0 in a step)."""
    t = traj["t"] - traj["t"][0]
    e = traj.stack("p_handle") - traj.stack("p_ref")
    Dp = sampled_rate(D, T) if D * T < 1.0 else math.inf
    cols = []
    for i in (0, 1):
        e0 = float(e[0, i])
        ed0 = float(traj[f"sigma_handle_{i}"][0]) - G * e0
        cols.append(designed_error(e0, ed0, G, Dp, t) if math.isfinite(Dp)
                    else e0 * np.exp(-G * t))
    return np.column_stack(cols)


def compute_metrics(traj: Any, settle_time: float, projections: int,
                    designed: FloatArray | None = None) -> dict[str, Any]:
    """The scenario metrics from the trajectory (true handle position and residual);
    ``settle_time`` [s]: start of the tracking window; ``projections``: the world's count;
    ``designed``: :func:`designed_tracking` (None: max_tracking_deviation undefined)."""
    t = traj["t"]
    e = traj.stack("p_handle") - traj.stack("p_ref")
    en = np.sqrt(np.sum(e * e, axis=1))
    phin = np.sqrt(np.sum(traj.stack("phi") ** 2, axis=1))
    lam = np.sqrt(np.sum(traj.stack("lambda") ** 2, axis=1))
    vh = np.sqrt(np.sum(traj.stack("v_handle") ** 2, axis=1))
    late = t >= settle_time
    return {
        "max_constraint_error": float(np.max(phin)),
        "rms_tracking_error": mt.rms(en, late),
        "max_tracking_error": mt.max_abs(en, late),
        "max_tracking_error_all": float(np.max(en)),
        "max_tracking_deviation": (mt.max_abs(np.sqrt(np.sum((e - designed) ** 2, axis=1)), late)
                                   if designed is not None else math.nan),
        "max_abs_tau_a": float(np.max(np.abs(traj.stack("tau_a")))),
        "saturated_samples": int(np.count_nonzero(traj["saturated"] > 0.5)),
        "max_abs_lambda": float(np.max(lam)),
        "max_handle_speed": float(np.max(vh)),
        "projections": int(projections),
        "fault_samples": int(np.count_nonzero(traj["fault"] != 0)),
        "rank_loss_samples": int(np.count_nonzero(traj["rank_loss_handle"] > 0)),
    }


CHANNELS: dict[str, tuple[str, str]] = {"t": ("s", "time of the control sample")}
for _i, _nm in enumerate(("q_1 base 1 (actuated)", "e_1 elbow 1 (passive, relative)",
                          "q_2 base 2 (actuated)", "e_2 elbow 2 (passive, relative)")):
    CHANNELS[f"q_{_i}"] = ("rad", f"joint angle {_nm} (true)")
    CHANNELS[f"v_{_i}"] = ("rad/s", f"joint velocity {_nm.split(' ')[0]} (true)")
    CHANNELS[f"tau_{_i}"] = ("N m", f"applied generalized force on {_nm.split(' ')[0]} "
                                    "(zero on the passive joints)")
for _i, _ax in enumerate("xy"):
    CHANNELS[f"p_handle_{_i}"] = ("m", f"handle position {_ax} (true)")
    CHANNELS[f"p_ref_{_i}"] = ("m", f"handle reference {_ax} (circle)")
    CHANNELS[f"e_handle_{_i}"] = ("m", f"measured tracking error {_ax}")
    CHANNELS[f"v_handle_{_i}"] = ("m/s", f"handle velocity {_ax} (true)")
    CHANNELS[f"phi_{_i}"] = ("m", f"loop-closure residual {_ax} (tip_1 - tip_2)")
    CHANNELS[f"lambda_{_i}"] = ("N", f"constraint force {_ax} of chain 2 on chain 1 (multiplier)")
    CHANNELS[f"tau_a_{_i}"] = ("N m", f"applied motor torque {_i + 1} (after the bound)")
    CHANNELS[f"tau_a_{_i}_req"] = ("N m", f"requested motor torque {_i + 1} (before the bound)")
    CHANNELS[f"sigma_handle_{_i}"] = ("m/s", f"sliding variable of the handle task, {_ax}")
CHANNELS.update({
    "kinetic_energy": ("J", "kinetic energy of the mechanism"),
    "saturated": ("1", "1 when the torque bound was active"),
    "fault": ("1", "0 ok; 1 non-finite measurement; 2 non-finite command (command held)"),
    "rank_loss_handle": ("1", "directions lost by the handle level (damped inverse)"),
})


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """Channels (p_ref, without the duplicated ideal measurements) and the metrics; the
    actuation and the circle's centre (computed from the home handle position) go to the run's
    extra (run.json)."""
    o = preset_options(FiveBarOptions, "fivebar-task", options)
    if (not isinstance(parts, BuiltRun) or not isinstance(parts.world, ConstrainedWorld)
            or not isinstance(parts.actuation, ConstrainedActuation)):
        raise ConfigError("preset 'fivebar-task' needs a five_bar plant without [[cases]]")
    traj = traj.renamed({"ref_handle_0": "p_ref_0", "ref_handle_1": "p_ref_1"})
    # the measurements duplicate the true q, v (ideal sensors); no operator force here
    drop = {k for k in traj if k.endswith("_meas") or k.startswith("F_h_")}
    traj = Trajectory({k: traj[k] for k in traj if k not in drop},
                      {k: sp for k, sp in traj.specs.items() if k not in drop}, traj.meta)
    traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items() if k in traj})
    ref = getattr(parts.levels[0].manifolds[0], "reference", None)
    traj.meta["actuation"] = parts.actuation.describe()
    if ref is not None and hasattr(ref, "center"):
        traj.meta["reference_center"] = np.asarray(ref.center).tolist()
    metrics = compute_metrics(traj, o.settle_time, parts.world.projections,
                              designed_tracking(traj, o.G, o.D, o.T))
    metrics["pass"] = pass_flags(metrics, traj.n)
    specs = dict(METRIC_SPECS)
    for flag in metrics["pass"]:
        specs[f"pass.{flag}"] = MetricSpec("1", f"pass flag: {flag}")
    extra: dict[str, Any] = {k: traj.meta[k] for k in ("actuation", "reference_center") if k in traj.meta}
    return Finished(traj, metrics, specs, extra=extra)


#: the pass flags' thresholds (the default run: |phi| 1.3e-15 m, the handle 3.0 um off its
#: designed transient after the settling time, no rank loss, no torque at its bound)
CLOSURE, TRACKING_MAX, SATURATED = 1e-6, 1e-4, 0.01


def pass_flags(m: dict[str, Any], n_samples: int) -> dict[str, bool]:
    """What a bench engineer checks on this run (module docstring), from the metrics ``m``."""
    return threshold_flags(m, [
        ("max_constraint_error < 1 um", lambda v: v < CLOSURE),
        ("max_tracking_deviation < 0.1 mm", lambda v: v < TRACKING_MAX),
        ("rank_loss_samples = 0 (the handle level never singular)", lambda v: v == 0),
        ("saturated_samples < 1 % of the samples", lambda v: v < SATURATED * max(n_samples, 1)),
    ])


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """The handle path, the tracking error, |phi| and the multipliers/torques."""
    plt = pyplot()
    tr = result.trajectory
    s = decimate(tr.n)
    t = tr["t"][s]
    P = tr.stack("p_handle")[s] * 1e3
    R = tr.stack("p_ref")[s] * 1e3
    fig = plt.figure(figsize=(11, 6.5))
    gs = fig.add_gridspec(3, 2, width_ratios=(1.0, 1.3))
    ax = fig.add_subplot(gs[:, 0])
    ax.plot(R[:, 0], R[:, 1], "k--", lw=1, label="reference")
    ax.plot(P[:, 0], P[:, 1], "tab:blue", lw=1.2, label="handle")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("handle path")
    ax.legend(loc="upper right", fontsize=8)
    e = (tr.stack("p_handle") - tr.stack("p_ref"))[s]
    a1 = fig.add_subplot(gs[0, 1])
    a1.plot(t, np.sqrt(np.sum(e * e, axis=1)) * 1e6, "tab:blue", lw=1)
    a1.set_yscale("log")
    a1.set_ylabel("|e| [µm]")
    a1.set_title("tracking error, loop-closure residual, multipliers")
    a2 = fig.add_subplot(gs[1, 1], sharex=a1)
    phin = np.sqrt(np.sum(tr.stack("phi")[s] ** 2, axis=1))
    a2.plot(t, np.maximum(phin, 1e-18), "tab:red", lw=1, label="|phi|")
    a2.set_yscale("log")
    a2.set_ylabel("|phi| [m]")
    a3 = fig.add_subplot(gs[2, 1], sharex=a1)
    lam = tr.stack("lambda")[s]
    a3.plot(t, lam[:, 0], lw=1, label="$\\lambda_x$")
    a3.plot(t, lam[:, 1], lw=1, label="$\\lambda_y$")
    ta = tr.stack("tau_a")[s]
    a3b = a3.twinx()
    a3b.plot(t, ta[:, 0], "k:", lw=0.8, label="$\\tau_{a,1}$")
    a3b.plot(t, ta[:, 1], "k-.", lw=0.8, label="$\\tau_{a,2}$")
    a3b.set_ylabel("motor torque [N m]")
    a3.set_ylabel("multiplier [N]")
    a3.set_xlabel("time [s]")
    a3.legend(loc="upper left", fontsize=8)
    a3b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return [save(fig, outdir / "fivebar_task.png")]


PRESET = Preset("fivebar-task", finish, figures, CHANNELS)
