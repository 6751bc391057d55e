"""Scenario ``fivebar-task``: the five-bar's handle tracks a circle while its loop closure holds.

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
e'' + (G + D) e' + G D e = 0.
``max_constraint_error`` is the largest loop-closure residual |phi| over the run, in metres.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import model_validator

from ..analysis import metrics as mt
from ..analysis.figures import decimate, pyplot, save
from ..control.constrained_actuation import ConstrainedActuation
from ..control.controller import Level, SlidingModeController
from ..control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    Estimator,
    ExactModel,
)
from ..control.reaching import Linear
from ..control.saturation import NormSaturation, Saturation, symmetric_clip
from ..errors import ModelError, ParameterError
from ..manifolds.base import ChannelSpec
from ..manifolds.tracking import TrackingManifold
from ..plants.five_bar import (
    ConstrainedRigidBodyModel,
    FiveBarGeometry,
    FiveBarPlant,
    PlanarFramePosition,
)
from ..references import Circle
from ..sim.constrained_world import ConstrainedWorld
from ..sim.sensors import Sensor
from ..sim.simulate import Timing, simulate
from ..sim.trajectory import Trajectory
from .base import MetricSpec, RunResult, Scenario, ScenarioParams, param
from .registry import register

ESTIMATORS = ("equivalent-control", "exact", "disturbance-observer")
SATURATIONS = ("clip", "norm")


class FiveBarTaskParams(ScenarioParams):
    """Parameters of ``fivebar-task`` (SI units)."""

    T: float = param(1e-3, "s", "control (and sensor) period T (the paper's rig: 1 ms)", gt=0)
    substeps: int = param(4, "1", "RK4 integration steps per control period", ge=1)
    duration: float = param(4.0, "s", "simulated time", gt=0)
    radius: float = param(0.02, "m", "radius r of the reference circle (below home)", gt=0,
                         le=0.25)
    circle_period: float = param(4.0, "s", "time of one turn of the circle (w = 2 pi / period)",
                                 gt=0)
    G: float = param(20.0, "1/s", "task manifold slope G (sigma = G e + e')", gt=0)
    D: float = param(50.0, "1/s", "reaching-law gain D, Psi = D sigma; D*T < 2", gt=0)
    estimator: str = param("equivalent-control", "1",
                           "disturbance estimate: equivalent-control (eq. (8) / A.6), exact "
                           "(model taken as complete), disturbance-observer (eq. (7))")
    estimator_bandwidth: float = param(0.0, "rad/s",
                                       "filter bandwidth g of the estimate; 0: previous-sample "
                                       "estimate (g = inf, eq. (8))", ge=0)
    gravity_y: float = param(0.0, "m/s^2",
                             "in-plane gravity along y (0: horizontal plane, the bilateral "
                             "master; -9.81: the vertical-plane example of §E.5)")
    viscous_friction: float = param(2e-4, "N m s/rad", "viscous friction of the base joints",
                                    ge=0)
    coulomb_friction: float = param(5e-3, "N m", "Coulomb friction of the base joints", ge=0)
    coulomb_velocity: float = param(1e-2, "rad/s", "tanh smoothing velocity of the Coulomb term",
                                    gt=0)
    tau_max: float = param(2.0, "N m", "motor torque bound |tau_a,i|", gt=0)
    saturation: str = param("clip", "1", "bound on tau_a: clip (per motor) or norm (eq. (6))")
    mass_scale: float = param(1.0, "1", "nominal inertia / true inertia (model error)", gt=0)
    baumgarte: float = param(50.0, "1/s", "Baumgarte rate w_b of the loop closure (0: off)",
                             ge=0)
    projection: bool = param(False, "1", "project onto phi = 0 after each integration step")
    projection_tol: float = param(1e-12, "m", "residual above which the projection acts", gt=0)
    settle_time: float = param(0.5, "s", "tracking metrics are taken for t >= settle_time",
                               ge=0)

    @model_validator(mode="after")
    def _check(self) -> FiveBarTaskParams:
        if self.D * self.T >= 2.0:
            raise ParameterError("D", self.D,
                                 f"D*T < 2 (T = {self.T:g} s: D < {2 / self.T:g} 1/s)")
        if self.estimator not in ESTIMATORS:
            raise ParameterError("estimator", self.estimator, f"one of {ESTIMATORS}")
        if self.saturation not in SATURATIONS:
            raise ParameterError("saturation", self.saturation, f"one of {SATURATIONS}")
        if self.duration < self.T:
            raise ParameterError("duration", self.duration, f"duration >= T = {self.T:g} s")
        return self


def _estimator(p: FiveBarTaskParams) -> Estimator:
    g = math.inf if p.estimator_bandwidth == 0 else p.estimator_bandwidth
    if p.estimator == "exact":
        return ExactModel()
    if p.estimator == "disturbance-observer":
        return DisturbanceObserver(g)
    return EquivalentControlEstimate(g)


def _check_reachable(plant: FiveBarPlant, reference: Circle, radius: float) -> None:
    """The whole circle must lie in the workspace, away from singular postures (the smallest
    singular value of J_r stays above 0.02 m/rad; about 0.095 at r = 0.02 m)."""
    for th in np.linspace(0.0, 2.0 * math.pi, 73):
        P = reference.center + radius * np.array([math.cos(th), math.sin(th)])
        try:
            q = plant.closed_configuration(plant.inverse_kinematics(P))
            smin = float(np.linalg.svd(plant.handle_jacobian(q), compute_uv=False)[-1])
            P_fk = plant.handle_position(q[list(plant.actuated)])
        except ModelError as exc:
            raise ParameterError("radius", radius, "a circle inside the five-bar's workspace "
                                 f"[m] ({exc})") from None
        if not np.allclose(P_fk, P, rtol=0.0, atol=1e-9):
            raise ParameterError("radius", radius, "a circle inside the home assembly mode [m] "
                                 f"(the upper-elbow closure does not reach P = "
                                 f"{P.round(4).tolist()} m)")
        if smin < 0.02:
            raise ParameterError("radius", radius, "a circle away from singular postures [m] "
                                 f"(J_r's smallest singular value {smin:.3g} m/rad at "
                                 f"P = {P.round(4).tolist()} m)")


def build(p: FiveBarTaskParams) -> dict[str, Any]:
    """Plant, world, controller, sensors and timing (inspectable before running)."""
    # horizontal plane: gravity normal to the plane (no effect); otherwise in-plane along y
    gravity = (0.0, 0.0, -9.81) if p.gravity_y == 0 else (0.0, p.gravity_y, 0.0)
    plant = FiveBarPlant(
        FiveBarGeometry(),
        gravity=gravity,
        viscous_friction=p.viscous_friction,
        coulomb_friction=p.coulomb_friction,
        coulomb_velocity=p.coulomb_velocity,
        tau_max=p.tau_max,
    )
    world = ConstrainedWorld(plant, baumgarte=p.baumgarte, projection=p.projection,
                             projection_tol=p.projection_tol)
    model = plant.nominal_model(mass_scale=p.mass_scale)
    if not isinstance(model, ConstrainedRigidBodyModel):  # pragma: no cover - constrained=True
        raise TypeError("expected the constrained model")
    p0 = world.sample(0.0, world.initial_state())["p_handle"]
    w = 2.0 * math.pi / p.circle_period
    # P0 + r (-sin wt, cos wt - 1) = centre + r (cos(wt + pi/2), sin(wt + pi/2))
    reference = Circle(p0 - np.array([0.0, p.radius]), p.radius, w, phase=0.5 * math.pi)
    _check_reachable(plant, reference, p.radius)
    task = TrackingManifold(PlanarFramePosition(model, "handle"), reference, p.G, name="handle")
    sat: Saturation = (symmetric_clip(np.full(2, p.tau_max)) if p.saturation == "clip"
                       else NormSaturation(p.tau_max))
    actuation = ConstrainedActuation(model, plant.actuated, sat, q_ref=plant.q0)
    controller = SlidingModeController(
        model,
        [Level("handle", [task], Linear(p.D))],
        estimator=_estimator(p),
        actuation=actuation,
        period=p.T,
        position_signal="q",
        velocity_signal="v",
        command_names=["tau_a_0", "tau_a_1"],
    )
    sensors = [Sensor("q"), Sensor("v")]
    timing = Timing(p.T, p.T / p.substeps, p.duration)
    return {"plant": plant, "world": world, "model": model, "reference": reference,
            "controller": controller, "actuation": actuation, "sensors": sensors,
            "timing": timing}


METRIC_SPECS = {
    "max_constraint_error": MetricSpec("m", "largest loop-closure residual |phi| over the run"),
    "rms_tracking_error": MetricSpec("m", "RMS |p_handle - p_ref| for t >= settle_time (true p)"),
    "max_tracking_error": MetricSpec("m", "max |p_handle - p_ref| for t >= settle_time"),
    "max_tracking_error_all": MetricSpec("m", "max |p_handle - p_ref| over the whole run"),
    "max_abs_tau_a": MetricSpec("N m", "largest applied motor torque |tau_a,i|"),
    "saturated_samples": MetricSpec("1", "control samples with the torque bound active"),
    "max_abs_lambda": MetricSpec("N", "largest constraint force |lambda| (handle joint)"),
    "max_handle_speed": MetricSpec("m/s", "largest handle speed"),
    "projections": MetricSpec("1", "integration steps that ended with a projection"),
    "fault_samples": MetricSpec("1", "samples with a sensor or command fault (command held)"),
    "rank_loss_samples": MetricSpec("1", "samples where the task level lost rank"),
}


def compute_metrics(traj: Any, p: FiveBarTaskParams, projections: int) -> dict[str, Any]:
    """The scenario metrics from the trajectory (true handle position and residual)."""
    t = traj["t"]
    e = traj.stack("p_handle") - traj.stack("p_ref")
    en = np.sqrt(np.sum(e * e, axis=1))
    phin = np.sqrt(np.sum(traj.stack("phi") ** 2, axis=1))
    lam = np.sqrt(np.sum(traj.stack("lambda") ** 2, axis=1))
    vh = np.sqrt(np.sum(traj.stack("v_handle") ** 2, axis=1))
    late = t >= p.settle_time
    return {
        "max_constraint_error": float(np.max(phin)),
        "rms_tracking_error": mt.rms(en, late),
        "max_tracking_error": mt.max_abs(en, late),
        "max_tracking_error_all": float(np.max(en)),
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


@register
class FiveBarTask(Scenario):
    name = "fivebar-task"
    summary = "five-bar closed chain (x-y master): the handle tracks a circle, loop closure held"
    Params = FiveBarTaskParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return CHANNELS

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        parts = build(p)
        world: ConstrainedWorld = parts["world"]
        traj = simulate(world, parts["controller"], parts["sensors"], parts["timing"],
                        progress=progress, meta={"scenario": self.name})
        traj = traj.renamed({"ref_handle_0": "p_ref_0", "ref_handle_1": "p_ref_1"})
        # the measurements duplicate the true q, v (ideal sensors); no operator force here
        drop = {k for k in traj if k.endswith("_meas") or k.startswith("F_h_")}
        traj = Trajectory({k: traj[k] for k in traj if k not in drop},
                          {k: sp for k, sp in traj.specs.items() if k not in drop}, traj.meta)
        traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items()})
        metrics = compute_metrics(traj, p, world.projections)
        extra = {"actuation": parts["actuation"].describe(),
                 "reference_center": parts["reference"].center.tolist()}
        return RunResult(self.name, p, traj, metrics, METRIC_SPECS, extra=extra)

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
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
