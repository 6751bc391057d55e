"""Scenario ``panda-limits``: joint, velocity, torque and distance limits as manifolds (issue 11).

The experiment is the file ``experiment.toml`` beside this module; this module is its preset:
the channels, the metrics (for which it runs the experiment a second time with the limits off)
and the figures.

The 7-DOF Panda (T = 1 ms) tracks a hand path (an arc about the base, back, a fold toward the
base) that without limits drives joint 2 and joint 4 past their URDF limits, the elbow below a
floor plane and the hand too close to the base, with a posture toward home in the null space.
The ``[limits]`` table puts the limits on top of the hierarchy (:mod:`slidingmodes.control.limited`):
position limits of every joint (URDF bounds minus ``margin``), velocity limits, torque limits
(URDF effort) and the torque-rate limit ``rate_limit`` inside the solve, the elbow plane and the
hand-base distance.

Metrics (all from the true states q, v and the applied torque):

* ``max_joint_violation`` [rad]: the largest q - (upper - margin) or (lower + margin) - q over all
  joints and samples (<= 0: held); ``max_velocity_ratio``: largest |v_j| / v_max_j (URDF);
  ``max_torque_ratio``: largest |tau_j| / effort_j; ``max_torque_rate`` [N m/s]: the largest
  |tau_j(k) - tau_j(k-1)| / T; ``min_distance_margin`` [m]: the smallest gap of the distance limits
  (elbow height - elbow_floor, |p_hand - p_base| - min_base_distance; >= 0: held);
* the hand: ``hand_transient_deviation`` (max |e - e_designed| / max |e_designed| over the first
  ``transient_window``, designed: poles -G, -D' with D' = -ln(1 - D T)/T, no limit near);
  ``hand_error_free_rms`` [m]: RMS hand error over the samples where the limits take nothing from
  the hand (``limit_loss_hand`` < 1e-9) after the transient window; ``hand_error_limited_max``
  [m]: the largest hand error while they do (the path the limits forbid);
* ``limit_activations``: activations per limit (only those that activated); ``limits_off``: the
  same five bounds for the run with the limits off (the violations it would have had).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import decimate, pyplot, save
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, FloatArray, MetricSpec
from slidingmodes.errors import ConfigError, RankLossWarning
from slidingmodes.experiment import schema as sch
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.build_run import run_experiment
from slidingmodes.experiment.built import Built, BuiltRun
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.scenarios.multibody_common import multibody_channels
from slidingmodes.scenarios.panda_plane.preset import designed_error, sampled_rate

ELBOW = "panda_link4"
HAND = "panda_hand_tcp"
BASE = "panda_link0"
FREE_TOL = 1e-9


class LimitsOptions(BaseModel):
    """``preset_options`` of the ``panda-limits`` preset (SI units)."""

    model_config = ConfigDict(extra="forbid")
    T: float
    margin: float
    rate_limit: float
    elbow_floor: float
    min_base_distance: float
    G_hand: float
    D_hand: float
    transient_window: float
    compare_limits_off: bool = True


BOUNDS = ("max_joint_violation", "max_velocity_ratio", "max_torque_ratio", "max_torque_rate",
          "min_distance_margin")
METRIC_SPECS = {
    "max_joint_violation": MetricSpec(
        "rad", "largest excursion past (URDF limit - margin), all joints and samples (<= 0: held)"),
    "max_velocity_ratio": MetricSpec("1", "largest |v_j| / v_max_j (URDF)"),
    "max_torque_ratio": MetricSpec("1", "largest |tau_j| / effort_j (URDF)"),
    "max_torque_rate": MetricSpec("N m/s", "largest |tau_j(k) - tau_j(k-1)| / T"),
    "min_distance_margin": MetricSpec(
        "m", "smallest gap of the distance limits (elbow above the floor, hand from the base)"),
    "hand_transient_deviation": MetricSpec(
        "1", "max |e - e_designed| / max |e_designed| over the transient window"),
    "hand_error_free_rms": MetricSpec(
        "m", "RMS hand error where the limits take nothing from the hand (after the transient)"),
    "hand_error_limited_max": MetricSpec("m", "largest hand error while the limits take from it"),
    "limited_fraction": MetricSpec("1", "fraction of samples with at least one active limit"),
    "limit_activations": MetricSpec("1", "activations per limit (those that activated)"),
    "torque_bound_samples": MetricSpec("1", "samples with a joint held at a torque bound"),
    "rate_limit": MetricSpec("N m/s", "the rate limit of the run (inf: off)"),
    "limits_off": MetricSpec("mixed", "the same bounds for the run with the limits off"),
    "fault_samples": MetricSpec("1", "samples with a fault (command held)"),
}


def _robot(parts: Built) -> RigidBodyPlant:
    """The run's robot (panda-limits is a single rigid-body plant)."""
    if not isinstance(parts, BuiltRun) or not isinstance(parts.plant, RigidBodyPlant):
        raise ConfigError("panda-limits: the plant must be a robot (type = 'robot' or 'urdf')")
    return parts.plant


