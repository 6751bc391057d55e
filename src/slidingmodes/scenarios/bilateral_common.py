"""Shared parts of the bilateral and multilateral scenarios (physics notes D.2, D.3).

Not a scenario itself: the parameter fields every teleoperation scenario has (master axis, the
geared micro-stage slave 1:1000, operator, controller gains, timing, sensors, link), the
controller built from coupling manifolds, the sensors, the master/slave sites, the transparency
metrics and the figure panels.

Slave stage (paper: PI M-232.17, gear 1:1000; physics notes D.3): a motor of inertia J on a
gear N and a lead screw of lead l moves the stage by r = l / (2 pi N) per motor radian; reflected
to the stage, m_s = J / r^2 = 3.95e6 kg, b_s = b_mot / r^2, F_c,s = tau_c / r, |f_s| <=
tau_max / r, and an encoder of n counts per motor revolution resolves 2 pi r / n = 0.5 nm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..analysis import metrics as mt
from ..control.actuation import Actuation, DirectActuation
from ..control.controller import Level, SlidingModeController
from ..control.estimators import DisturbanceObserver, EquivalentControlEstimate
from ..control.model import ConstantInertiaModel, ControlModel
from ..control.reaching import Linear
from ..control.saturation import ClipSaturation
from ..errors import ParameterError
from ..manifolds.base import Manifold
from ..manifolds.bilateral import check_design
from ..sim.bilateral_world import CoupledAxesWorld
from ..sim.link import Link, Site
from ..sim.sensors import Sensor
from .base import MetricSpec, ScenarioParams, param

FloatArray = Any


class TeleopBase(ScenarioParams):
    """Fields shared by the teleoperation scenarios (SI units): couplings, slave stage,
    operator, timing, sensors and link."""

    alpha: float = param(20.0 / 3.0, "1", "position scaling x_m / x_s (paper: 20/3)", gt=0)
    beta: float = param(1.0, "1", "force scaling: the operator feels beta F_e (paper: 1)", gt=0)
    gamma: float | None = param(None, "1", "slave weight of the force mode, sigma_F = x_m' + "
                                "gamma x_s' - ... (None: alpha; alpha + gamma != 0)")
    C_x: float = param(20.0, "1/s", "position-manifold slope C_x", gt=0)
    D_x: float = param(100.0, "1/s", "reaching gain of the position manifold D_x", gt=0)
    D_F: float = param(60.0, "1/s", "reaching gain of the force manifold D_F (60: the least "
                       "damped pole of the sampled force loop is real; notes D.3 use 100, whose "
                       "157 Hz pole the 0.5 nm slave encoder excites)", gt=0)
    M_v: float = param(1.0, "kg", "virtual tool mass M_v = (1 + gamma/alpha)/K_F "
                       "(> nominal master mass)", gt=0)
    B_v: float = param(100.0, "N s/m", "virtual tool damping B_v", ge=0)
    coulomb_speed: float = param(1e-4, "m/s", "tanh smoothing speed v_s of Coulomb friction", gt=0)
    slave_mass_scale: float = param(1.0, "1", "nominal / true slave mass (model error)", gt=0)
    slave_motor_inertia: float = param(1e-7, "kg m^2", "slave motor + gear inertia J", gt=0)
    slave_gear: float = param(1000.0, "1", "slave gear reduction N (paper: 1:1000)", gt=0)
    slave_lead: float = param(1e-3, "m", "slave lead-screw lead per revolution", gt=0)
    slave_motor_damping: float = param(1e-7, "N m s/rad", "slave viscous friction at the motor",
                                       ge=0)
    slave_motor_coulomb: float = param(2e-4, "N m", "slave Coulomb friction at the motor", ge=0)
    slave_torque_limit: float = param(1e-2, "N m", "slave motor torque bound", gt=0)
    slave_encoder_counts: int = param(2048, "1/rev", "slave encoder counts per motor revolution "
                                      "(512 ppr x4; 0: ideal)", ge=0)
    force_noise: float = param(0.0, "N", "RMS noise of the force sensors F_h, F_e (e.g. 0.02)",
                               ge=0)
    C_h: float = param(5000.0, "N/m", "operator stiffness C_h (paper: C_m = 5000)", gt=0)
    B_h: float = param(25.0, "N s/m", "operator damping B_h (paper: Q_m = 25)", gt=0)
    path_period: float = param(20.0, "s", "period of the operator's intended path", gt=0)
    T: float = param(1e-3, "s", "control period (ZOH output; paper: 1 ms)", gt=0)
    sensor_period: float = param(1e-4, "s", "sensor sampling period (paper: 100 us)", gt=0)
    average: bool = param(True, "1", "average the sensor samples over the control period")
    substeps: int = param(2, "1", "RK4 steps per sensor period", ge=1)
    metrics_start: float = param(1.0, "s", "metrics use t >= metrics_start", ge=0)
    delay: float = param(0.0, "s", "one-way link delay between master and slave side "
                         "(a multiple of T)", ge=0)
    loss: float = param(0.0, "1", "packet-loss probability of the link", ge=0, lt=1)
    split: bool = param(False, "1", "run master and slave side as two controllers over the link "
                        "(automatic when delay or loss > 0)")
    seed: int = param(0, "1", "seed of sensor noise and packet losses")

    @property
    def gamma_value(self) -> float:
        return self.alpha if self.gamma is None else float(self.gamma)

    def common_checks(self, k_e_felt: float, m_m_nominal: float,
                      master_mass_scale: float = 1.0) -> None:
        """Timing, link and the design rules (physics notes D.2), before anything runs.

        Args:
            k_e_felt: environment stiffness the operator feels through the couplings [N/m].
            m_m_nominal: the nominal master mass (largest handle inertia in 2-D) [kg].
        """
        r = self.T / self.sensor_period
        if abs(r - round(r)) > 1e-6 * r or round(r) < 1:
            raise ParameterError("sensor_period", self.sensor_period,
                                 f"a divisor of the control period T = {self.T:g} s")
        Link(self.delay, self.loss, self.seed).delay_steps(self.T)
        check_design(T=self.T, n_avg=round(r) if self.average else 1, C_x=self.C_x,
                     D_x=self.D_x, D_F=self.D_F, M_v=self.M_v,
                     m_m_nominal=m_m_nominal, B_v=self.B_v,
                     B_h=self.B_h, C_h=self.C_h, k_e=k_e_felt, alpha=self.alpha, beta=self.beta,
                     link_delay=self.delay,
                     mass_ratio=max(master_mass_scale, self.slave_mass_scale))


class TeleopParams(TeleopBase):
    """The 1-DOF master axis on top of :class:`TeleopBase` (physics notes D.3)."""

    master_mass: float = param(0.3, "kg", "master mass m_m", gt=0)
    master_damping: float = param(0.5, "N s/m", "master viscous friction b_m", ge=0)
    master_coulomb: float = param(0.2, "N", "master Coulomb friction (tanh)", ge=0)
    coulomb_speed: float = param(1e-4, "m/s", "tanh smoothing speed v_s of Coulomb friction", gt=0)
    master_force_limit: float = param(20.0, "N", "master actuator bound |f_m|", gt=0)
    master_mass_scale: float = param(1.0, "1", "nominal / true master mass (model error)", gt=0)
    master_resolution: float = param(0.0, "m", "master encoder step at the handle (0: ideal; "
                                     "e.g. 10e-6)", ge=0)

    def axis_checks(self, k_e_felt: float) -> None:
        """:meth:`common_checks` with the 1-DOF master's nominal mass and mass error."""
        self.common_checks(k_e_felt, self.master_mass * self.master_mass_scale,
                           self.master_mass_scale)


