"""Scenario ``panda-plane``: a virtual plane constraint above a hand task and a posture (Sec. III-D).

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
``observer_bandwidth = inf``) and without it (exact nominal model, no estimate), and
``push_peak_error`` reports both.

Metrics (from the true states): ``max_constraint_error`` (m) is the largest |phi| of the
observer run outside the push window, from push_start to push_start + push_duration + recovery_window;
the designed transients use the sampled reaching law's rate D' = -ln(1 - D T) / T (eq. (8):
sigma_{k+1} = (1 - D T) sigma_k) in e(t) = e_0 e^(-G t) + sigma_0 (e^(-D' t) - e^(-G t)) / (G - D').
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
from ..control.estimators import DisturbanceObserver, Estimator, ExactModel
from ..control.reaching import Linear
from ..control.saturation import symmetric_clip
from ..errors import ParameterError, RankLossWarning
from ..manifolds.base import ChannelSpec
from ..references import Circle, Constant, Ramp, SumReference
from ..sim.sensors import Sensor
from ..sim.simulate import Timing, simulate
from ..sim.trajectory import Trajectory
from .base import MetricSpec, RunResult, Scenario, ScenarioParams, param
from .registry import register

FloatArray = Any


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


def panda_parts(frame: str, joint_friction: float, mass_scale: float) -> dict[str, Any]:
    """The Panda plant (at home, at rest), the controller's model and the frame's home pose."""
    from ..plants.rigid_body import RigidBodyPlant

    plant = RigidBodyPlant.from_robot("panda", viscous_friction=joint_friction)
    fid = plant.frame_id(frame)  # UnknownNameError listing the frames, before anything runs
    model = plant.nominal_model(mass_scale=mass_scale)
    q0 = plant.q0
    return {
        "plant": plant,
        "model": model,
        "q0": q0,
        "p0": plant.frame_position(q0, fid),
        "R0": plant.frame_rotation(q0, fid),
        "tau_hold": model.evaluate(q0, np.zeros(plant.nv)).n.copy(),
    }


def posture_level(model: Any, q0: FloatArray, G: float, D: float) -> Level:
    """The lowest level: every joint toward q0 (uses whatever null space is left)."""
    from ..manifolds.tracking import JointTask, TrackingManifold

    nv = model.nv
    m = TrackingManifold(JointTask(range(nv), nv, unit="rad"), Constant(q0), G, name="posture")
    return Level("posture", [m], Linear(D))


def multibody_channels(nv: int) -> dict[str, tuple[str, str]]:
    """Channels every multibody trajectory carries."""
    ch: dict[str, tuple[str, str]] = {"t": ("s", "time of the control sample")}
    for i in range(nv):
        ch[f"q_{i}"] = ("rad", f"joint position {i} (true)")
    for i in range(nv):
        ch[f"v_{i}"] = ("rad/s", f"joint velocity {i} (true)")
    for i in range(nv):
        ch[f"tau_{i}"] = ("N m", f"applied joint torque {i} (after the effort clip)")
    for i, ax in enumerate("xyz"):
        ch[f"p_ee_{i}"] = ("m", f"contact-frame (TCP) position, world {ax}")
        ch[f"F_e_{i}"] = ("N", f"force of the TCP on the environment, world {ax}")
    ch["rank_loss_posture"] = ("1", "directions the posture level lost (structural: 7 - free)")
    ch["saturated"] = ("1", "1 when a joint torque was clipped at its effort limit")
    ch["fault"] = ("1", "0 ok; 1 non-finite measurement; 2 non-finite command (command held)")
    return ch


def capture_rank_warnings() -> Any:
    """A context manager recording warnings; re-emit the rank warnings with :func:`reemit`."""
    return warnings.catch_warnings(record=True)


def reemit(records: list[Any]) -> list[str]:
    """Re-issue recorded warnings (rank-loss and faults); return their messages."""
    msgs = []
    for w in records:
        msgs.append(str(w.message))
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return msgs


# ---------------------------------------------------------------------------------------------
class PandaPlaneParams(ScenarioParams):
    """Parameters of ``panda-plane`` (SI units)."""

    T: float = param(1e-3, "s", "control (and sensor) period T (the paper's rig: 1 ms)", gt=0)
    substeps: int = param(2, "1", "RK4 integration steps per control period", ge=1)
    duration: float = param(6.5, "s", "simulated time", gt=0)
    frame: str = param("panda_hand_tcp", "1", "the hand frame kept on the plane")
    plane_tilt: float = param(0.349066, "rad", "plane tilt about the world x axis (20 deg)",
                              ge=-1.2, le=1.2)
    G_plane: float = param(20.0, "1/s", "plane manifold slope G_phi", gt=0)
    D_plane: float = param(100.0, "1/s", "plane reaching gain D_phi (D T < 2)", gt=0)
    G_hand: float = param(10.0, "1/s", "hand manifold slope G_T", gt=0)
    D_hand: float = param(50.0, "1/s", "hand reaching gain D_T", gt=0)
    G_posture: float = param(5.0, "1/s", "posture manifold slope", gt=0)
    D_posture: float = param(20.0, "1/s", "posture reaching gain", gt=0)
    path_radius: float = param(0.05, "m", "radius of the in-plane circle", ge=0, le=0.2)
    path_period: float = param(4.0, "s", "period of the circle", gt=0)
    start_offset: float = param(0.02, "m", "in-plane offset of the path start from the hand "
                                "(along t_1): the designed transient", ge=-0.1, le=0.1)
    leave_height: float = param(0.02, "m", "how far the path leaves the plane (along n)",
                                ge=-0.1, le=0.1)
    leave_start: float = param(4.0, "s", "start of the ramp off the plane", ge=0)
    leave_ramp: float = param(0.5, "s", "duration of each ramp (off and back)", gt=0)
    leave_end: float = param(5.0, "s", "start of the ramp back onto the plane", ge=0)
    push_force: float = param(30.0, "N", "peak push force along the plane normal (0: none)")
    push_start: float = param(2.5, "s", "start of the push", ge=0)
    push_duration: float = param(0.2, "s", "duration of the push", gt=0)
    push_profile: Literal["half_sine", "constant"] = param("half_sine", "1", "push profile")
    recovery_window: float = param(0.5, "s", "time after the push excluded from "
                                   "max_constraint_error (recovery, about 10 / G_plane)", ge=0)
    observer_bandwidth: float = param(math.inf, "rad/s", "disturbance-observer bandwidth g "
                                      "(inf: previous-sample estimate)", gt=0)
    compare_without_observer: bool = param(True, "1", "also run without the observer "
                                           "(push_peak_error.without_observer)")
    transient_window: float = param(1.0, "s", "window of the in-plane transient comparison", gt=0)
    joint_friction: float = param(0.0, "N m s/rad", "viscous joint friction (unknown to the "
                                  "model)", ge=0)
    mass_scale: float = param(1.0, "1", "nominal inertia / true inertia (model error)", gt=0)

    @model_validator(mode="after")
    def _check(self) -> PandaPlaneParams:
        for name in ("D_plane", "D_hand", "D_posture"):
            if getattr(self, name) * self.T >= 2.0:
                raise ParameterError(name, getattr(self, name),
                                     f"D T < 2 (T = {self.T:g} s: D < {2 / self.T:g} 1/s)")
        if self.leave_end < self.leave_start + self.leave_ramp:
            raise ParameterError("leave_end", self.leave_end,
                                 f">= leave_start + leave_ramp = {self.leave_start + self.leave_ramp:g} s")
        if self.duration < self.T:
            raise ParameterError("duration", self.duration, f"duration >= T = {self.T:g} s")
        return self


def plane_axes(tilt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(t_1, t_2, n): plane tangents and normal for a plane tilted by ``tilt`` about world x."""
    n = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    t1 = np.array([1.0, 0.0, 0.0])
    return t1, np.cross(n, t1), n


