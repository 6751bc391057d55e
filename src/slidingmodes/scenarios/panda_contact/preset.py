"""Scenario ``panda-contact``: the hand comes down onto a table, presses with a force that follows a
reference and slides along a line (Sec. II-C at task level, Sec. III-C/D for the priorities).

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export panda-contact`` writes); this module is its preset: the channels, the
metrics and the figure.

The 7-DOF Panda (fingers locked) runs at T = 1 ms with three strict priority levels:

1. ``contact`` -- the TCP position in the axes (x, y, -n) (the third axis points into the table) as a
   combined interaction manifold (eq. (12) case 3, :class:`CompliantForceTracking`): in free
   motion every axis tracks its position reference (the approach comes down to ``approach_depth``
   below the surface); once contact is detected (normal force >= ``f_on``) the normal axis follows
   the force manifold sigma = x_n' + eta_F D_F (f_n - f_ref) with f_ref = ``force_ref`` +
   ``force_amplitude`` sin(2 pi ``force_frequency`` t); x (along the line) tracks the slide with the
   compliance Gamma_x = ``compliance`` (it gives way to the table friction, designed
   G e + e' = -Gamma g), y tracks its line without compliance;
2. ``orientation`` -- the TCP orientation held at its home orientation (SO(3) log, 3-D);
3. ``posture`` -- the joints toward home in the one direction left.

Controller: eq. (8) with the previous-sample equivalent-control estimate (it measures the contact
force's rate and the friction), joint torques clipped at the Panda's effort limits.

``backend`` (``simulation.backend`` of the file): ``"analytic"`` simulates the table as the
unilateral spring-damper of :class:`~slidingmodes.sim.multibody_world.MultibodyWorld`
(tau_r = J^T F, viscous tangential friction); ``"mujoco"`` runs the *same controller object* on
MuJoCo's contact physics (:class:`~slidingmodes.sim.mujoco_backend.MujocoPandaWorld`, imported
when the world is built). Both give the signals ``q``, ``v``, ``F_e``, ``p_ee``; the metrics use
only those and the controller's channels.

Metrics after the contact transient (from first contact + ``settle_time``): the RMS normal-force
error (relative to the mean force reference), the tangential tracking error (x and y) and
``max_constraint_error`` (m), the largest cross-track error |e_y| from contact on (the hand stays
on its line).

Pass flags (a false one fails the run, exit 3; a flag whose samples the run lacks -- no contact
yet -- is left out): the normal force tracked (``force_error_rms_relative`` < 2 %), the hand on
its path in contact (``tangential_error_max`` < 1 mm, the designed compliance included), on its
line (``max_constraint_error`` < 1 mm), the orientation held (< 0.01 rad), the contact made once
and kept (1 mode switch), torques at their effort limits in under 1 % of the samples, and the
shared "no chattering" flag.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from slidingmodes.analysis import chatter
from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import decimate, pyplot, save, shade
from slidingmodes.analysis.health import threshold_flags
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, FloatArray, MetricSpec
from slidingmodes.errors import ConfigError, RankLossWarning
from slidingmodes.experiment.build_checks import preset_options
from slidingmodes.experiment.built import Built, BuiltRun
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment
from slidingmodes.scenarios.multibody_common import multibody_channels

FILE = "panda-contact"
BACKENDS = ("analytic", "mujoco")
#: mode runs shorter than this [s] are not counted as switches (contact bounces, noise)
MIN_MODE = 5e-3




class ContactOptions(BaseModel):
    """``preset_options`` of the ``panda-contact`` preset (names and units of the parameters)."""

    model_config = ConfigDict(extra="forbid")
    settle_time: float = 0.5
    G: float = 20.0
    compliance: float = 2e-3
    backend: Literal["analytic", "mujoco"] = "analytic"


METRIC_SPECS = {
    "contact_time": MetricSpec("s", "first detection of the contact (mode switch)"),
    "mode_switches": MetricSpec("1", "number of free/contact switches that last at least 5 ms "
                                "(shorter runs of either mode are not counted)"),
    "peak_force": MetricSpec("N", "largest normal force f_n = -n . F_e"),
    "force_error_rms": MetricSpec("N", "RMS(f_n - f_ref) after contact + settle_time"),
    "force_error_rms_relative": MetricSpec("1", "force_error_rms / mean f_ref (target < 0.02)"),
    "force_error_max": MetricSpec("N", "max |f_n - f_ref| after contact + settle_time"),
    "tangential_error_rms": MetricSpec("m", "RMS |(e_x, e_y)| after contact + settle_time"),
    "tangential_error_max": MetricSpec("m", "max |(e_x, e_y)| after contact + settle_time "
                                       "(target < 1 mm; e_x includes the designed compliance)"),
    "max_constraint_error": MetricSpec("m", "max cross-track |e_y| from contact on (the line)"),
    "compliance_deviation": MetricSpec(
        "m", "max |e_x - e_x,designed| after contact + settle_time, e_x,designed from "
        "G e + e' = -Gamma g_x with the measured g_x"),
    "compliance_offset_max": MetricSpec("m", "largest designed compliant deviation |e_x,designed|"),
    "orientation_error_max": MetricSpec("rad", "max |orientation error| after contact"),
    "max_torque": MetricSpec("N m", "largest |tau_i|"),
    "saturated_samples": MetricSpec("1", "samples with a torque at its effort limit"),
    "fault_samples": MetricSpec("1", "samples with a fault (command held)"),
}


def designed_compliance(t: FloatArray, g: FloatArray, G: float, gamma: float,
                        e0: float) -> FloatArray:
    """e from e' = -G e - gamma g(t) (exact for g piecewise linear between samples)."""
    e = np.empty_like(g)
    e[0] = e0
    for k in range(1, g.size):
        h = t[k] - t[k - 1]
        a = math.exp(-G * h)
        # exact discretization with g linear on [t_{k-1}, t_k]
        b0 = (1.0 - a) / G
        b1 = (h - b0) / (G * h) if h > 0 else 0.0
        u0, u1 = -gamma * g[k - 1], -gamma * g[k]
        e[k] = a * e[k - 1] + b0 * u0 + b1 * (u1 - u0)
    return e


