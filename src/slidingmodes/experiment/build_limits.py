"""Build the ``[limits]`` table: the limit manifolds and the limited controller (issue 11)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.controller import Level, SlidingModeController
from ..control.estimators import DisturbanceObserver
from ..control.limited import LimitedController
from ..core.model import Context, ControlModel
from ..errors import ConfigError
from ..manifolds.limits import (
    DistanceLimit,
    PlaneLimit,
    UnilateralLimit,
    braking_gains,
    joint_position_limits,
    joint_velocity_limits,
    urdf_limits,
    velocity_activation,
)
from .build_parts import InitialState
from .schema_limits import LimitsSpec


def limit_manifolds(spec: LimitsSpec, mdl: ControlModel, start: InitialState
                    ) -> list[UnilateralLimit]:
    """Every limit of ``spec`` (joint bounds from the model's URDF unless given)."""
    nv = mdl.nv
    needs_urdf = (spec.joints != "none" and (spec.lower is None or spec.upper is None)) or (
        spec.velocity and spec.velocity_max is None) or (spec.torque and spec.torque_max is None)
    urdf = urdf_limits(mdl) if needs_urdf else {}
    if getattr(mdl, "nq", nv) != nv and spec.joints != "none":
        raise ConfigError("limits.joints: joint limits need nq = nv (revolute/prismatic joints)")
    joints = (list(range(nv)) if spec.joints == "all" else [] if spec.joints == "none"
              else list(spec.joints))
    out: list[UnilateralLimit] = []
    gains: dict[str, Any] = {"G": spec.G, "D": spec.D, "delta": spec.delta}
    if joints:
        lo = urdf["lower"] if spec.lower is None else np.asarray(spec.lower, dtype=float)
        hi = urdf["upper"] if spec.upper is None else np.asarray(spec.upper, dtype=float)
        for name, a in (("limits.lower", lo), ("limits.upper", hi)):
            if a.size != nv:
                raise ConfigError(f"{name}: {a.size} values, the robot has {nv} joints")
        out += joint_position_limits(nv, joints, lo, hi, margin=spec.margin,
                                     activation=spec.activation, **gains)
        if spec.velocity:
            vm = urdf["velocity"] if spec.velocity_max is None else np.asarray(spec.velocity_max)
            Dv, av = velocity_gains(spec, mdl, start)
            out += joint_velocity_limits(nv, joints, vm, scale=spec.velocity_scale, D=Dv,
                                         delta=spec.delta, activation=av)
    for i, p in enumerate(spec.planes):
        point = start.frame_position(p.frame) if p.point == "initial" else p.point
        kw = dict(gains, activation=p.activation)
        if p.name:
            kw["name"] = p.name
        try:
            out.append(PlaneLimit(mdl, p.frame, point=point, normal=p.normal, margin=p.margin,
                                  **kw))
        except KeyError as exc:  # pragma: no cover - frame_id raises ModelError
            raise ConfigError(f"limits.planes[{i}].frame: {exc}") from exc
    for dspec in spec.distances:
        kw = dict(gains, activation=dspec.activation)
        if dspec.name:
            kw["name"] = dspec.name
        out.append(DistanceLimit(mdl, dspec.frame_a, dspec.frame_b, distance=dspec.distance,
                                 **kw))
    apply_braking(out, spec, mdl, start)
    return out


def apply_braking(limits: list[UnilateralLimit], spec: LimitsSpec, mdl: ControlModel,
                  start: InitialState) -> None:
    """Give every position-type limit the braking curve the effort, rate and velocity limits
    allow (``braking_gains`` at q_0: G, D, reach, activation), when all three are on; the
    velocity bound of each joint is its velocity limit (URDF x velocity_scale)."""
    tm = torque_bounds(spec, mdl)
    if tm is None or spec.rate is None or not spec.velocity:
        return
    vm = (urdf_limits(mdl)["velocity"] if spec.velocity_max is None
          else np.asarray(spec.velocity_max, dtype=float))
    if vm.size != mdl.nv:
        raise ConfigError(f"limits.velocity_max: {vm.size} values, the robot has {mdl.nv} joints")
    ms = mdl.evaluate(start.q0, np.zeros(mdl.nv))
    ctx = Context(0.0, start.period, start.q0, np.zeros(mdl.nv), {}, ms)
    for lim in limits:
        if lim.kind != "position":
            continue
        J = np.asarray(lim.task.compute(ctx).J, dtype=float)[0]
        b = braking_gains(J, ms.P, ms.n, tm, spec.rate, spec.velocity_scale * vm, G=lim.G,
                          D=lim.D, activation=lim.activation)
        lim.G, lim.D, lim.reach, lim.activation = b.G, b.D, b.reach, b.activation


def velocity_gains(spec: LimitsSpec, mdl: ControlModel, start: InitialState
                   ) -> tuple[np.ndarray | float, np.ndarray | float]:
    """The velocity limits' reaching gain and activation margin: derived from the effort and
    rate limits and the inertia at q_0 (``velocity_activation``) when both limits are on, else
    the limits' D entering at the bound. D_v is capped at D."""
    tm = torque_bounds(spec, mdl)
    if tm is None or spec.rate is None:
        return spec.D, 0.0
    P = mdl.evaluate(start.q0, np.zeros(mdl.nv)).P
    Dv, av = velocity_activation(tm, spec.rate, np.diag(P))
    return np.minimum(Dv, spec.D), av


def torque_bounds(spec: LimitsSpec, mdl: ControlModel) -> np.ndarray | None:
    """tau_max (nv,) of ``spec``: the URDF effort limits unless given; None when off."""
    if not spec.torque:
        return None
    tm = urdf_limits(mdl)["effort"] if spec.torque_max is None else np.asarray(
        spec.torque_max, dtype=float)
    if tm.size != mdl.nv:
        raise ConfigError(f"limits.torque_max: {tm.size} values, the robot has {mdl.nv} joints")
    return tm


def controller(spec: LimitsSpec | None, mdl: ControlModel, levels: list[Level],
               start: InitialState, **kw: Any) -> SlidingModeController:
    """The run's controller: :class:`LimitedController` when ``spec`` is enabled, else the
    plain :class:`SlidingModeController` (``kw``: its arguments)."""
    if spec is None or not spec.enabled:
        return SlidingModeController(mdl, levels, **kw)
    return LimitedController(mdl, levels, limits=limit_manifolds(spec, mdl, start),
                             torque_limit=torque_bounds(spec, mdl), rate_limit=spec.rate,
                             priority=spec.priority, weights=spec.weights, **kw)


def describe_limits(ctl: SlidingModeController) -> list[dict[str, str]]:
    """One row per limit of a built controller (name, kind, bound with unit, gains), then the
    torque bounds and the rate limit; empty without limits (``slidingmodes describe``)."""
    if not isinstance(ctl, LimitedController):
        return []
    rows: list[dict[str, str]] = []
    for lim in ctl.limits:
        unit = lim.task.unit if lim.kind == "position" else f"{lim.task.unit}/s"
        rel = "<=" if lim.side == "upper" else ">="
        gains = (f"G = {lim.G:.4g} 1/s, D = {lim.D:.4g} 1/s, activation {lim.activation:.4g} "
                 f"{lim.task.unit}, reach {lim.reach:.4g} {lim.task.unit}/s"
                 if lim.kind == "position" else f"D = {lim.D:.4g} 1/s, margin "
                 f"{lim.activation:.4g} {lim.task.unit}/s")
        gains += f", inset {lim.inset:.4g} {unit}, priority group {lim.priority}"
        rows.append({"name": lim.name, "kind": f"{lim.kind} ({type(lim.task).__name__})",
                     "bound": f"{rel} {lim.bound:.6g} {unit}", "law": gains})
    if ctl.torque_limit is not None:
        rows.append({"name": "torque", "kind": "torque box (inside the hierarchy)",
                     "bound": "|tau| <= " + ", ".join(f"{x:g}" for x in ctl.torque_limit)
                     + " N m", "law": "fixed at the bound, levels re-solved"})
    rows.append({"name": "rate_limit", "kind": "actuation torque rate",
                 "bound": "off" if ctl.rate_limit is None else f"{ctl.rate_limit:g} N m/s",
                 "law": "|tau_k - tau_{k-1}| <= rho T"})
    return rows


def check_velocity_noise(ctl: SlidingModeController, quantization: float, sensor: str,
                         q0: np.ndarray) -> None:
    """Refuse a rate limit that a differenced, quantized velocity makes impossible.

    With ``velocity_signal`` none the velocity is (q_k - q_{k-1}) / T; a position quantized by
    delta makes it jump by delta / T, so v_k - v_{k-1} reaches 2 delta / T. The disturbance
    observer (eq. (7)) turns that into a torque step a M_jj 2 delta / T^2 per sample
    (a = 1 - exp(-g T)) from the noise alone: above rho T the rate box is active at every
    sample and the limits cannot be held (measured on examples/ur5_limits.toml with a differenced
    velocity: box active at 99 % of the samples, the plane not held). ``sensor``: the position
    sensor's field for the message."""
    if not isinstance(ctl, LimitedController) or ctl.rate_limit is None:
        return
    if ctl.velocity_signal is not None or not quantization > 0:
        return
    est = ctl.estimator
    if not isinstance(est, DisturbanceObserver) or ctl.period is None:
        return
    T = float(ctl.period)
    a = 1.0 if math.isinf(est.g) else 1.0 - math.exp(-est.g * T)
    M = ctl.model.evaluate(q0, np.zeros(ctl.nv)).M
    step = a * np.diag(M) * 2.0 * quantization / T**2
    j = int(np.argmax(step))
    if step[j] > ctl.rate_limit * T:
        raise ConfigError(
            f"controller.velocity_signal: a velocity differenced from the position quantized by "
            f"{sensor} = {quantization:g} moves the disturbance observer's torque by up to "
            f"{step[j]:.3g} N m per sample on joint {j} (a M_jj 2 delta / T^2), more than "
            f"limits.rate_limit x T = {ctl.rate_limit * T:.3g} N m: the limits cannot be held "
            "(measure the velocity: a 'v' sensor and velocity_signal = 'v')")
