"""The sampled-data simulator.

The simulator owns time. Three periods, each a multiple of the next:

* the control period T_c: the controller runs at t_k = k T_c on the measurements of that instant
  and its command is held (zero-order hold) until t_{k+1};
* the sensor periods: each sensor samples the world's true signals at its own period (a divisor
  of T_c) with its noise, quantization and averaging;
* the integration step h: the plant and environment are integrated with fixed RK4 steps.

The controller never reads the world's state: it gets a :class:`Measurement` built by the sensors.
Continuous-time controllers (``period=None``) are evaluated inside the integrator instead, on ideal
measurements (:func:`simulate_continuous`).

A run returns one :class:`Trajectory` with the world's true signals, the measurements
(``<name>_meas``) and the controller's channels, recorded at every control instant
(``record="control"``) or at every integration step (``record="integration"``; controller
channels then hold their value over each period).

The Python loop below is the reference: it steps any object with the controller's interface
(``reset``, ``step``, ``channel_specs``, ``period``, ``command_names``). The compiled engine
(:mod:`slidingmodes.engine`, which sits above this package) chooses where a run is assembled
whether to run a compiled closed loop instead or to step a compiled controller step inside this
loop (:func:`slidingmodes.engine.simulate`); :func:`check_run` and :func:`assemble_trajectory`
are the validation and the trajectory both share.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..control.controller import SlidingModeController
from ..core.trajectory import Trajectory
from ..core.types import ChannelSpec, FloatArray, Measurement
from ..errors import ParameterError
from .sampling import Timing, control_steps, sensor_schedule
from .sensors import Sensor, SensorBank
from .stability import check_integration_step
from .world import World

ProgressFn = Callable[[float], None]


def _measured_specs(sensors: Sequence[Sensor], specs: dict[str, ChannelSpec],
                    channels: Mapping[str, FloatArray]) -> dict[str, ChannelSpec]:
    """Unit and meaning of every measured channel ``<label>_meas`` (and ``<label>_meas_<i>`` of
    a vector signal), from the true signal's own spec."""
    out = {}
    for s in sensors:
        prefix = f"{s.label}_meas"
        for key in channels:
            if key != prefix and not (key.startswith(prefix + "_")
                                      and key[len(prefix) + 1:].isdigit()):
                continue
            suffix = key[len(prefix):]  # "" or "_<i>"
            base = specs.get(s.signal + suffix) or specs.get(s.signal) or specs.get(f"{s.signal}_0")
            what = base.description.replace(" (true)", "") if base else s.signal
            component = f", component {suffix[1:]}" if suffix and base is None else ""
            out[key] = ChannelSpec(base.unit if base else "",
                                   f"measured {what}{component} (as the controller saw it)")
    return out


def _flatten(prefix: str, arr: FloatArray) -> dict[str, FloatArray]:
    a = np.asarray(arr, dtype=float)
    if a.ndim == 1:
        return {prefix: a}
    return {f"{prefix}_{i}": a[:, i] for i in range(a.shape[1])}