def distance_channels(tr: Trajectory, parts: Built, p: LimitsOptions) -> dict[str, FloatArray]:
    """True gaps of the distance limits from the recorded q (the plant's kinematics)."""
    pl = _robot(parts)
    q = tr.stack("q")
    fe, fh, fb = (pl.frame_id(n) for n in (ELBOW, HAND, BASE))
    elbow = np.array([pl.frame_position(qk, fe)[2] for qk in q]) - p.elbow_floor
    hb = np.array([np.linalg.norm(pl.frame_position(qk, fh) - pl.frame_position(qk, fb))
                   for qk in q]) - p.min_base_distance
    return {"gap_true_elbow_floor": elbow, "gap_true_hand_base": hb}


def bounds(tr: Trajectory, parts: Built, p: LimitsOptions) -> dict[str, float]:
    """The five bounds of the module docstring (true state, URDF limits of the plant)."""
    pm: Any = _robot(parts).pin_model
    lo = np.asarray(pm.lowerPositionLimit) + p.margin
    hi = np.asarray(pm.upperPositionLimit) - p.margin
    q, v, tau = tr.stack("q"), tr.stack("v"), tr.stack("tau")
    out = {
        "max_joint_violation": float(np.max(np.maximum(q - hi, lo - q))),
        "max_velocity_ratio": float(np.max(np.abs(v) / np.asarray(pm.velocityLimit))),
        "max_torque_ratio": float(np.max(np.abs(tau) / np.asarray(pm.effortLimit))),
        "max_torque_rate": float(np.max(np.abs(np.diff(tau, axis=0))) / p.T) if tr.n > 1 else 0.0,
    }
    gaps = distance_channels(tr, parts, p)
    out["min_distance_margin"] = float(min(np.min(g) for g in gaps.values()))
    return out


