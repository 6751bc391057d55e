"""The pass flags of ``pzt-force-limit`` (physics notes C.4), what a bench engineer checks.

Each flag is a criterion of C.4 with its threshold in its name; a flag whose samples do not exist
in the run (no free motion before the contact, never force-limited) is left out, not passed:

* free motion, t in [0.5, 2 pi) s: RMS(x - x_r) < 5 nm;
* position mode in contact (t >= contact_time + 0.5 s): RMS(x - x_r) < 10 nm;
* the force limit held: max F_e <= F_r + 0.1 N over the whole run (true force; the C.4
  overshoot bound with sensor noise, 20 times the noise-free one);
* while limited (5 ms after each entry excluded): RMS |F_e - F_r| < 1 mN, or < 20 mN when the
  force sensor is noisy (C.4 item 2);
* 2 mode switches per contact cycle when the limit is reached, none when it is never reached;
* "no chattering (chattering index < 5 /s, every actuator)": added here from the actuator
  health (:func:`slidingmodes.analysis.chatter.add_actuator_health`, the flag every scenario
  with pass flags gets).

:func:`failure` turns false flags into the reason of a failed run (exit 3, run.json says why).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from slidingmodes.analysis import chatter
from slidingmodes.core.types import FloatArray
from slidingmodes.experiment.schema import Experiment

#: allowed excess of the true contact force over F_r [N]
FORCE_TOLERANCE = 0.1


def force_noise(exp: Experiment, signal: str = "F_e") -> float:
    """The RMS noise of the force sensor [N] (0 without one)."""
    return max((s.noise_std for s in exp.sensors if s.signal == signal), default=0.0)


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(float(v))


def pass_flags(m: Mapping[str, Any], F_r: float, noise: float,
               channels: Mapping[str, FloatArray]) -> dict[str, bool]:
    """The flags of the module docstring from the metrics ``m`` of compute_metrics, the limit
    ``F_r`` [N], the force sensor's noise [N] and the trajectory's channels."""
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
        flags["2 mode switches per contact cycle"] = bool(
            m["contact_cycles"] > 0 and m["mode_switches"] == 2 * m["contact_cycles"])
    else:
        flags["no mode switch (never limited)"] = bool(m["mode_switches"] == 0)
    health: dict[str, Any] = {"pass": flags}
    chatter.add_actuator_health(health, {}, channels)  # the "no chattering" flag joins flags
    return flags


def failure(m: Mapping[str, Any]) -> str | None:
    """The reason of a failed run from its false flags and the measured values, or None."""
    flags = m.get("pass", {})
    bad = [k for k, ok in flags.items() if not ok]
    if not bad:
        return None
    ci = max((h["chattering_index"] for h in m.get("actuators", {}).values()), default=0.0)
    measured = (f"max F_e = {m['max_F_e']:.4g} N, RMS |F_e - F_r| limited = "
                f"{m['rms_force_error_limited']:.3g} N, mode switches = {m['mode_switches']} in "
                f"{m['contact_cycles']} contact cycles, chattering index = {ci:.4g} /s")
    return f"pass flags not met: {'; '.join(bad)} (measured: {measured})"