def simulate(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Timing,
    *,
    seed: int = 0,
    tau_init: ArrayLike | None = None,
    record: str = "control",
    progress: ProgressFn | None = None,
    compiled: bool = True,
    meta: dict[str, Any] | None = None,
) -> Trajectory:
    """Run a sampled-data closed loop (see module docstring).

    Args:
        world: the simulated plant and environment.
        controller: a discrete-time controller (its period must equal ``timing.control_period``).
        sensors: what the controller measures.
        timing: control period, integration step and duration.
        seed: seed of the sensor noise (each sensor draws from its own stream).
        tau_init: generalized force applied before t = 0 (seeds the estimate).
        record: ``"control"`` or ``"integration"`` (see module docstring).
        progress: called with the fraction done, about 200 times per run.
        compiled: use the world's compiled integrator when it has one (False: reference path).
    """
    n_ctrl, n_sub, due = check_run(controller, sensors, timing, record)
    check_integration_step(world, timing.control_period, timing.integration_step)
    Tc = timing.control_period
    n_ticks = len(due)
    h = timing.integration_step
    bank = SensorBank(sensors, seed)
    y = world.initial_state()
    fine = record == "integration"
    per_ctrl = n_ticks * n_sub
    n_rows = n_ctrl if not fine else 1 + n_ctrl * per_ctrl
    Y = np.empty((n_rows, world.n_state))
    T = np.empty(n_rows)

    def sample_all(t: float, yy: FloatArray, which: Sequence[int]) -> None:
        bank.sample(t, world.sample(t, yy), which)

    sample_all(0.0, y, range(len(sensors)))
    meas_signals = bank.read()
    meas0 = Measurement(0.0, meas_signals)
    controller.reset(meas0, tau_init)

    keys: list[str] | None = None
    value_keys: tuple[str, ...] | None = None
    C: FloatArray | None = None
    meas_names = [s.label for s in sensors]
    meas_buf: dict[str, FloatArray] = {}
    report_every = max(1, n_ctrl // 200)
    if fine:
        Y[0] = y
        T[0] = 0.0
    for k in range(n_ctrl):
        t = k * Tc
        out = controller.step(Measurement(t, meas_signals))
        if keys is None:
            # every documented channel, even if the first step was a fault (then only 'fault')
            keys = list(out.channels)
            keys += [c for c in controller.channel_specs(world.n_u) if c not in out.channels]
            value_keys = out.keys  # a compiled step's channel order (same tuple every step)
            C = np.full((n_ctrl, len(keys)), np.nan)
            for nm in meas_names:
                meas_buf[nm] = np.full((n_ctrl, np.asarray(meas_signals[nm]).size), np.nan)
        if out.values is not None and out.keys is value_keys:
            C[k, : out.values.size] = out.values  # type: ignore[index]
        else:
            ch = out.channels
            C[k] = [ch.get(key, math.nan) for key in keys]  # type: ignore[index]
        for nm in meas_names:
            meas_buf[nm][k] = meas_signals[nm]
        if not fine:
            Y[k] = y
            T[k] = t
        u = out.u
        tj = t
        for j in range(n_ticks):
            if fine:
                r0 = 1 + k * per_ctrl + j * n_sub
                rec = Y[r0 : r0 + n_sub]
                y = world.integrate(y, tj, u, h, n_sub, rec, compiled=compiled)
                T[r0 : r0 + n_sub] = tj + h * np.arange(1, n_sub + 1)
            else:
                y = world.integrate(y, tj, u, h, n_sub, compiled=compiled)
            tj = t + (j + 1) * n_sub * h
            if due[j]:
                sample_all(tj, y, due[j])
        meas_signals = bank.read()
        if progress is not None and (k % report_every == 0 or k == n_ctrl - 1):
            progress((k + 1) / n_ctrl)
    if keys is None or C is None:  # pragma: no cover - n_ctrl >= 1 was checked
        raise RuntimeError("no control step was taken")
    return assemble_trajectory(
        world, controller, sensors, timing, T, Y, C, keys, meas_buf,
        seed=seed, record=record, meta=meta,
    )


def check_run(
    controller: SlidingModeController, sensors: Sequence[Sensor], timing: Timing, record: str
) -> tuple[int, int, list[list[int]]]:
    """Validate a sampled-data run before any work; return (control steps, integration steps
    per sensor tick, the sensors due at each tick of a control period)."""
    if record not in ("control", "integration"):
        raise ParameterError("record", record, "'control' or 'integration'")
    Tc = timing.control_period
    if controller.period is None:
        raise ParameterError(
            "controller.period", None, "a discrete-time controller (use simulate_continuous)"
        )
    if abs(controller.period - Tc) > 1e-12 * Tc:
        raise ParameterError(
            "control_period", Tc, f"the controller's period ({controller.period:g} s)"
        )
    n_sub, due = sensor_schedule(sensors, timing)
    n_ctrl = control_steps(timing)
    return n_ctrl, n_sub, due


def assemble_trajectory(
    world: World,
    controller: SlidingModeController,
    sensors: Sequence[Sensor],
    timing: Timing,
    T: FloatArray,
    Y: FloatArray,
    C: FloatArray,
    keys: list[str],
    meas_buf: dict[str, FloatArray],
    *,
    seed: int,
    record: str,
    meta: dict[str, Any] | None,
    channel_major: bool = False,
) -> Trajectory:
    """The trajectory of a run (the Python loop and the compiled loops): recorded instants T,
    world states Y (rows of T), controller channels C (n_ctrl, len(keys)) and measurements
    (n_ctrl, size) per sensor.

    ``channel_major``: C is (len(keys), n_ctrl) and each measurement (size, n_ctrl), every
    channel a contiguous row; with ``record="control"`` the trajectory's channels are those rows
    themselves (no copy; the values are the same as the copies of the other layout)."""
    Tc = timing.control_period
    h = timing.integration_step
    n_ctrl = C.shape[1] if channel_major else C.shape[0]
    fine = record == "integration"
    idx: Any = slice(None)  # record = "control": every row, as it is
    if fine:
        per_ctrl = (T.shape[0] - 1) // n_ctrl
        idx = np.concatenate([[0], np.repeat(np.arange(n_ctrl), per_ctrl)])
    elif not channel_major:
        idx = np.arange(n_ctrl)
    channels: dict[str, FloatArray] = {"t": T}
    for name, arr in world.signals(T, Y).items():
        channels.update(_flatten(name, arr))
    for nm, arr in meas_buf.items():
        if channel_major:
            if arr.shape[0] == 1:
                channels[f"{nm}_meas"] = arr[0, idx]
            else:
                channels.update({f"{nm}_meas_{i}": arr[i, idx] for i in range(arr.shape[0])})
            continue
        vals = arr[idx]
        channels.update(_flatten(f"{nm}_meas", vals if vals.shape[1] > 1 else vals[:, 0]))
    for j, key in enumerate(keys):
        channels[key] = C[j, idx] if channel_major else C[idx, j]
    specs: dict[str, ChannelSpec] = {"t": ChannelSpec("s", "time")}
    specs.update(world.signal_specs())
    specs.update(_measured_specs(sensors, specs, channels))
    specs.update(controller.channel_specs(world.n_u))
    m = dict(meta or {})
    m.update(
        {
            "control_period": Tc,
            "integration_step": h,
            "duration": n_ctrl * Tc,
            "seed": seed,
            "record": record,
        }
    )
    return Trajectory(channels, specs, m)


def simulate_continuous(
    world: World,
    controller: SlidingModeController,
    *,
    duration: float,
    integration_step: float,
    measure: Callable[[dict[str, FloatArray]], dict[str, FloatArray]] | None = None,
    tau_init: ArrayLike | None = None,
    record_every: int = 1,
    meta: dict[str, Any] | None = None,
) -> Trajectory:
    """Continuous-time control: the controller is evaluated at every RK4 stage on ideal
    measurements (the world's true signals, renamed by ``measure`` if given), with its observer
    states integrated together with the world. Python reference integrator only.
    """
    h = float(integration_step)
    if not (h > 0):
        raise ParameterError("integration_step", h, "integration_step > 0 [s]")
    if controller.period is not None:
        raise ParameterError("controller.period", controller.period, "None (continuous time)")
    n_steps = math.floor(duration / h + 1e-9)
    ny = world.n_state

    def meas_at(t: float, y: FloatArray) -> Measurement:
        sig = {k: np.atleast_1d(v[0]) for k, v in world.signals(np.array([t]), y[None, :]).items()}
        return Measurement(t, measure(sig) if measure else sig)

    y = world.initial_state()
    z = np.asarray(controller.continuous_init(meas_at(0.0, y), tau_init), dtype=float)
    nz = z.size

    def f(t: float, s: FloatArray) -> tuple[FloatArray, dict[str, float]]:
        yy, zz = s[:ny], s[ny:]
        u, zdot, ch = controller.continuous_output(meas_at(t, yy), zz)
        return np.concatenate([world.derivative(t, yy, u), zdot]), ch

    s = np.concatenate([y, z])
    rows_t: list[float] = []
    rows_y: list[FloatArray] = []
    rows_c: list[dict[str, float]] = []
    t = 0.0
    for i in range(n_steps + 1):
        k1, ch = f(t, s)
        if i % record_every == 0:
            rows_t.append(t)
            rows_y.append(s[:ny].copy())
            rows_c.append(ch)
        if i == n_steps:
            break
        k2, _ = f(t + 0.5 * h, s + 0.5 * h * k1)
        k3, _ = f(t + 0.5 * h, s + 0.5 * h * k2)
        k4, _ = f(t + h, s + h * k3)
        s = s + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        t = (i + 1) * h
    T = np.asarray(rows_t)
    Y = np.asarray(rows_y)
    channels: dict[str, FloatArray] = {"t": T}
    for name, arr in world.signals(T, Y).items():
        channels.update(_flatten(name, arr))
    for key in rows_c[0]:
        channels[key] = np.asarray([c.get(key, math.nan) for c in rows_c])
    specs: dict[str, ChannelSpec] = {"t": ChannelSpec("s", "time")}
    specs.update(world.signal_specs())
    specs.update(controller.channel_specs(world.n_u))
    m = dict(meta or {})
    m.update({"integration_step": h, "duration": n_steps * h, "continuous": True, "nz": nz})
    return Trajectory(channels, specs, m)