def slave_stage(p: TeleopBase) -> dict[str, float]:
    """Reflected slave-stage quantities (module docstring): mass [kg], damping [N s/m],
    coulomb [N], force_limit [N], resolution [m], r [m/rad]."""
    r = p.slave_lead / (2.0 * math.pi * p.slave_gear)
    return {
        "r": r,
        "mass": p.slave_motor_inertia / r**2,
        "damping": p.slave_motor_damping / r**2,
        "coulomb": p.slave_motor_coulomb / r,
        "force_limit": p.slave_torque_limit / r,
        "resolution": 2.0 * math.pi * r / p.slave_encoder_counts if p.slave_encoder_counts else 0.0,
    }


def make_controller(
    p: TeleopBase,
    manifolds: Sequence[Manifold],
    gains: Sequence[float],
    nominal_masses: Sequence[float],
    bounds: Sequence[float],
    names: Sequence[str],
    *,
    local_estimate: bool = True,
    model: ControlModel | None = None,
    actuation: Actuation | None = None,
    command_names: Sequence[str] | None = None,
    torque_names: Sequence[str] | None = None,
) -> SlidingModeController:
    """Eq. (8) on one level holding every coupling manifold; per-device clipped forces.

    ``names`` name the devices' forces (``f_<name>``) unless ``command_names`` and
    ``torque_names`` are given; ``model`` and ``actuation`` replace the constant-inertia model
    and the clipped direct forces (the x-y master).

    The unknown dynamics are estimated per device from the previous sample
    (``local_estimate=True``: the joint-level disturbance observer of eq. (7) with g = inf,
    tau_dis(k) = tau_{k-1} - M_n (v_k - v_{k-1})/T). With velocities from position differences
    and the couplings' drifts (C_x zeta_x' and -K_F (zeta_F - B_v x_m')) this is algebraically
    the same law as the modal estimate of eq. (8), d(k) = (sigma_k - sigma_{k-1})/T -
    J P tau_{k-1} (``local_estimate=False``), but each device's command then needs only its own
    disturbance estimate: tau = tau_dis + M_n A^-1 (-drift - D sigma). That is what lets the
    controller be split over a link into a master side and a slave side.

    The compound plant's masses differ by ~1e7 (0.3 kg against 3.95e6 kg), so the relative
    eigenvalues of J P J^T are ~1e-6 to 1e-9 although the modal matrix is well conditioned:
    the rank tolerance is set far below them (the modal map is exact, not damped).
    """
    b = np.asarray(bounds, dtype=float)
    return SlidingModeController(
        model or ConstantInertiaModel(np.diag(np.asarray(nominal_masses, dtype=float))),
        [Level("coupling", list(manifolds), Linear(np.asarray(gains, dtype=float)))],
        estimator=DisturbanceObserver(math.inf) if local_estimate else EquivalentControlEstimate(),
        actuation=actuation or DirectActuation(ClipSaturation(-b, b)),
        period=p.T,
        position_signal="q",
        command_names=list(command_names or [f"f_{n}" for n in names]),
        torque_names=list(torque_names or [f"tau_{n}" for n in names]),
        rank_tol=1e-14,
    )


