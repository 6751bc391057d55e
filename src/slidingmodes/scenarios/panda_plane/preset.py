"""Scenario ``panda-plane``: a virtual plane constraint above a hand task and a posture (Sec. III-D).

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export panda-plane`` writes); this module is its preset: the channels, the
metrics (for which it runs the experiment a second time without the observer) and the figures.

The 7-DOF Panda (example-robot-data, fingers locked) runs three strict priority levels at
T = 1 ms, like the paper's rig:

1. ``plane`` -- a virtual constraint phi = n . (p - p_0) = 0 keeping the hand TCP on a plane
   through its initial position, tilted by ``plane_tilt`` about the world x axis (eqs. (17)-(23));
2. ``hand``  -- the TCP position (3-D, in the plane-aligned axes t_1, t_2, n) tracks a path: a circle
   in the plane that starts ``start_offset`` away from the hand (a designed transient), and whose
   normal coordinate leaves the plane by ``leave_height`` during a segment (eq. (36), J_T = J N);
3. ``posture`` -- all seven joints toward the home configuration, in what null space is left.

The hand level's normal direction is the plane's own direction, so the hand level always loses
exactly one direction to the plane (the rank report names it: channel ``rank_loss_hand`` = 1 and a
:class:`~slidingmodes.errors.RankLossWarning`); the posture keeps the remaining 7 - 3 = 4
directions (``rank_loss_posture`` = 3, structural). While the path leaves the plane the hand gives
way along the normal and the plane holds. A push (``push_force`` along the normal, half-sine over
``push_duration``, unknown to the controller) moves the hand off the plane; the run is made twice,
with the joint-level disturbance observer of eq. (7) (previous-sample form for
``observer_bandwidth = inf``) and, by the preset, without it (the file's experiment with its
estimator replaced by the exact nominal model, no estimate), and ``push_peak_error`` reports both.

Metrics (from the true states): ``max_constraint_error`` (m) is the largest |phi| of the
observer run outside the push window, from push_start to push_start + push_duration + recovery_window;
the designed transients use the sampled reaching law's rate D' = -ln(1 - D T) / T (eq. (8):
sigma_{k+1} = (1 - D T) sigma_k) in e(t) = e_0 e^(-G t) + sigma_0 (e^(-D' t) - e^(-G t)) / (G - D').

Pass flags (a false one fails the run, exit 3; a flag whose samples the run lacks is left out):
the plane held outside the push (``max_constraint_error`` < 0.1 mm), the hand in the plane after
its transient (``in_plane_error_rms`` < 1 mm), the in-plane transient as designed (deviation
< 5 %), the recovery from the push as designed with the observer (< 10 %), torques at their
effort limits in under 1 % of the samples, and the shared "no chattering" flag.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import decimate, pyplot, save, shade
from slidingmodes.analysis.health import threshold_flags
from slidingmodes.analysis.metrics import BoolArray
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, FloatArray, MetricSpec
from slidingmodes.errors import RankLossWarning
from slidingmodes.experiment import schema as sch
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.build_run import run_experiment
from slidingmodes.experiment.built import Built
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.scenarios.multibody_common import multibody_channels

FILE = "panda-plane"


# ---------------------------------------------------------------------------------------------
# helpers shared with panda-contact
def designed_error(e0: float, ed0: float, G: float, D: float, t: FloatArray) -> FloatArray:
    """Solution of e'' + (G + D) e' + G D e = 0 with e(0) = e0, e'(0) = ed0 (G != D)."""
    s0 = G * e0 + ed0
    if abs(G - D) < 1e-9 * max(G, D):
        return (e0 + (ed0 + G * e0) * t) * np.exp(-G * t)
    return e0 * np.exp(-G * t) + s0 * (np.exp(-D * t) - np.exp(-G * t)) / (G - D)


def sampled_rate(D: float, T: float) -> float:
    """D' = -ln(1 - D T) / T, the continuous rate of the sampled law sigma_{k+1} = (1 - DT) sigma_k."""
    return -math.log(1.0 - D * T) / T


# ---------------------------------------------------------------------------------------------


def without_observer(exp: sch.Experiment) -> sch.Experiment:
    """The same experiment with the estimator replaced by the exact nominal model (no
    estimate): the comparison run of ``push_peak_error``."""
    ctrl = exp.controller.model_copy(update={"estimator": sch.ExactSpec(type="exact")})
    return exp.model_copy(update={"controller": ctrl})