def build(p: PandaPlaneParams, *, observer: bool = True) -> dict[str, Any]:
    """Plant, world, controller, sensors and timing (inspectable before running)."""
    from ..manifolds.frame import FramePosition
    from ..manifolds.tracking import TrackingManifold
    from ..manifolds.virtual_constraint import PointOnPlane, virtual_constraint
    from ..sim.multibody_world import MultibodyWorld, Push

    parts = panda_parts(p.frame, p.joint_friction, p.mass_scale)
    plant, model, p0 = parts["plant"], parts["model"], parts["p0"]
    t1, t2, n = plane_axes(p.plane_tilt)
    S = np.vstack([t1, t2, n])
    plane = PointOnPlane(model, p.frame, point=p0, normal=n)
    hand = FramePosition(model, p.frame, directions=S)
    x0 = S @ p0
    w = 2.0 * math.pi / p.path_period
    a = p.path_radius
    # at t = 0 the path is start_offset along t_1 from the hand, moving along t_2 at a w
    circle = Circle(x0 + np.array([p.start_offset - a, 0.0, 0.0]), a, w)
    up = Ramp([0.0, 0.0, 0.0], [0.0, 0.0, p.leave_height], p.leave_start, p.leave_ramp)
    down = Ramp([0.0, 0.0, 0.0], [0.0, 0.0, -p.leave_height], p.leave_end, p.leave_ramp)
    path = SumReference((circle, up, down))
    levels = [
        Level("plane", [virtual_constraint(plane, p.G_plane, name="plane")], Linear(p.D_plane)),
        Level("hand", [TrackingManifold(hand, path, p.G_hand, name="hand")], Linear(p.D_hand)),
        posture_level(model, parts["q0"], p.G_posture, p.D_posture),
    ]
    estimator: Estimator = DisturbanceObserver(g=p.observer_bandwidth) if observer else ExactModel()
    controller = SlidingModeController(
        model,
        levels,
        estimator=estimator,
        actuation=DirectActuation(symmetric_clip(plant.effort_limit)),
        period=p.T,
        velocity_signal="v",
    )
    push = None
    if p.push_force != 0.0:
        f = p.push_force * n
        push = Push(p.frame, (float(f[0]), float(f[1]), float(f[2])), p.push_start,
                    p.push_duration, p.push_profile)
    world = MultibodyWorld(plant, None, contact_frame=p.frame, push=push)
    return {
        **parts,
        "world": world,
        "controller": controller,
        "sensors": [Sensor("q"), Sensor("v")],
        "timing": Timing(p.T, p.T / p.substeps, p.duration),
        "path": path,
        "axes": (t1, t2, n),
    }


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