def compute_metrics(tr: Trajectory, p: ContactOptions, normal: FloatArray) -> dict[str, Any]:
    """The metrics of the module docstring; ``p``: settle_time [s], G [1/s], compliance
    [(m/s)/N] (the parameters or :class:`ContactOptions`); ``normal``: the table normal (3,)."""
    t = tr.t
    mode = tr["contact_contact"]
    fn = -(tr.stack("F_e") @ normal)
    fref = tr["f_ref_contact_0"]
    inc = mode > 0.5
    t_c = float(t[np.argmax(inc)]) if inc.any() else math.nan
    after = (t >= t_c + p.settle_time) if inc.any() else np.zeros_like(t, dtype=bool)
    ex, ey = tr["e_contact_0"], tr["e_contact_1"]
    et = np.hypot(ex, ey)
    m: dict[str, Any] = {
        "contact_time": t_c,
        "mode_switches": chatter.count_switches(mode, t=t, min_duration=MIN_MODE),
        "peak_force": float(np.max(fn)),
        "force_error_rms": mt.rms(fn - fref, after),
        "force_error_max": mt.max_abs(fn - fref, after),
    }
    mean_ref = float(np.mean(fref[after])) if after.any() else math.nan
    m["force_error_rms_relative"] = m["force_error_rms"] / mean_ref if after.any() else math.nan
    m["tangential_error_rms"] = mt.rms(et, after)
    m["tangential_error_max"] = mt.max_abs(et, after)
    m["max_constraint_error"] = mt.max_abs(ey, t >= t_c) if inc.any() else math.nan
    if inc.any():
        k0 = int(np.argmax(inc))
        des = designed_compliance(t[k0:], tr["g_contact_0"][k0:], p.G, p.compliance, ex[k0])
        full = np.full_like(ex, math.nan)
        full[k0:] = des
        m["compliance_deviation"] = mt.max_abs(ex - full, after)
        m["compliance_offset_max"] = mt.max_abs(full, after)
    else:
        m["compliance_deviation"] = math.nan
        m["compliance_offset_max"] = math.nan
    eo = np.linalg.norm(tr.stack("e_orientation"), axis=1)
    m["orientation_error_max"] = mt.max_abs(eo, t >= t_c) if inc.any() else mt.max_abs(eo)
    m["max_torque"] = float(np.max(np.abs(tr.stack("tau"))))
    m["saturated_samples"] = int(np.count_nonzero(tr["saturated"] > 0.5))
    m["fault_samples"] = int(np.count_nonzero(tr["fault"] != 0))
    return m


#: the pass flags' thresholds (the default run, analytic / MuJoCo: 0.48 % / 0.47 %, 0.19 mm,
#: 3.5 um, 8.0e-5 rad, no saturated sample; deployed at T = 4 ms: 0.64 %)
FORCE_RMS_REL, PATH_MAX, LINE_MAX, ORIENTATION_MAX, SATURATED = 0.02, 1e-3, 1e-3, 0.01, 0.01


def pass_flags(m: dict[str, Any], n_samples: int) -> dict[str, bool]:
    """What a bench engineer checks on this run (module docstring), from the metrics ``m``."""
    flags = threshold_flags(m, [
        ("force_error_rms_relative < 0.02", lambda v: v < FORCE_RMS_REL),
        ("tangential_error_max < 1 mm", lambda v: v < PATH_MAX),
        ("max_constraint_error < 1 mm", lambda v: v < LINE_MAX),
        ("saturated_samples < 1 % of the samples", lambda v: v < SATURATED * max(n_samples, 1)),
    ])
    if math.isfinite(m["contact_time"]):  # in contact at some time: then once, and kept
        flags.update(threshold_flags(m, [
            ("orientation_error_max < 0.01 rad", lambda v: v < ORIENTATION_MAX),
            ("mode_switches = 1 (contact made once and kept)", lambda v: v == 1)]))
    return flags