class PlaneOptions(BaseModel):
    """``preset_options`` of the ``panda-plane`` preset (names and units of the parameters)."""

    model_config = ConfigDict(extra="forbid")
    T: float
    G_plane: float
    D_plane: float
    G_hand: float
    D_hand: float
    push_force: float
    push_start: float
    push_duration: float
    recovery_window: float
    leave_start: float
    leave_end: float
    leave_ramp: float
    transient_window: float
    compare_without_observer: bool = True


METRIC_SPECS = {
    "max_constraint_error": MetricSpec(
        "m", "max |phi| (hand off the plane), observer run, outside the push window"),
    "constraint_error_outside_push": MetricSpec(
        "m", "max |phi| outside the push window, {with_observer, without_observer}"),
    "push_peak_error": MetricSpec(
        "m", "max |phi| in the push window, {with_observer, without_observer}"),
    "push_reduction": MetricSpec("1", "push_peak_error without / with the observer"),
    "push_recovery_deviation": MetricSpec(
        "1", "max |phi - phi_designed| / max |phi_designed| after the push, from phi and phi' at "
        "its end (designed: poles -G_phi, -D'_phi), {with_observer, without_observer}"),
    "leave_constraint_error": MetricSpec(
        "m", "max |phi| while the path is off the plane (observer run)"),
    "leave_normal_error": MetricSpec(
        "m", "max |hand normal error| while the path is off the plane (the hand gives way)"),
    "rank_loss": MetricSpec("1", "largest number of directions lost per level {plane, hand, "
                            "posture}: hand 1 = its normal taken by the plane (the conflict)"),
    "rank_loss_fraction": MetricSpec("1", "fraction of samples with a loss, per level"),
    "in_plane_transient_deviation": MetricSpec(
        "1", "max |e_in-plane - e_designed| / max |e_designed| over the transient window"),
    "in_plane_error_rms": MetricSpec("m", "RMS in-plane hand error after the transient window"),
    "max_torque": MetricSpec("N m", "largest |tau_i| (observer run)"),
    "saturated_samples": MetricSpec("1", "samples with a torque at its effort limit"),
    "fault_samples": MetricSpec("1", "samples with a fault (command held)"),
}


def _windows(p: PlaneOptions, t: FloatArray) -> tuple[BoolArray, BoolArray]:
    push = (t >= p.push_start) & (t < p.push_start + p.push_duration + p.recovery_window)
    if p.push_force == 0.0:
        push = np.zeros_like(t, dtype=bool)
    leave = (t >= p.leave_start) & (t < p.leave_end + p.leave_ramp)
    return push, leave


def _recovery_deviation(tr: Trajectory, p: PlaneOptions) -> float:
    t = tr.t
    t_end = p.push_start + p.push_duration
    k = int(np.searchsorted(t, t_end))
    mask = (t >= t_end) & (t < t_end + p.recovery_window)
    if p.push_force == 0.0 or k >= t.size or not mask.any():
        return math.nan
    phi = tr["e_plane_0"]
    sig = tr["sigma_plane"]
    Dp = sampled_rate(p.D_plane, p.T)
    des = designed_error(phi[k], sig[k] - p.G_plane * phi[k], p.G_plane, Dp, t[mask] - t[k])
    scale = float(np.max(np.abs(des)))
    return float(np.max(np.abs(phi[mask] - des)) / scale) if scale > 0 else math.nan


