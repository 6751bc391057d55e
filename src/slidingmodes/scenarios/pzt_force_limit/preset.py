"""Scenario ``pzt-force-limit``: the paper's PZT experiment (Sec. II-D, Fig. 1; physics notes C).

The experiment itself is the file ``experiment.toml`` beside this module (what
``slidingmodes export pzt-force-limit`` writes); this module is its preset: the channels of
Fig. 1, the metrics of physics notes C.4 and the figure.

A PSt150/5/60 stack tracks x_r = 20 + cos(0.5 t) um. From t = 2 pi s a load cell (a unilateral
spring at x_e = 19.3 um, k_e = 10 N/um) is in the way. Position tracking would press it with
k_e (21 - 19.3) um = 17 N; with the force limit F_r = 11.5 N the controller switches to the force
manifold and the position gives way by about 0.55 um, then returns to position tracking when the
reference retracts. With F_r = 22.5 N the limit is never reached. The controller is eq. (8) with
Psi = D sigma, the previous-sample equivalent-control estimate, the nominal stiffness fed forward,
voltages clipped to the amplifier range.

Pass flags (physics notes C.4, what a bench engineer checks): each flag is a criterion with its
threshold in its name; a flag whose samples do not exist in the run (no free motion before the
contact, never force-limited) is left out, not passed:

* free motion, t in [0.5, 2 pi) s: RMS(x - x_r) < 5 nm; in a run whose free motion ends
  before 1 s (``duration`` or ``contact_time`` < 1 s) from t = 0 (the stack starts at rest on
  its reference: 0.16 nm RMS over [0, 0.5) s at the defaults), so a short run is judged too;
* position mode in contact (t >= contact_time + 0.5 s): RMS(x - x_r) < 10 nm;
* the force limit held: max F_e <= F_r + 0.1 N over the whole run (true force; the C.4
  overshoot bound with sensor noise, 20 times the noise-free one);
* while limited (5 ms after each entry excluded): RMS |F_e - F_r| < 1 mN, or < 20 mN with
  sensor noise (C.4 item 2);
* 2 mode switches per contact cycle when the limit is reached (a last cycle cut by the end of
  the run may have 1 or 0), none when it is never reached;
* "no chattering (chattering index < 5 /s, every actuator)": added here from the actuator
  health (:func:`slidingmodes.analysis.chatter.add_actuator_health`, the flag every scenario
  with pass flags gets). It is shown but does not fail a run with sensor noise (the index
  scores the noise's jitter of the voltage, 21 /s with 1 nm / 10 mN: about 8 mV a sample)
  unless the voltage chatters at its bound (at the clip in >= 5 % of the samples, >= 20 sweeps
  of its range and >= 5 a second). A run shorter than 0.4 s (where one smooth stroke scores
  1 / duration, 5 /s for a 0.2 s run) has "no chattering at the bound (...)" instead, judged.

:func:`failure` turns false flags into the reason of a failed run (exit 3, run.json says why).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from slidingmodes.analysis import chatter
from slidingmodes.analysis import metrics as mt
from slidingmodes.analysis.figures import decimate, pyplot, save, shade
from slidingmodes.core.results import RunResult
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.core.types import ChannelSpec, FloatArray, MetricSpec
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.build_parts import reference
from slidingmodes.experiment.built import Built
from slidingmodes.experiment.presets import Finished, Preset
from slidingmodes.experiment.scenario import ProgressFn
from slidingmodes.experiment.schema import Experiment, ForceLimitedSpec

TWO_PI = 2.0 * math.pi
#: contact cycles: true F_e above CONTACT_ON [N] starts one, below CONTACT_OFF [N] ends it (the
#: band exceeds the ~0.06 N peak-to-peak that 1 nm / 10 mN sensor noise gives F_e); events and
#: gaps shorter than MIN_EVENT [s] do not count (mode switches too)
CONTACT_ON, CONTACT_OFF, MIN_EVENT = 0.1, 0.02, 5e-3
#: free-motion window: from FREE_START [s]; from t = 0 when the free motion (the run, or the time
#: before the contact) ends before SHORT_FREE [s], so that a short run's tracking is judged too
FREE_START, SHORT_FREE = 0.5, 1.0




METRIC_SPECS = {
    "rms_error_free": MetricSpec("m", "RMS(x - x_r), free motion t in [0.5, 2 pi) s (true x); "
                                 "from t = 0 when the free motion ends before 1 s"),
    "max_error_free": MetricSpec("m", "max |x - x_r|, free motion t in [0.5, 2 pi) s (from "
                                 "t = 0 when it ends before 1 s)"),
    "rms_error_position_contact": MetricSpec(
        "m", "RMS(x - x_r) in position mode, t >= contact_time + 0.5 s, without the 10 ms after "
        "each force-to-position switch"),
    "max_error_position_contact": MetricSpec("m", "max |x - x_r| over the same samples"),
    "mode_switches": MetricSpec("1", "number of switches of the force-limit mode that last at "
                                "least 5 ms (shorter runs of either mode are not counted)"),
    "contact_cycles": MetricSpec("1", "number of contact intervals, t >= contact_time: true F_e "
                                 "above 0.1 N starts one, below 0.02 N ends it (hysteresis), "
                                 "gaps and intervals shorter than 5 ms do not count"),
    "switches_per_cycle": MetricSpec("1", "mode switches per contact cycle"),
    "samples_force_mode": MetricSpec("1", "control samples spent in force mode"),
    "rms_force_error_limited": MetricSpec(
        "N", "RMS(F_e - F_r) while force-limited, without the 5 ms after each entry"),
    "max_force_error_limited": MetricSpec("N", "max |F_e - F_r| over the same samples"),
    "force_overshoot": MetricSpec("N", "max(F_e - F_r) over all force-mode samples"),
    "max_giveway": MetricSpec("m", "largest x_r - x while force-limited (the path gives way)"),
    "max_F_e": MetricSpec("N", "largest contact force"),
    "u_min_used": MetricSpec("V", "lowest applied voltage"),
    "u_max_used": MetricSpec("V", "highest applied voltage"),
    "saturated_samples": MetricSpec("1", "samples with the voltage clipped"),
    "fault_samples": MetricSpec("1", "samples with a sensor or command fault (command held)"),
    "pass": MetricSpec("1", "criteria of physics notes C.4 (true = met; module docstring); a run "
                       "with a false flag has failed"),
}


def compute_metrics(traj: Any, F_r: float, contact_time: float) -> dict[str, Any]:
    """The metrics of physics notes C.4 from the trajectory (true x and F_e)."""
    t = traj["t"]
    e = traj["x"] - traj["x_ref"]
    fm = traj["force_mode"] > 0.5
    Fe = traj["F_e"]
    free_end = min(contact_time, TWO_PI)
    free_start = FREE_START if min(free_end, float(t[-1]) if t.size else 0.0) >= SHORT_FREE else 0.0
    free = (t >= free_start) & (t < free_end)
    step = np.diff(fm.view(np.int8))  # +1 where the limit is entered, -1 where it is left
    entries = t[1:][step == 1]
    exits = t[1:][step == -1]
    limited = fm & mt.exclude_after(t, entries, 5e-3)
    pos2 = (~fm) & (t >= contact_time + 0.5) & mt.exclude_after(t, exits, 10e-3)
    late = mt.at_or_after(t, contact_time)
    cycles = chatter.count_events(Fe[late], CONTACT_ON, CONTACT_OFF, t=t[late],
                                  min_duration=MIN_EVENT)
    switches = chatter.count_switches(traj["force_mode"], t=t, min_duration=MIN_EVENT)
    # each selection taken once for its RMS and its maximum
    e_free, e_pos2, f_limited = e[free], e[pos2], Fe[limited] - F_r
    m: dict[str, Any] = {
        "rms_error_free": mt.rms(e_free),
        "max_error_free": mt.max_abs(e_free),
        "rms_error_position_contact": mt.rms(e_pos2),
        "max_error_position_contact": mt.max_abs(e_pos2),
        "mode_switches": switches,
        "contact_cycles": cycles,
        "switches_per_cycle": switches / cycles if cycles else 0.0,
        "samples_force_mode": int(np.count_nonzero(fm)),
        "rms_force_error_limited": mt.rms(f_limited),
        "max_force_error_limited": mt.max_abs(f_limited),
        "force_overshoot": float(np.max(Fe[fm] - F_r)) if fm.any() else math.nan,
        "max_giveway": float(np.max(-e[fm])) if fm.any() else math.nan,
        "max_F_e": float(np.max(Fe)),
        "u_min_used": float(np.min(traj["u"])),
        "u_max_used": float(np.max(traj["u"])),
        "saturated_samples": int(np.count_nonzero(traj["saturated"] > 0.5)),
        "fault_samples": int(np.count_nonzero(traj["fault"] != 0)),
    }
    return m


# ---- pass flags ----------------------------------------------------------------------
#: allowed excess of the true contact force over F_r [N]
FORCE_TOLERANCE = 0.1


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(float(v))


def pass_flags(m: Mapping[str, Any], F_r: float, noise: float,
               channels: Mapping[str, FloatArray],
               actuators: dict[str, dict[str, float]] | None = None) -> dict[str, bool]:
    """The flags of the module docstring from the metrics ``m`` of compute_metrics, the limit
    ``F_r`` [N], the sensors' noise (> 0: noisy) and the trajectory's channels (``actuators``:
    their chatter.actuator_health, when computed already)."""
    flags: dict[str, bool] = {}
    if _finite(m["rms_error_free"]):
        flags["rms_error_free < 5 nm"] = bool(m["rms_error_free"] < 5e-9)
    if _finite(m["rms_error_position_contact"]):
        flags["rms_error_position_contact < 10 nm"] = bool(m["rms_error_position_contact"] < 1e-8)
    flags[f"force limit held (max F_e <= F_r + {FORCE_TOLERANCE:g} N)"] = bool(
        m["max_F_e"] <= F_r + FORCE_TOLERANCE)
    if _finite(m["rms_force_error_limited"]):
        bound, label = (0.02, "20 mN") if noise > 0 else (1e-3, "1 mN")
        flags[f"rms_force_error_limited < {label}"] = bool(m["rms_force_error_limited"] < bound)
    if m["samples_force_mode"] > 0:
        n = 2 * m["contact_cycles"]
        ends_in_contact = "F_e" in channels and float(channels["F_e"][-1]) > CONTACT_OFF
        allowed = {n, n - 1, n - 2} if ends_in_contact else {n}  # the last cycle cut by the end
        flags["2 mode switches per contact cycle"] = bool(
            m["contact_cycles"] > 0 and m["mode_switches"] in allowed)
    else:
        flags["no mode switch (never limited)"] = bool(m["mode_switches"] == 0)
    probe: dict[str, Any] = {"pass": flags}
    chatter.add_actuator_health(probe, {}, channels, actuators)  # "no chattering" joins flags
    return flags


SHORTEST_CHATTER_RUN = chatter.SHORTEST_CHATTER_RUN


def failure(m: Mapping[str, Any], duration: float = math.inf, noisy: bool = False) -> str | None:
    """The reason of a failed run from its false flags and the measured values, or None. The
    no-chattering flag is shown but not judged in a run with sensor noise (the shared index then
    scores the noise's jitter of the command: 21 /s with 1 nm / 10 mN, about 8 mV a sample),
    unless the voltage chatters at its bound (chatter.chatters_at_bound); a run shorter than
    :data:`SHORTEST_CHATTER_RUN` has chatter.BOUND_CHATTER_FLAG instead, judged."""
    flags = m.get("pass", {})
    at_bound = any(chatter.chatters_at_bound(h, duration)
                   for h in m.get("actuators", {}).values())
    skip = (duration < SHORTEST_CHATTER_RUN or noisy) and not at_bound
    bad = [k for k, ok in flags.items() if not ok and not (k == chatter.NO_CHATTER_FLAG and skip)]
    if not bad:
        return None
    ci = max((h["chattering_index"] for h in m.get("actuators", {}).values()), default=0.0)
    tracking = "".join(f"{label} = {m[k] * 1e9:.3g} nm, " for k, label in (
        ("rms_error_free", "RMS error free"), ("rms_error_position_contact",
                                               "RMS error in contact")) if _finite(m.get(k)))
    measured = (f"{tracking}max F_e = {m['max_F_e']:.4g} N, RMS |F_e - F_r| limited = "
                f"{m['rms_force_error_limited']:.3g} N, mode switches = {m['mode_switches']} in "
                f"{m['contact_cycles']} contact cycles, chattering index = {ci:.4g} /s")
    return f"pass flags not met: {'; '.join(bad)} (measured: {measured})"


CHANNELS = {
    "t": ("s", "time of the control sample"),
    "x": ("m", "stack elongation x (true)"),
    "v": ("m/s", "stack velocity (true)"),
    "x_ref": ("m", "position reference x_r"),
    "F_e": ("N", "contact force on the load cell (true)"),
    "F_r": ("N", "force limit F_r"),
    "force_mode": ("1", "mode alpha: 0 position tracking, 1 force-limited"),
    "u": ("V", "applied amplifier command (after the clip)"),
    "u_req": ("V", "requested amplifier command (before the clip)"),
    "f": ("N", "applied generalized force k_u,n u"),
    "u_p": ("V", "voltage at the stack (amplifier output)"),
    "h": ("m", "hysteretic elongation (Bouc-Wen state)"),
    "sigma": ("m/s", "sliding variable of the active manifold"),
    "sigma_F": ("N", "measured F_e - F_r"),
    "e_meas": ("m", "measured position error x_meas - x_r"),
    "x_meas": ("m", "measured position"),
    "F_e_meas": ("N", "measured contact force"),
    "saturated": ("1", "1 when the voltage was clipped"),
    "fault": ("1", "0 ok; 1 non-finite measurement; 2 non-finite command (command held)"),
    "rank_loss_x": ("1", "directions lost by the level (always 0 for this 1-DOF task)"),
}


def finish(traj: Trajectory, exp: Experiment, parts: Built, options: dict[str, Any],
           progress: ProgressFn | None) -> Finished:
    """Channels of Fig. 1 (x_ref, sigma, e_meas) and the metrics of physics notes C.4."""
    spec = exp.levels[0].objectives[0]
    if not isinstance(spec, ForceLimitedSpec):
        raise ConfigError("preset 'pzt-force-limit' needs a force_limited first objective")
    ref = reference(spec.reference)
    x_ref = ref.sample(traj["t"])[:, 0]
    traj = traj.renamed({"sigma_x": "sigma", "e_x_0": "e_meas"})
    traj = traj.with_channels({"x_ref": x_ref})
    traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items()})
    F_r = float(options["F_r"])
    metrics = compute_metrics(traj, F_r, float(options["contact_time"]))
    noise = max((sn.noise_std for sn in exp.sensors), default=0.0)
    health = chatter.actuator_health(traj)  # once: Scenario.run reuses metrics["actuators"]
    metrics["pass"] = pass_flags(metrics, F_r, noise, traj, health)
    metrics["actuators"] = health
    why = failure(metrics,
                  float(traj["t"][-1] - traj["t"][0]) if traj.n else 0.0,
                  noise > 0)
    specs = dict(METRIC_SPECS)
    for flag in [*metrics["pass"], chatter.NO_CHATTER_FLAG]:  # each flag its own row
        specs[f"pass.{flag}"] = MetricSpec("1", f"pass flag (physics notes C.4): {flag}")
    return Finished(traj, metrics, specs, extra={"failure": why})  # judged here (None: passed)


def figures(result: RunResult, outdir: Path) -> list[Path]:
    """Fig. 1: position and reference, contact force and limit, the force-limited intervals."""
    plt = pyplot()
    tr = result.trajectory
    s = decimate(tr.n)
    t = tr["t"][s]
    fm = tr["force_mode"][s] > 0.5
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(t, tr["x_ref"][s] * 1e6, "k--", lw=1, label="$x_r$")
    a1.plot(t, tr["x"][s] * 1e6, "tab:blue", lw=1.2, label="$x$")
    shade(a1, t, fm, label="force-limited")
    a1.set_ylabel("position [µm]")
    a1.legend(loc="upper right", fontsize=8)
    F_r = float(tr["F_r"][0])
    a1.set_title(f"PZT position tracking with force limit $F_r$ = {F_r:g} N")
    a2.plot(t, tr["F_e"][s], "tab:red", lw=1.2, label="$F_e$")
    a2.axhline(F_r, color="k", ls="--", lw=1, label="$F_r$")
    shade(a2, t, fm)
    a2.set_ylabel("contact force [N]")
    a2.set_xlabel("time [s]")
    a2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return [save(fig, outdir / "fig1_pzt_force_limit.png", tight=False)]  # laid out above


PRESET = Preset("pzt-force-limit", finish, figures, CHANNELS)
