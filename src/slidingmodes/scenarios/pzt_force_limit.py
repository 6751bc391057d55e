"""Scenario ``pzt-force-limit``: the paper's PZT experiment (Sec. II-D, Fig. 1; physics notes C).

A PSt150/5/60 stack tracks x_r = 20 + cos(0.5 t) um. From t = 2 pi s a load cell (a unilateral
spring at x_e = 19.3 um, k_e = 10 N/um) is in the way. Position tracking would press it with
k_e (21 - 19.3) um = 17 N; with the force limit F_r = 11.5 N the controller switches to the force
manifold and the position gives way by about 0.55 um, then returns to position tracking when the
reference retracts. With F_r = 22.5 N the limit is never reached. The controller is eq. (8) with
Psi = D sigma, the previous-sample equivalent-control estimate, the nominal stiffness fed forward,
voltages clipped to the amplifier range.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import model_validator

from ..analysis import metrics as mt
from ..analysis.figures import decimate, pyplot, save, shade
from ..control.actuation import GainActuation
from ..control.controller import Level, SlidingModeController
from ..control.estimators import EquivalentControlEstimate
from ..control.reaching import Linear
from ..control.saturation import ClipSaturation
from ..environment.contact import UnilateralSpring
from ..errors import ParameterError
from ..manifolds.base import ChannelSpec
from ..manifolds.force_limit import ForceLimitedTracking
from ..manifolds.tracking import JointTask
from ..plants.piezo import PiezoStack
from ..references import Sinusoid
from ..sim.sensors import Sensor
from ..sim.simulate import Timing, simulate
from ..sim.world import OneDofWorld
from .base import MetricSpec, RunResult, Scenario, ScenarioParams, param
from .registry import register

TWO_PI = 2.0 * math.pi


class PztParams(ScenarioParams):
    """Parameters of ``pzt-force-limit`` (SI units; the paper's um and N noted in meanings)."""

    F_r: float = param(11.5, "N", "force limit F_r (paper: 11.5 modifies the path, 22.5 does not)",
                       gt=0)
    T: float = param(50e-6, "s", "control (and sensor) period T", gt=0)
    C: float = param(800.0, "1/s", "position-manifold slope C (paper: 800)", gt=0)
    D: float = param(2500.0, "1/s", "reaching-law gain D, Psi = D sigma (paper: 2500); D*T < 2",
                     gt=0)
    D_F: float = param(1900.0, "1/s", "force-manifold gain D_F (paper: 1900)", gt=0)
    eta_F: float = param(2.5e-7, "m/N", "force-manifold compliance eta_F (paper: 0.25 um/N)", gt=0)
    delta_x: float = param(20e-9, "m", "mode-switch hysteresis delta_x", ge=0)
    x_r_offset: float = param(20e-6, "m", "reference offset (x_r = offset + amplitude cos(w t))")
    x_r_amplitude: float = param(1e-6, "m", "reference amplitude")
    x_r_omega: float = param(0.5, "rad/s", "reference angular frequency w", gt=0)
    duration: float = param(10 * math.pi, "s", "simulated time (10 pi s: two contact cycles)", gt=0)
    substeps: int = param(10, "1", "RK4 integration steps per control period", ge=1)
    contact_time: float = param(TWO_PI, "s", "time from which the load cell is present", ge=0)
    x_e: float = param(19.3e-6, "m", "load-cell contact position x_e")
    k_e: float = param(10e6, "N/m", "load-cell stiffness k_e (10 N/um)", ge=0)
    c_e: float = param(0.0, "N s/m", "load-cell damping", ge=0)
    mass: float = param(0.05, "kg", "effective mass m of stack end and load-cell platen", gt=0)
    damping_ratio: float = param(0.1, "1", "stack damping ratio zeta", ge=0)
    stroke: float = param(60e-6, "m", "stroke x_max at v_max (PSt150/5/60: 60 um)", gt=0)
    blocking_force: float = param(800.0, "N", "blocking force F_max (stiffness k = F_max/x_max)",
                                  gt=0)
    v_max: float = param(150.0, "V", "voltage of the full stroke", gt=0)
    hysteresis_a: float = param(0.25, "1", "Bouc-Wen a (0 disables hysteresis)", ge=0)
    hysteresis_beta: float = param(0.015, "1/V", "Bouc-Wen beta", ge=0)
    hysteresis_gamma: float = param(0.005, "1/V", "Bouc-Wen gamma")
    amplifier_bandwidth: float = param(20e3, "Hz", "amplifier bandwidth f_c (SVR150/3)", gt=0)
    u_min: float = param(-30.0, "V", "lowest amplifier command")
    u_max: float = param(150.0, "V", "highest amplifier command")
    mass_scale: float = param(1.0, "1", "nominal mass m_n / m (model error)", gt=0)
    stiffness_feedforward: bool = param(True, "1", "feed the nominal stiffness k_n x forward")
    position_noise: float = param(0.0, "m", "position sensor noise RMS (e.g. 1e-9)", ge=0)
    force_noise: float = param(0.0, "N", "force sensor noise RMS (e.g. 0.01)", ge=0)
    position_quantization: float = param(0.0, "m", "position sensor resolution", ge=0)
    seed: int = param(0, "1", "seed of the sensor noise")
    fault_start: float = param(-1.0, "s", "start of a position-sensor NaN fault (< 0: none)")
    fault_duration: float = param(0.0, "s", "duration of the sensor fault", ge=0)

    @model_validator(mode="after")
    def _check(self) -> PztParams:
        if self.D * self.T >= 2.0:
            raise ParameterError(
                "D", self.D, f"D*T < 2 for the discrete law (T = {self.T:g} s: D < {2 / self.T:g} 1/s)"
            )
        if self.u_max <= self.u_min:
            raise ParameterError("u_max", self.u_max, f"u_max > u_min = {self.u_min:g} V")
        if self.duration < self.T:
            raise ParameterError("duration", self.duration, f"duration >= T = {self.T:g} s")
        return self


def build(p: PztParams) -> dict[str, Any]:
    """Plant, world, controller, sensors and timing of the scenario (inspectable before running)."""
    plant = PiezoStack(
        stroke=p.stroke,
        blocking_force=p.blocking_force,
        v_max=p.v_max,
        mass=p.mass,
        damping_ratio=p.damping_ratio,
        hysteresis=(p.hysteresis_a, p.hysteresis_beta, p.hysteresis_gamma),
        amplifier_bandwidth=p.amplifier_bandwidth,
        x0=p.x_r_offset + p.x_r_amplitude,
    )
    world = OneDofWorld(plant, UnilateralSpring(p.x_e, p.k_e, p.c_e, t_on=p.contact_time))
    reference = Sinusoid(p.x_r_offset, p.x_r_amplitude, p.x_r_omega)
    manifold = ForceLimitedTracking(
        JointTask([0], 1),
        reference,
        p.C,
        force_signal="F_e",
        F_r=p.F_r,
        eta_F=p.eta_F,
        D_F=p.D_F,
        delta_x=p.delta_x,
        error_rate="difference",
    )
    model = plant.nominal_model(
        mass_scale=p.mass_scale, stiffness_feedforward=p.stiffness_feedforward
    )
    controller = SlidingModeController(
        model,
        [Level("x", [manifold], Linear(p.D))],
        estimator=EquivalentControlEstimate(),  # previous-sample estimate, eq. (8)
        actuation=GainActuation(plant.k_u, ClipSaturation(p.u_min, p.u_max)),
        period=p.T,
        position_signal="x",
        command_names=["u"],
        torque_names=["f"],
    )
    faults = ((p.fault_start, p.fault_start + p.fault_duration),) if p.fault_start >= 0 else ()
    sensors = [
        Sensor("x", noise_std=p.position_noise, quantization=p.position_quantization,
               faults=faults),
        Sensor("F_e", noise_std=p.force_noise),
    ]
    timing = Timing(p.T, p.T / p.substeps, p.duration)
    return {
        "plant": plant,
        "world": world,
        "reference": reference,
        "controller": controller,
        "sensors": sensors,
        "timing": timing,
        "tau_init": [plant.k_u * plant.u0],
    }


METRIC_SPECS = {
    "rms_error_free": MetricSpec("m", "RMS(x - x_r), free motion t in [0.5, 2 pi) s (true x)"),
    "max_error_free": MetricSpec("m", "max |x - x_r|, free motion t in [0.5, 2 pi) s"),
    "rms_error_position_contact": MetricSpec(
        "m", "RMS(x - x_r) in position mode, t >= contact_time + 0.5 s, without the 10 ms after "
        "each force-to-position switch"),
    "max_error_position_contact": MetricSpec("m", "max |x - x_r| over the same samples"),
    "mode_switches": MetricSpec("1", "number of switches of the force-limit mode"),
    "contact_cycles": MetricSpec("1", "number of contact intervals (F_e > 0)"),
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
}


def compute_metrics(traj: Any, p: PztParams) -> dict[str, Any]:
    """The metrics of physics notes C.4 from the trajectory (true x and F_e)."""
    t = traj["t"]
    e = traj["x"] - traj["x_ref"]
    fm = traj["force_mode"] > 0.5
    Fe = traj["F_e"]
    free = (t >= 0.5) & (t < min(p.contact_time, TWO_PI))
    entries = t[1:][np.diff(fm.astype(int)) == 1]
    exits = t[1:][np.diff(fm.astype(int)) == -1]
    limited = fm & mt.exclude_after(t, entries, 5e-3)
    pos2 = (~fm) & (t >= p.contact_time + 0.5) & mt.exclude_after(t, exits, 10e-3)
    cycles = len(mt.segments((Fe > 0) & (t >= p.contact_time)))
    switches = mt.transitions(traj["force_mode"])
    m: dict[str, Any] = {
        "rms_error_free": mt.rms(e, free),
        "max_error_free": mt.max_abs(e, free),
        "rms_error_position_contact": mt.rms(e, pos2),
        "max_error_position_contact": mt.max_abs(e, pos2),
        "mode_switches": switches,
        "contact_cycles": cycles,
        "switches_per_cycle": switches / cycles if cycles else 0.0,
        "samples_force_mode": int(np.count_nonzero(fm)),
        "rms_force_error_limited": mt.rms(Fe - p.F_r, limited),
        "max_force_error_limited": mt.max_abs(Fe - p.F_r, limited),
        "force_overshoot": float(np.max(Fe[fm] - p.F_r)) if fm.any() else math.nan,
        "max_giveway": float(np.max(-e[fm])) if fm.any() else math.nan,
        "max_F_e": float(np.max(Fe)),
        "u_min_used": float(np.min(traj["u"])),
        "u_max_used": float(np.max(traj["u"])),
        "saturated_samples": int(np.count_nonzero(traj["saturated"] > 0.5)),
        "fault_samples": int(np.count_nonzero(traj["fault"] != 0)),
    }
    return m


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


@register
class PztForceLimit(Scenario):
    name = "pzt-force-limit"
    summary = "PZT stack: position tracking with a force limit on a load cell (paper Fig. 1)"
    Params = PztParams

    def channel_docs(self) -> dict[str, tuple[str, str]]:
        return CHANNELS

    def execute(self, p: Any, progress: Any = None) -> RunResult:
        parts = build(p)
        traj = simulate(
            parts["world"],
            parts["controller"],
            parts["sensors"],
            parts["timing"],
            seed=p.seed,
            tau_init=parts["tau_init"],
            progress=progress,
            meta={"scenario": self.name},
        )
        x_ref = parts["reference"].sample(traj["t"])[:, 0]
        traj = traj.renamed({"sigma_x": "sigma", "e_x_0": "e_meas"})
        traj = traj.with_channels({"x_ref": x_ref})
        traj.specs.update({k: ChannelSpec(u, d) for k, (u, d) in CHANNELS.items()})
        return RunResult(self.name, p, traj, compute_metrics(traj, p), METRIC_SPECS)

    def figures(self, result: RunResult, outdir: Path) -> list[Path]:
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
        p: Any = result.params
        a1.set_title(f"PZT position tracking with force limit $F_r$ = {p.F_r:g} N")
        a2.plot(t, tr["F_e"][s], "tab:red", lw=1.2, label="$F_e$")
        a2.axhline(p.F_r, color="k", ls="--", lw=1, label="$F_r$")
        shade(a2, t, fm)
        a2.set_ylabel("contact force [N]")
        a2.set_xlabel("time [s]")
        a2.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        return [save(fig, outdir / "fig1_pzt_force_limit.png")]