def compute_metrics(tr: Trajectory, p: PlaneOptions, other: Trajectory | None) -> dict[str, Any]:
    """The metrics of the module docstring (``tr``: observer run, ``other``: without; ``p``: the
    gains, windows and push of :class:`PlaneOptions`, SI units)."""
    t = tr.t
    push, leave = _windows(p, t)
    phi = tr["e_plane_0"]
    m: dict[str, Any] = {"max_constraint_error": mt.max_abs(phi, ~push)}
    outside = {"with_observer": m["max_constraint_error"]}
    peak = {"with_observer": mt.max_abs(phi, push)}
    rec = {"with_observer": _recovery_deviation(tr, p)}
    if other is not None:
        po = other["e_plane_0"]
        outside["without_observer"] = mt.max_abs(po, ~push)
        peak["without_observer"] = mt.max_abs(po, push)
        rec["without_observer"] = _recovery_deviation(other, p)
    m["constraint_error_outside_push"] = outside
    m["push_peak_error"] = peak
    m["push_reduction"] = (
        peak["without_observer"] / peak["with_observer"]
        if other is not None and peak["with_observer"] > 0 else math.nan
    )
    m["push_recovery_deviation"] = rec
    m["leave_constraint_error"] = mt.max_abs(phi, leave & ~push)
    m["leave_normal_error"] = mt.max_abs(tr["e_hand_2"], leave)
    m["rank_loss"] = {lv: int(np.max(tr[f"rank_loss_{lv}"])) for lv in ("plane", "hand", "posture")}
    m["rank_loss_fraction"] = {
        lv: float(np.mean(tr[f"rank_loss_{lv}"] > 0)) for lv in ("plane", "hand", "posture")
    }
    # in-plane designed transient (both in-plane axes)
    win = t < p.transient_window
    Dh = sampled_rate(p.D_hand, p.T)
    dev = 0.0
    scale = 0.0
    for i in (0, 1):
        e = tr[f"e_hand_{i}"]
        ed0 = tr[f"sigma_hand_{i}"][0] - p.G_hand * e[0]
        des = designed_error(e[0], ed0, p.G_hand, Dh, t[win])
        dev = max(dev, float(np.max(np.abs(e[win] - des))))
        scale = max(scale, float(np.max(np.abs(des))))
    m["in_plane_transient_deviation"] = dev / scale if scale > 0 else math.nan
    after = (~win) & ~push
    m["in_plane_error_rms"] = mt.rms(np.hypot(tr["e_hand_0"], tr["e_hand_1"]), after)
    tau = tr.stack("tau")
    m["max_torque"] = float(np.max(np.abs(tau)))
    m["saturated_samples"] = int(np.count_nonzero(tr["saturated"] > 0.5))
    m["fault_samples"] = int(np.count_nonzero(tr["fault"] != 0))
    return m


#: the pass flags' thresholds: the plane held to 0.1 mm outside the push (the default run: 99 nm;
#: deployed at 1 ms over UDP: 18 um), the hand in the plane to 1 mm RMS after its transient
#: (0.28 um), the designed transients to 5 % (in-plane: 0.04 %) and 10 % (push recovery with the
#: observer: 1.1 %), torques at their effort limits in under 1 % of the samples (none)
PLANE_HELD, IN_PLANE_RMS, TRANSIENT_DEV, RECOVERY_DEV, SATURATED = 1e-4, 1e-3, 0.05, 0.10, 0.01


def pass_flags(m: dict[str, Any], n_samples: int) -> dict[str, bool]:
    """What a bench engineer checks on this run (module docstring), from the metrics ``m``; a
    flag whose samples the run does not have (no push, no transient) is left out."""
    return threshold_flags(m, [
        ("max_constraint_error < 0.1 mm", lambda v: v < PLANE_HELD),
        ("in_plane_error_rms < 1 mm", lambda v: v < IN_PLANE_RMS),
        ("in_plane_transient_deviation < 0.05", lambda v: v < TRANSIENT_DEV),
        ("push_recovery_deviation.with_observer < 0.1", lambda v: v < RECOVERY_DEV),
        ("saturated_samples < 1 % of the samples", lambda v: v < SATURATED * max(n_samples, 1)),
    ])


def designed_in_plane(tr: Trajectory, p: PlaneOptions) -> FloatArray:
    """The designed in-plane transient (n, 2) for the whole run (for figures)."""
    t = tr.t
    Dh = sampled_rate(p.D_hand, p.T)
    cols = []
    for i in (0, 1):
        e = tr[f"e_hand_{i}"]
        cols.append(designed_error(e[0], tr[f"sigma_hand_{i}"][0] - p.G_hand * e[0],
                                   p.G_hand, Dh, t))
    return np.column_stack(cols)