def compute_metrics(tr: Trajectory, parts: Built, p: LimitsOptions,
                    off: Trajectory | None) -> dict[str, Any]:
    """The metrics of the module docstring (``off``: the run with the limits off)."""
    m: dict[str, Any] = bounds(tr, parts, p)
    t = tr.t
    win = t < p.transient_window
    Dh = sampled_rate(p.D_hand, p.T)
    dev = scale = 0.0
    for i in range(3):
        e = tr[f"e_hand_{i}"]
        des = designed_error(e[0], tr[f"sigma_hand_{i}"][0] - p.G_hand * e[0], p.G_hand, Dh,
                             t[win])
        dev = max(dev, float(np.max(np.abs(e[win] - des))))
        scale = max(scale, float(np.max(np.abs(des))))
    m["hand_transient_deviation"] = dev / scale if scale > 0 else math.nan
    err = np.linalg.norm(tr.stack("e_hand"), axis=1)
    loss = tr["limit_loss_hand"] if "limit_loss_hand" in tr else np.zeros_like(t)
    free = (loss < FREE_TOL) & ~win
    m["hand_error_free_rms"] = mt.rms(err, free)
    m["hand_error_limited_max"] = float(np.max(err[loss >= FREE_TOL])) if np.any(
        loss >= FREE_TOL) else 0.0
    m["limited_fraction"] = float(np.mean(tr["n_limits_active"] > 0)) if (
        "n_limits_active" in tr) else 0.0
    acts: dict[str, int] = {}
    for k in tr:
        if k.startswith("active_"):
            n = int(np.count_nonzero(np.diff(tr[k]) > 0.5) + (tr[k][0] > 0.5))
            if n:
                acts[k[len("active_"):]] = n
    m["limit_activations"] = acts
    m["torque_bound_samples"] = int(np.count_nonzero(tr["n_torque_bound"] > 0)) if (
        "n_torque_bound" in tr) else 0
    m["rate_limit"] = p.rate_limit
    m["limits_off"] = bounds(off, parts, p) if off is not None else {}
    m["fault_samples"] = int(np.count_nonzero(tr["fault"] != 0))
    return m


def limit_failure(m: dict[str, Any], rate_limit: float) -> str | None:
    """Why a run with limits did not hold them (the bounds of the module docstring), or None."""
    tol = 1e-9
    checks = (
        ("max_joint_violation", m["max_joint_violation"] > 0.0, "<= 0 rad"),
        ("max_velocity_ratio", m["max_velocity_ratio"] > 1.0 + tol, "<= 1"),
        ("max_torque_ratio", m["max_torque_ratio"] > 1.0 + tol, "<= 1"),
        ("max_torque_rate", m["max_torque_rate"] > rate_limit * (1.0 + tol), f"<= {rate_limit:g}"),
        ("min_distance_margin", m["min_distance_margin"] < 0.0, ">= 0 m"),
    )
    bad = [f"{k} = {m[k]:.4g} (must be {allowed})" for k, failed, allowed in checks if failed]
    return "a limit was not held: " + "; ".join(bad) if bad else None


def limits_off(exp: sch.Experiment) -> sch.Experiment:
    """The same experiment without its ``[limits]`` table (the comparison run)."""
    return exp.model_copy(update={"limits": None})


def channel_docs(nv: int = 7) -> dict[str, tuple[str, str]]:
    ch = multibody_channels(nv)
    ch.update({
        "e_hand_0": ("m", "hand error, world x (likewise _1, _2)"),
        "sigma_hand_0": ("m/s", "hand sliding variable, world x (likewise _1, _2)"),
        "active_q0_upper": ("1", "1 while the limit is active (likewise every limit: "
                            "q<j>_upper/lower, v<j>_upper/lower, elbow_floor, hand_base)"),
        "gap_q0_upper": ("rad", "the limit's measured gap s (x - b), <= 0 allowed (likewise)"),
        "n_limits_active": ("1", "number of active limits"),
        "n_torque_bound": ("1", "joints held at a torque bound (effort or rate)"),
        "rank_loss_limits": ("1", "directions lost by the limit level"),
        "limit_loss_hand": ("m/s^2", "|J P (tau - tau_free)|: what the limits took from the hand"),
        "limit_loss_posture": ("rad/s^2", "likewise for the posture"),
        "gap_true_elbow_floor": ("m", "true elbow height above elbow_floor"),
        "gap_true_hand_base": ("m", "true hand-base distance minus min_base_distance"),
        "q_3_limits_off": ("rad", "joint 4 of the run with the limits off (likewise q_1)"),
    })
    return ch


CHANNELS = channel_docs()


