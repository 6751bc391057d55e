"""The modes of each scenario family and their operating points.

* ``pzt-force-limit``: position mode in free motion (before the load cell is there), position
  mode in contact (F_e = F_r / 2), force mode (F_e = F_r, the reference 0.3 um above the
  position). The Bouc-Wen hysteresis is linearized at h = 0 (its small-signal slope a d is a
  25 % loss of actuator gain; its offset mode is outside the loop).
* ``boundary-layer``: each linear law at the study's representative T, at x = 0, at rest.
  Relays have no linear model (:mod:`.describing` gives their chattering instead).
* ``bilateral-1dof`` / ``bilateral-delay``: free motion (slave 0.5 mm before the wall) and
  contact (F_e = half the largest quasi-static force), with the operator's impedance; Coulomb
  friction is linearized at the quasi-static velocities of the operator's stroke at that instant
  (tanh slope), the wall as its spring.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..analysis.linear.mode import ModeSpec, SiteSpec
from ..analysis.linear.plant import OperatingPoint
from ..core.types import FloatArray
from ..errors import ModelError, ParameterError
from ..experiment.built import BuiltRun, BuiltSites
from ..plants.piezo import PiezoStack
from ..sim.bilateral_world import CoupledAxesWorld
from .adapter import LawParts

#: the longest one-way link delay [control periods] the linear analysis models (one state per
#: period per delayed signal; its controller identification grows with it: 5 periods ~12 s of
#: CPU for ``analyze``, 10 ~30 s, 50 ~7 min); beyond it ``run`` says there is no linear check
MAX_DELAY_STEPS = 10


def _pzt_time(p: Any, x: float, after: float) -> float | None:
    """The first time >= ``after`` [s] at which the reference x_r(t) equals ``x`` [m] (None: it
    never does)."""
    c = (x - p.x_r_offset) / p.x_r_amplitude
    if not -1.0 <= c <= 1.0:
        return None
    w = p.x_r_omega
    base = math.acos(c) / w  # cos(w t) = c
    period = 2 * math.pi / w
    for k in range(0, 100):
        for tt in (base + k * period, (period - base % period) + k * period):
            if tt >= after:
                return tt
    raise ParameterError("contact_time", after, "a finite contact time")  # pragma: no cover


def pzt_modes(parts: BuiltRun, p: Any, skipped: dict[str, str] | None = None
              ) -> list[ModeSpec]:
    """The PZT's modes (module docstring); a mode the run never enters (the reference never
    presses the load cell that far) is left out, with the reason in ``skipped``."""
    pl = parts.plant
    if not isinstance(pl, PiezoStack):
        raise ParameterError("plant", type(pl).__name__, "a piezo stack")
    T = parts.timing.control_period
    world, sensors, ctrl = parts.world, parts.sensors, parts.controller
    scales = {"x": 1e-6, "F_e": 1.0}
    out = []
    a = pl.hysteresis[0]
    note = (f"Bouc-Wen hysteresis linearized at h = 0: actuator gain (1 - a) = {1 - a:g} of "
            "k_u at small signals")

    def spec(name: str, t: float, x: float, F: float) -> ModeSpec:
        u = (pl.k * x + F) / pl.k_u
        op = OperatingPoint(t, np.array([x, 0.0, u, 0.0]), np.array([u]), np.zeros(4))
        return ModeSpec(name, world, sensors, T, op, parts.tau_init,
                        [SiteSpec(ctrl, [0])], outputs=["x", "F_e"], scales=scales,
                        notes=[note])

    x_free = p.x_r_offset + p.x_r_amplitude * math.cos(p.x_r_omega * 1.0)
    t_free = min(1.0, 0.5 * p.contact_time) if p.contact_time > 0 else 1.0
    out.append(spec("position/free", t_free, x_free if p.contact_time > 0 else p.x_e - 1e-6,
                    0.0))
    if p.k_e > 0:
        x_c = p.x_e + 0.5 * p.F_r / p.k_e
        F_f = p.F_r * (1 + 1e-3) + 1e-6
        x_f = p.x_e + F_f / p.k_e
        for name, x, xr, F in (("position/contact", x_c, x_c, 0.5 * p.F_r),
                               ("force", x_f, x_f + 3e-7, F_f)):
            t = _pzt_time(p, xr, p.contact_time + 1e-3)
            if t is None:
                if skipped is not None:
                    skipped[name] = (f"not entered: the reference (at most "
                                     f"{(p.x_r_offset + p.x_r_amplitude) * 1e6:.4g} um) never "
                                     f"reaches {xr * 1e6:.4g} um, where the load cell's force "
                                     f"would be {F:.4g} N")
                continue
            out.append(spec(name, t, x, F))
    return out


def boundary_layer_mode(parts: LawParts, law: str) -> ModeSpec:
    """One linear law of boundary-layer at x = 0, at rest."""
    ax = parts.plant
    T = parts.timing.control_period
    op = OperatingPoint(0.0, np.array([0.0, 0.0]), np.array([0.0]), np.zeros(2))
    return ModeSpec(f"law {law}", parts.world, parts.sensors, T, op, None,
                    [SiteSpec(parts.controller, [0])], outputs=["x"],
                    scales={"x": 1e-3, "v": 1e-3},
                    notes=[f"plant linearized at x = 0 (10 sin x -> 10 x), m = {ax.mass:g} kg"])


def _bilateral_op(bp: Any, contact: bool) -> tuple[float, FloatArray]:
    """(t, y) of the free or contact operating point, quasi-static along the operator's path."""
    alpha, beta, kx = bp.alpha, bp.beta, bp.k_e
    Ch = bp.C_h
    w = 2 * math.pi / bp.path_period
    s_of = lambda t: bp.stroke * (1 - math.cos(w * t))  # noqa: E731
    sd_of = lambda t: bp.stroke * w * math.sin(w * t)  # noqa: E731
    ts = np.linspace(0.0, 0.5 * bp.path_period, 2001)
    if not contact:
        target = alpha * (bp.x_w - 0.5e-3)
        t = float(ts[np.argmin(np.abs(np.array([s_of(x) for x in ts]) - target))])
        xm, vm = s_of(t), sd_of(t)
    else:
        xh_max = 2 * bp.stroke
        keff = Ch + beta * kx / alpha
        Fmax = beta * kx * ((Ch * xh_max + beta * kx * bp.x_w) / keff / alpha - bp.x_w)
        if Fmax <= 0:
            raise ParameterError("k_e", kx, "a wall the slave reaches")
        xs_t = bp.x_w + 0.5 * Fmax / (beta * kx)
        xm_of = lambda t: (Ch * s_of(t) + beta * kx * bp.x_w) / keff  # noqa: E731
        t = float(ts[np.argmin(np.abs(np.array([xm_of(x) for x in ts]) - alpha * xs_t))])
        xm, vm = xm_of(t), Ch * sd_of(t) / keff
    y = np.array([xm, xm / alpha, vm, vm / alpha])
    return t, y