def channel_docs(nv: int = 7) -> dict[str, tuple[str, str]]:
    ch = multibody_channels(nv)
    ch.update({
        "e_plane_0": ("m", "plane error phi = n . (p - p_0) (the virtual constraint)"),
        "sigma_plane": ("m/s", "plane sliding variable G_phi phi + phi'"),
        "rank_loss_plane": ("1", "directions lost by the plane level (0)"),
        "e_hand_0": ("m", "hand error along t_1 (in plane)"),
        "e_hand_1": ("m", "hand error along t_2 (in plane)"),
        "e_hand_2": ("m", "hand error along the normal n (gives way to the plane)"),
        "ref_hand_2": ("m", "path normal coordinate (leaves the plane in the leave segment)"),
        "sigma_hand_0": ("m/s", "hand sliding variable, axis t_1 (likewise _1, _2)"),
        "rank_loss_hand": ("1", "directions lost by the hand level (1: the plane's normal)"),
        "F_push_0": ("N", "push force, world x (likewise _1, _2)"),
        "e_plane_0_without_observer": ("m", "plane error phi of the run without the observer"),
    })
    return ch


CHANNELS = channel_docs()

def finish(traj: Trajectory, exp: sch.Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """The comparison run without the observer (the same experiment, estimator replaced; kept as
    the table ``without_observer``), the channel documentation and the metrics of both runs."""
    o = preset_options(PlaneOptions, "panda-plane", options)
    other: Trajectory | None = None
    tables: dict[str, Trajectory] = {}
    if o.compare_without_observer:
        other, _ = run_experiment(without_observer(exp), parts.base_dir, progress=progress)
        other.meta["observer"] = False
        other.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items() if k in other})
        traj = traj.with_channels({"e_plane_0_without_observer": other["e_plane_0"]})
        tables["without_observer"] = other
    traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items() if k in traj})
    traj.meta["observer"] = True
    traj.meta["preset_options"] = o.model_dump()
    metrics = compute_metrics(traj, o, other)
    metrics["pass"] = pass_flags(metrics, traj.n)
    specs = dict(METRIC_SPECS)
    for flag in metrics["pass"]:
        specs[f"pass.{flag}"] = MetricSpec("1", f"pass flag: {flag}")
    return Finished(traj, metrics, specs, tables=tables)


def runs(options: dict[str, Any]) -> int:
    """Two simulations with the comparison run, else one."""
    return 2 if bool(options.get("compare_without_observer", True)) else 1


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """|phi| with and without the observer; the hand's in-plane error against its designed
    transient, its normal error and the rank report."""
    plt = pyplot()
    tr = result.trajectory
    p = PlaneOptions(**tr.meta["preset_options"])
    s = decimate(tr.n)
    t = tr.t[s]
    push, leave = _windows(p, tr.t)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.semilogy(t, np.abs(tr["e_plane_0"][s]) + 1e-12, "tab:blue", lw=1, label="with observer")
    if "e_plane_0_without_observer" in tr:
        ax.semilogy(t, np.abs(tr["e_plane_0_without_observer"][s]) + 1e-12, "tab:red", lw=1,
                    label="without observer")
    ax.axhline(1e-5, color="k", ls="--", lw=0.8, label="1e-5 m")
    shade(ax, t, push[s], label="push window")
    shade(ax, t, leave[s], color="tab:green", label="path off the plane")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|plane error phi| [m]")
    ax.set_title("panda-plane: the virtual constraint (highest priority)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    f1 = save(fig, outdir / "panda_plane_constraint.png")

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    des = designed_in_plane(tr, p)[s]
    for i, c in ((0, "tab:blue"), (1, "tab:orange")):
        a1.plot(t, tr[f"e_hand_{i}"][s] * 1e3, c, lw=1.2, label=f"e along t_{i + 1}")
        a1.plot(t, des[:, i] * 1e3, "k--", lw=0.8)
    a1.set_ylabel("in-plane error [mm]")
    a1.set_title("hand task: in-plane error and its designed transient (dashed)")
    a1.legend(loc="upper right", fontsize=8)
    a2.plot(t, tr["e_hand_2"][s] * 1e3, "tab:green", lw=1.2, label="normal error (gives way)")
    shade(a2, t, leave[s], color="tab:green")
    a2.set_ylabel("normal error [mm]")
    a2.legend(loc="upper right", fontsize=8)
    a3.step(t, tr["rank_loss_hand"][s], "tab:red", where="post", label="rank_loss_hand")
    a3.step(t, tr["rank_loss_posture"][s], "tab:purple", where="post",
            label="rank_loss_posture")
    a3.set_ylabel("lost directions")
    a3.set_xlabel("time [s]")
    a3.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    f2 = save(fig, outdir / "panda_plane_hand.png")
    return [f1, f2]


PRESET = Preset("panda-plane", finish, figures, CHANNELS, runs=runs,
                record_warnings=(RankLossWarning,))