def channel_docs(nv: int = 7) -> dict[str, tuple[str, str]]:
    ch = multibody_channels(nv)
    ch.update({
        "e_contact_0": ("m", "tangential error along the line (x), includes the compliance"),
        "e_contact_1": ("m", "cross-track error (y)"),
        "e_contact_2": ("m", "position error into the table (-z; only meaningful in free motion)"),
        "ref_contact_0": ("m", "position reference along x (likewise _1 y, _2 depth -z)"),
        "g_contact_0": ("N", "measured force along x (friction; likewise _1 y, _2 normal f_n)"),
        "f_ref_contact_0": ("N", "normal-force reference f_ref"),
        "contact_contact": ("1", "mode: 0 free motion, 1 contact (force tracking on the normal)"),
        "sigma_contact_0": ("m/s", "contact-level sliding variable, axis x (likewise _1, _2)"),
        "e_orientation_0": ("rad", "orientation error log3(R R_0^T), x (likewise _1, _2)"),
        "rank_loss_contact": ("1", "directions lost by the contact level (0)"),
        "rank_loss_orientation": ("1", "directions lost by the orientation level (0)"),
        "F_e_meas_0": ("N", "measured contact force (as the controller saw it), x (_1, _2)"),
    })
    return ch


CHANNELS = channel_docs()


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """Channel documentation and the metrics; the table and backend are kept in the
    trajectory's meta (for the figure) and in the run's extra."""
    o = preset_options(ContactOptions, "panda-contact", options)
    tb = parts.table if isinstance(parts, BuiltRun) else None
    if tb is None:
        raise ConfigError("preset 'panda-contact' needs a table in [[environment]]")
    traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items() if k in traj})
    traj.meta.update({"backend": o.backend, "table_point": tb.point.tolist(),
                      "table_normal": tb.normal.tolist(), "G": o.G, "compliance": o.compliance})
    metrics = compute_metrics(traj, o, tb.normal)
    metrics["pass"] = pass_flags(metrics, traj.n)
    specs = dict(METRIC_SPECS)
    for flag in metrics["pass"]:
        specs[f"pass.{flag}"] = MetricSpec("1", f"pass flag: {flag}")
    extra = {"backend": o.backend, "table_point": tb.point.tolist()}
    return Finished(traj, metrics, specs, extra=extra)


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """Normal force and its reference, tangential errors against the compliance design, TCP
    height against the table."""
    plt = pyplot()
    tr = result.trajectory
    meta = tr.meta
    backend = meta.get("backend", "analytic")
    G = float(meta.get("G", 20.0))
    gamma = float(meta.get("compliance", 0.0))
    s = decimate(tr.n)
    t = tr.t[s]
    mode = tr["contact_contact"][s] > 0.5
    fn = -tr["F_e_2"][s]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    a1.plot(t, fn, "tab:red", lw=1.2, label="normal force $f_n$")
    a1.plot(t, np.where(mode, tr["f_ref_contact_0"][s], np.nan), "k--", lw=1,
            label="$f_{ref}$ (in contact)")
    shade(a1, t, mode, label="contact mode")
    a1.set_ylabel("force [N]")
    a1.set_title(f"panda-contact ({backend}): force tracking, compliant slide, posture")
    a1.legend(loc="lower right", fontsize=8)
    a2.plot(t, tr["e_contact_0"][s] * 1e3, "tab:blue", lw=1.2, label="$e_x$ (compliant)")
    a2.plot(t, -gamma * tr["g_contact_0"][s] / G * 1e3, "k:", lw=1,
            label=r"$-\Gamma g_x / G$ (quasi-static design)")
    a2.plot(t, tr["e_contact_1"][s] * 1e3, "tab:orange", lw=1.2, label="$e_y$ (cross-track)")
    a2.set_ylabel("tangential error [mm]")
    a2.legend(loc="lower right", fontsize=8)
    a3.plot(t, tr["p_ee_2"][s] * 1e3, "tab:green", lw=1.2, label="TCP height")
    surf = float((meta.get("table_point") or [0.0, 0.0, 0.0])[2]) * 1e3
    a3.axhline(surf, color="k", lw=0.8, label="table surface")
    a3.set_ylabel("[mm]")
    a3.set_xlabel("time [s]")
    a3.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return [save(fig, outdir / "panda_contact.png")]


PRESET = Preset("panda-contact", finish, figures, CHANNELS,
                record_warnings=(RankLossWarning,))