def _windows(p: PandaPlaneParams, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    push = (t >= p.push_start) & (t < p.push_start + p.push_duration + p.recovery_window)
    if p.push_force == 0.0:
        push = np.zeros_like(t, dtype=bool)
    leave = (t >= p.leave_start) & (t < p.leave_end + p.leave_ramp)
    return push, leave


def _recovery_deviation(tr: Trajectory, p: PandaPlaneParams) -> float:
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


def compute_metrics(tr: Trajectory, p: PandaPlaneParams, other: Trajectory | None) -> dict[str, Any]:
    """The metrics of the module docstring (``tr``: observer run, ``other``: without)."""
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


def designed_in_plane(tr: Trajectory, p: PandaPlaneParams) -> FloatArray:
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
    })
    return ch


@register
class PandaPlane(Scenario):
    name = "panda-plane"
    summary = "Panda: virtual tilted plane above a hand path and a posture; push, DOB on/off"
    Params = PandaPlaneParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return channel_docs()

    def _run(self, p: PandaPlaneParams, observer: bool, progress: Any) -> tuple[Trajectory, Any]:
        parts = build(p, observer=observer)
        tr = simulate(
            parts["world"],
            parts["controller"],
            parts["sensors"],
            parts["timing"],
            tau_init=parts["tau_hold"],
            progress=progress,
            meta={"scenario": self.name, "observer": observer},
        )
        return tr, parts

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        def prog(share: float, offset: float) -> Any:
            if progress is None:
                return None
            return lambda f: progress(offset + share * f)

        share = 0.5 if p.compare_without_observer else 1.0
        with capture_rank_warnings() as rec:
            warnings.simplefilter("always", RankLossWarning)
            tr, _ = self._run(p, True, prog(share, 0.0))
            other = None
            if p.compare_without_observer:
                other, _ = self._run(p, False, prog(share, share))
        msgs = reemit(rec)
        docs = self.channel_docs()
        tr.specs.update({k: ChannelSpec(u, d) for k, (u, d) in docs.items() if k in tr})
        tables = {}
        if other is not None:
            other.specs.update({k: ChannelSpec(u, d) for k, (u, d) in docs.items() if k in other})
            tables["without_observer"] = other
        metrics = compute_metrics(tr, p, other)
        return RunResult(self.name, p, tr, metrics, METRIC_SPECS, tables=tables,
                         extra={"warnings": msgs})

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
        plt = pyplot()
        p: Any = result.params
        tr = result.trajectory
        other = result.tables.get("without_observer")
        s = decimate(tr.n)
        t = tr.t[s]
        push, leave = _windows(p, tr.t)
        fig, ax = plt.subplots(figsize=(9, 4.5))
        ax.semilogy(t, np.abs(tr["e_plane_0"][s]) + 1e-12, "tab:blue", lw=1, label="with observer")
        if other is not None:
            ax.semilogy(t, np.abs(other["e_plane_0"][s]) + 1e-12, "tab:red", lw=1,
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