def finish(traj: Trajectory, exp: sch.Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """The comparison run with the limits off (table ``limits_off``) and the metrics."""
    o = preset_options(LimitsOptions, "panda-limits", options)
    off: Trajectory | None = None
    tables: dict[str, Trajectory] = {}
    if o.compare_limits_off and exp.limits is not None and exp.limits.enabled:
        off, _ = run_experiment(limits_off(exp), parts.base_dir, progress=progress)
        off.meta["limits"] = False
        tables["limits_off"] = off
        traj = traj.with_channels({"q_1_limits_off": off["q_1"], "q_3_limits_off": off["q_3"]})
    traj = traj.with_channels(distance_channels(traj, parts, o))
    traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items() if k in traj})
    traj.meta["preset_options"] = o.model_dump()
    metrics = compute_metrics(traj, parts, o, off)
    extra: dict[str, Any] = {}
    if exp.limits is not None and exp.limits.enabled:
        extra["failure"] = limit_failure(metrics, o.rate_limit)  # judged here (None: passed)
    return Finished(traj, metrics, dict(METRIC_SPECS), tables=tables, extra=extra)


def runs(options: dict[str, Any]) -> int:
    """Two simulations with the comparison run, else one."""
    return 2 if bool(options.get("compare_limits_off", True)) else 1


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """Joints 2 and 4 with and without limits against their bounds; the active limits and the
    hand error; the torques and their rate."""
    plt = pyplot()
    tr = result.trajectory
    s = decimate(tr.n)
    t = tr.t[s]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for j, c in ((1, "tab:blue"), (3, "tab:orange")):
        a1.plot(t, tr[f"q_{j}"][s], c, lw=1.2, label=f"q_{j} (limits)")
        if f"q_{j}_limits_off" in tr:
            a1.plot(t, tr[f"q_{j}_limits_off"][s], c, ls=":", lw=1.0, label=f"q_{j} (off)")
    a1.axhline(-1.7628, color="tab:blue", ls="--", lw=0.7)
    a1.axhline(-3.0718, color="tab:orange", ls="--", lw=0.7)
    a1.set_ylabel("joint [rad]")
    a1.set_title("panda-limits: joints 2 and 4 (dashed: URDF lower limits)")
    a1.legend(loc="lower left", fontsize=8)
    names = [k for k in tr if k.startswith("active_") and np.any(tr[k] > 0.5)]
    for i, k in enumerate(names):
        a2.step(t, tr[k][s] * 0.8 + i, where="post", lw=1.0)
    a2.set_yticks(range(len(names)), [k[len("active_"):] for k in names], fontsize=7)
    a2.set_ylabel("active limits")
    err = np.linalg.norm(tr.stack("e_hand"), axis=1)[s]
    a3.plot(t, err * 1e3, "k", lw=1.0, label="|hand error|")
    a3.set_ylabel("hand error [mm]")
    a3.set_xlabel("time [s]")
    a3.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    f1 = save(fig, outdir / "panda_limits_joints.png")
    fig, (b1, b2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    tau = tr.stack("tau")
    for j in range(tau.shape[1]):
        b1.plot(t, tau[s, j], lw=0.8, label=f"tau_{j}")
    b1.set_ylabel("torque [N m]")
    b1.legend(loc="upper right", fontsize=7, ncol=4)
    rate = np.vstack([np.zeros((1, tau.shape[1])), np.diff(tau, axis=0)]) / np.diff(
        tr.t, prepend=tr.t[0] - (tr.t[1] - tr.t[0]))[:, None]
    b2.plot(t, np.max(np.abs(rate), axis=1)[s], "tab:red", lw=0.8, label="max_j |tau_j'|")
    b2.set_ylabel("torque rate [N m/s]")
    b2.set_xlabel("time [s]")
    b2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    f2 = save(fig, outdir / "panda_limits_torque.png")
    return [f1, f2]


PRESET = Preset("panda-limits", finish, figures, CHANNELS, runs=runs,
                record_warnings=(RankLossWarning,))