def make_sensors(p: TeleopBase, world: CoupledAxesWorld,
                 resolutions: Sequence[float]) -> list[Sensor]:
    """Position sensor x_<device> (with its resolution) and force sensor per device, sampled
    every sensor_period and averaged over the control period."""
    out = []
    for d, res in zip(world.devices, resolutions):
        out.append(Sensor(f"x_{d.name}", period=p.sensor_period, average=p.average,
                          quantization=res))
    for d in world.devices:
        out.append(Sensor(d.force_signal, period=p.sensor_period, average=p.average,
                          noise_std=p.force_noise))
    return out


def make_sites(p: TeleopBase, world: Any,
               factory: Callable[[], SlidingModeController]) -> tuple[list[Site], Link]:
    """One central site, or master side + slave side when split (or the link is not ideal)."""
    link = Link(p.delay, p.loss, p.seed)
    if p.split or not link.ideal:
        masters = [i for i, nm in enumerate(world.names) if nm.startswith("m")]
        slaves = [i for i, nm in enumerate(world.names) if nm.startswith("s")]
        return [Site("master", factory(), masters), Site("slave", factory(), slaves)], link
    return [Site("central", factory(), list(range(world.n_devices)))], link


# ---------------------------------------------------------------------------------------------
# metrics
def transparency_metrics(
    t: FloatArray, e_x: FloatArray, e_F: FloatArray, contact_x: FloatArray,
    contact_F: FloatArray, start: float,
) -> dict[str, float]:
    """RMS and max of e_x [m] and e_F [N], free and in contact, over t >= start."""
    w = t >= start
    fx, cx = w & ~contact_x, w & contact_x
    fF, cF = w & ~contact_F, w & contact_F
    return {
        "rms_ex_free": mt.rms(e_x, fx),
        "rms_ex_contact": mt.rms(e_x, cx),
        "max_ex_free": mt.max_abs(e_x, fx),
        "max_ex_contact": mt.max_abs(e_x, cx),
        "rms_eF_free": mt.rms(e_F, fF),
        "rms_eF_contact": mt.rms(e_F, cF),
        "max_eF_contact": mt.max_abs(e_F, cF),
    }


TRANSPARENCY_SPECS = {
    "rms_ex_free": MetricSpec("m", "RMS e_x = x_m/alpha - x_s (slave units), free (F_e = 0), "
                              "t >= metrics_start"),
    "rms_ex_contact": MetricSpec("m", "RMS e_x in contact (F_e > 0)"),
    "max_ex_free": MetricSpec("m", "max |e_x|, free"),
    "max_ex_contact": MetricSpec("m", "max |e_x|, in contact"),
    "rms_eF_free": MetricSpec("N", "RMS e_F = F_h - beta F_e, free"),
    "rms_eF_contact": MetricSpec("N", "RMS e_F in contact"),
    "max_eF_contact": MetricSpec("N", "max |e_F| in contact"),
}


def peak(x: FloatArray, mask: FloatArray) -> float:
    """max of x over mask; NaN if the mask is empty (a run shorter than metrics_start)."""
    a = np.asarray(x)[mask]
    return float(np.max(a)) if a.size else math.nan


def saturation_fraction(traj: Any, name: str, bound: float) -> float:
    """Fraction of control samples with the request of device ``name`` beyond its bound."""
    req = np.abs(traj[f"f_{name}_req"])
    return float(np.mean(req > bound * (1.0 + 1e-12)))


def lost_packets(traj: Any) -> int:
    return int(sum(np.count_nonzero(traj[k] > 0.5) for k in traj if k.startswith("lost_")))

