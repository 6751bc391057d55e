"""Scenario ``panda-contact``: the hand comes down onto a table, presses with a force that follows a
reference and slides along a line (Sec. II-C at task level, Sec. III-C/D for the priorities).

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

``backend``: ``"analytic"`` simulates the table as the unilateral spring-damper of
:class:`~slidingmodes.sim.multibody_world.MultibodyWorld` (tau_r = J^T F, viscous tangential
friction); ``"mujoco"`` runs the *same controller object* on MuJoCo's contact physics
(:class:`~slidingmodes.sim.mujoco_backend.MujocoPandaWorld`, imported inside the run). Both give
the signals ``q``, ``v``, ``F_e``, ``p_ee``; the metrics use only those and the controller's
channels.

Metrics after the contact transient (from first contact + ``settle_time``): the RMS normal-force
error (relative to the mean force reference), the tangential tracking error (x and y) and
``max_constraint_error`` (m), the largest cross-track error |e_y| from contact on (the hand stays
on its line).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from ..analysis import metrics as mt
from ..analysis.figures import decimate, pyplot, save, shade
from ..control.actuation import DirectActuation
from ..control.controller import Level, SlidingModeController
from ..control.estimators import EquivalentControlEstimate
from ..control.reaching import Linear
from ..control.saturation import symmetric_clip
from ..errors import ModelError, ParameterError, RankLossWarning
from ..manifolds.base import ChannelSpec
from ..references import Constant, Ramp, Sinusoid, SumReference
from ..sim.sensors import Sensor
from ..sim.simulate import Timing, simulate
from ..sim.trajectory import Trajectory
from .base import MetricSpec, RunResult, Scenario, ScenarioParams, param
from .panda_plane import capture_rank_warnings, multibody_channels, panda_parts, posture_level, reemit
from .registry import register

FloatArray = Any

BACKENDS = ("analytic", "mujoco")


class PandaContactParams(ScenarioParams):
    """Parameters of ``panda-contact`` (SI units)."""

    backend: Literal["analytic", "mujoco"] = param(
        "analytic", "1", "contact physics: 'analytic' spring-damper or 'mujoco'")
    T: float = param(1e-3, "s", "control (and sensor) period T", gt=0)
    substeps: int = param(4, "1", "integration steps per control period (h = T / substeps)", ge=1)
    duration: float = param(5.0, "s", "simulated time", gt=0)
    frame: str = param("panda_hand_tcp", "1", "the frame touching the table")
    table_gap: float = param(0.03, "m", "height of the TCP above the table at home", gt=0, le=0.2)
    stiffness: float = param(2e4, "N/m", "table stiffness K_P", gt=0)
    damping: float = param(50.0, "N s/m", "table damping K_D", ge=0)
    tangential_damping: float = param(20.0, "N s/m", "viscous friction along the table", ge=0)
    friction: float = param(0.0, "1", "Coulomb friction coefficient (MuJoCo backend only)", ge=0)
    approach_time: float = param(1.5, "s", "duration of the approach ramp", gt=0)
    approach_depth: float = param(0.005, "m", "approach target below the surface (ensures contact)",
                                  gt=0, le=0.05)
    force_ref: float = param(10.0, "N", "mean normal-force reference", gt=0)
    force_amplitude: float = param(2.0, "N", "amplitude of the force reference's sine", ge=0)
    force_frequency: float = param(0.5, "Hz", "frequency of the force reference's sine", ge=0)
    slide_length: float = param(0.10, "m", "length of the slide along world x", ge=-0.3, le=0.3)
    slide_start: float = param(2.0, "s", "start of the slide", ge=0)
    slide_duration: float = param(2.0, "s", "duration of the slide (quintic ramp)", gt=0)
    G: float = param(20.0, "1/s", "contact-task manifold slope G (all axes)", gt=0)
    D: float = param(60.0, "1/s", "contact-task reaching gain D", gt=0)
    admittance: float = param(0.005, "m/(N s)", "force manifold eta_F D_F (keep K_P eta_F D_F T "
                              "<~ 0.5)", gt=0)
    compliance: float = param(2e-3, "(m/s)/N", "compliance Gamma along the line (x)", ge=0)
    f_on: float = param(1.0, "N", "contact-detection threshold", gt=0)
    lost_time: float = param(0.1, "s", "contact lost this long -> free motion", ge=0)
    G_orientation: float = param(20.0, "1/s", "orientation manifold slope", gt=0)
    D_orientation: float = param(60.0, "1/s", "orientation reaching gain", gt=0)
    G_posture: float = param(5.0, "1/s", "posture manifold slope", gt=0)
    D_posture: float = param(20.0, "1/s", "posture reaching gain", gt=0)
    settle_time: float = param(0.5, "s", "contact transient excluded from the metrics", ge=0)
    force_noise: float = param(0.0, "N", "force-sensor noise RMS", ge=0)
    seed: int = param(0, "1", "seed of the sensor noise")
    joint_friction: float = param(0.0, "N m s/rad", "viscous joint friction (unknown)", ge=0)
    mass_scale: float = param(1.0, "1", "nominal inertia / true inertia (model error)", gt=0)

    @model_validator(mode="after")
    def _check(self) -> PandaContactParams:
        for name in ("D", "D_orientation", "D_posture"):
            if getattr(self, name) * self.T >= 2.0:
                raise ParameterError(name, getattr(self, name),
                                     f"D T < 2 (T = {self.T:g} s: D < {2 / self.T:g} 1/s)")
        if self.force_amplitude >= self.force_ref:
            raise ParameterError("force_amplitude", self.force_amplitude,
                                 f"< force_ref = {self.force_ref:g} N (the reference stays > 0)")
        if self.f_on >= self.force_ref - self.force_amplitude:
            raise ParameterError("f_on", self.f_on, "below the smallest force reference "
                                 f"{self.force_ref - self.force_amplitude:g} N")
        if self.duration < self.T:
            raise ParameterError("duration", self.duration, f"duration >= T = {self.T:g} s")
        return self


def build_controller(p: PandaContactParams, parts: dict[str, Any]) -> dict[str, Any]:
    """The controller and its references (independent of the backend)."""
    from ..manifolds.frame import FrameOrientation, FramePosition
    from ..manifolds.interaction import CompliantForceTracking, ContactSwitch
    from ..manifolds.tracking import TrackingManifold

    plant, model, p0, R0 = parts["plant"], parts["model"], parts["p0"], parts["R0"]
    S = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    task = FramePosition(model, p.frame, directions=S)
    x0 = S @ p0
    approach = Ramp(x0, x0 + np.array([0.0, 0.0, p.table_gap + p.approach_depth]), 0.0,
                    p.approach_time)
    slide = Ramp(np.zeros(3), np.array([p.slide_length, 0.0, 0.0]), p.slide_start,
                 p.slide_duration)
    path = SumReference((approach, slide))
    fref = Sinusoid([p.force_ref], [p.force_amplitude], [2.0 * math.pi * p.force_frequency],
                    -0.5 * math.pi)
    contact = CompliantForceTracking(
        task, path, p.G,
        compliance=[p.compliance, 0.0, 0.0],
        force_axes=[2],
        force_reference=fref,
        admittance=p.admittance,
        switch=ContactSwitch(f_on=p.f_on, lost_time=p.lost_time),
        name="contact",
    )
    ori = FrameOrientation(model, p.frame, base_rotation=R0)
    levels = [
        Level("contact", [contact], Linear(p.D)),
        Level("orientation", [TrackingManifold(ori, Constant(np.zeros(3)), p.G_orientation,
                                               name="orientation")], Linear(p.D_orientation)),
        posture_level(model, parts["q0"], p.G_posture, p.D_posture),
    ]
    controller = SlidingModeController(
        model,
        levels,
        estimator=EquivalentControlEstimate(),  # previous-sample estimate, eq. (8)
        actuation=DirectActuation(symmetric_clip(plant.effort_limit)),
        period=p.T,
        velocity_signal="v",
    )
    return {"controller": controller, "path": path, "force_reference": fref, "directions": S}


def build(p: PandaContactParams) -> dict[str, Any]:
    """Plant, table, controller, sensors, timing; the world is made by :func:`make_world`."""
    from ..environment.frame_contact import Table

    parts = panda_parts(p.frame, p.joint_friction, p.mass_scale)
    table = Table(
        parts["p0"] - np.array([0.0, 0.0, p.table_gap]),
        (0.0, 0.0, 1.0),
        stiffness=p.stiffness,
        damping=p.damping,
        tangential_damping=p.tangential_damping,
        friction=p.friction,
    )
    ctrl = build_controller(p, parts)
    sensors = [Sensor("q"), Sensor("v"), Sensor("F_e", noise_std=p.force_noise)]
    return {**parts, **ctrl, "table": table, "sensors": sensors,
            "timing": Timing(p.T, p.T / p.substeps, p.duration)}


def make_world(p: PandaContactParams, parts: dict[str, Any]) -> Any:
    """The world of the chosen backend (the controller is the same object for both)."""
    if p.backend == "analytic":
        from ..sim.multibody_world import MultibodyWorld

        return MultibodyWorld(parts["plant"], parts["table"], contact_frame=p.frame)
    try:
        from ..sim.mujoco_backend import MujocoPandaWorld
    except ImportError as exc:
        raise ModelError(
            f"backend 'mujoco' is not available ({exc}); install it with "
            "pip install 'slidingmodes[mujoco]', or run with --set backend=analytic"
        ) from exc
    return MujocoPandaWorld(parts["plant"], parts["table"], contact_frame=p.frame,
                            timestep=p.T / p.substeps, initial_command=parts["tau_hold"])


METRIC_SPECS = {
    "contact_time": MetricSpec("s", "first detection of the contact (mode switch)"),
    "mode_switches": MetricSpec("1", "number of free/contact switches"),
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


def compute_metrics(tr: Trajectory, p: PandaContactParams, normal: FloatArray) -> dict[str, Any]:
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
        "mode_switches": mt.transitions(mode),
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


@register
class PandaContact(Scenario):
    name = "panda-contact"
    summary = "Panda: approach a table, track a normal force while sliding along a line"
    Params = PandaContactParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return channel_docs()

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        parts = build(p)
        world = make_world(p, parts)
        with capture_rank_warnings() as rec:
            warnings.simplefilter("always", RankLossWarning)
            tr = simulate(
                world,
                parts["controller"],
                parts["sensors"],
                parts["timing"],
                seed=p.seed,
                tau_init=parts["tau_hold"],
                progress=progress,
                meta={"scenario": self.name, "backend": p.backend},
            )
        msgs = reemit(rec)
        tr.specs.update({k: ChannelSpec(u, d) for k, (u, d) in self.channel_docs().items()
                         if k in tr})
        metrics = compute_metrics(tr, p, parts["table"].normal)
        return RunResult(self.name, p, tr, metrics, METRIC_SPECS,
                         extra={"warnings": msgs, "backend": p.backend,
                                "table_point": parts["table"].point.tolist()})

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        plt = pyplot()
        p: Any = result.params
        tr = result.trajectory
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
        a1.set_title(f"panda-contact ({p.backend}): force tracking, compliant slide, posture")
        a1.legend(loc="lower right", fontsize=8)
        a2.plot(t, tr["e_contact_0"][s] * 1e3, "tab:blue", lw=1.2, label="$e_x$ (compliant)")
        a2.plot(t, -p.compliance * tr["g_contact_0"][s] / p.G * 1e3, "k:", lw=1,
                label=r"$-\Gamma g_x / G$ (quasi-static design)")
        a2.plot(t, tr["e_contact_1"][s] * 1e3, "tab:orange", lw=1.2, label="$e_y$ (cross-track)")
        a2.set_ylabel("tangential error [mm]")
        a2.legend(loc="lower right", fontsize=8)
        a3.plot(t, tr["p_ee_2"][s] * 1e3, "tab:green", lw=1.2, label="TCP height")
        surf = float(result.extra.get("table_point", [0, 0, 0])[2]) * 1e3
        a3.axhline(surf, color="k", lw=0.8, label="table surface")
        a3.set_ylabel("[mm]")
        a3.set_xlabel("time [s]")
        a3.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return [save(fig, outdir / "panda_contact.png")]