def bilateral_modes(parts: BuiltSites, bp: Any) -> list[ModeSpec]:
    """Free motion and contact of a 1-DOF teleoperator (module docstring)."""
    world, sensors = parts.world, parts.sensors
    if not isinstance(world, CoupledAxesWorld) or world.n != 2:
        raise ParameterError("plant", type(world).__name__, "a master-slave teleoperator")
    T = parts.timing.control_period
    sites = parts.sites
    d = parts.link.delay_steps(T) if len(sites) > 1 else 0
    if d > MAX_DELAY_STEPS:
        raise ModelError(
            f"the link delay of {d} control periods is beyond what the linear analysis models "
            f"(at most {MAX_DELAY_STEPS}: its cost grows with the delay)")
    labels = [s.label for s in sensors]
    if len(sites) > 1:
        site_specs = []
        for s in sites:
            own = [lb for lb, sn in zip(labels, sensors)
                   if world.signal_owner(sn.signal) in s.devices]
            site_specs.append(SiteSpec(s.controller, list(s.devices), own, s.name))
    else:
        site_specs = [SiteSpec(parts.controller, list(range(world.n_u)))]

    def assemble(view: dict[str, FloatArray]) -> dict[str, FloatArray]:
        sig = dict(view)
        sig["q"] = world.measured_q(view)
        return sig

    out = []
    for contact in (False, True):
        if contact and bp.k_e <= 0:
            continue
        t, y = _bilateral_op(bp, contact)
        op = OperatingPoint(t, y, np.zeros(world.n_u), np.concatenate([y[2:], np.zeros(2)]))
        out.append(ModeSpec(
            "contact" if contact else "free", world, sensors, T, op, parts.tau_init,
            site_specs, outputs=["x_m", "x_s", "F_h", "F_e"], delay_steps=d,
            assemble=assemble, scales={lb: (1e-3 if lb.startswith("x") else 1.0)
                                       for lb in labels},
            notes=[f"operating point at t = {t:.3g} s of the stroke: x_m = {y[0] * 1e3:.4g} mm, "
                   f"x_m' = {y[2] * 1e3:.3g} mm/s (Coulomb friction: tanh slope there)",
                   f"link: one-way delay {d} control periods" if len(sites) > 1 else
                   "centralized controller (no link)"]))
    return out
