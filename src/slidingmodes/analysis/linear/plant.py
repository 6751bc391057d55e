"""The sampled plant: a world linearized at an operating point, discretized exactly with the ZOH,
with its sensors' sampling and averaging.

The world is linearized from its own right-hand side and signal map (central differences of
``World.derivative`` and ``World.sample``, nothing re-derived): ``y' = A y + B u``, true signals
``s = C y``. The discrete plant at the control period T is ``ct.c2d(..., 'zoh')`` of that system.

Sensors as the simulator implements them (:mod:`slidingmodes.sim.simulate`,
:mod:`slidingmodes.sim.link`): a sensor without averaging hands the controller the sample taken
at the control instant t_k; an averaging sensor with period T_s = T / n hands the mean of its n
samples in (t_{k-1}, t_k]. That mean is ``C_a y_{k-1} + D_a u_{k-1}`` with
``C_a = C mean_j e^{A j T_s}`` and ``D_a = C mean_j Gamma(j T_s)``, so each averaging sensor adds a
state (its register). Noise and quantization are not part of the linear model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

from ...core.types import FloatArray
from ...errors import ParameterError
from ...sim.sensors import Sensor
from ...sim.world import World


@dataclass(frozen=True)
class OperatingPoint:
    """Where a mode is linearized.

    Attributes:
        t: time [s] (contacts switched on, operator present ...).
        y: world state, shape (n_state,) [SI].
        u: held command, shape (n_u,) [command unit].
        rate: dy/dt of the nominal motion used to generate the controller's nominal measurements
            (positions moving at the operating velocity), shape (n_state,); zeros: at rest.
    """

    t: float
    y: FloatArray
    u: FloatArray
    rate: FloatArray


def _step(x: float, scale: float) -> float:
    return 1e-6 * max(abs(x), scale)


def _state_scales(y: FloatArray) -> FloatArray:
    """Finite-difference floors: a small fraction of a typical magnitude, never zero."""
    a = np.abs(y)
    return np.where(a > 0, a, 1e-6)


def linearize_world(world: World, op: OperatingPoint) -> tuple[ct.StateSpace, list[str]]:
    """The continuous linearization of ``world`` at ``op``: inputs the commands, outputs every
    scalar true signal of ``world.sample`` (names returned, sorted as the world gives them)."""
    y0 = np.asarray(op.y, dtype=float)
    u0 = np.asarray(op.u, dtype=float)
    n, m = y0.size, u0.size
    sig0 = world.sample(op.t, y0)
    names = [k for k, v in sig0.items() if np.asarray(v).size == 1]
    scales = _state_scales(y0)

    def f(y: FloatArray, u: FloatArray) -> FloatArray:
        return np.asarray(world.derivative(op.t, y, u), dtype=float)

    def s(y: FloatArray) -> FloatArray:
        out = world.sample(op.t, y)
        return np.array([float(np.asarray(out[k]).ravel()[0]) for k in names])

    A = np.zeros((n, n))
    C = np.zeros((len(names), n))
    for i in range(n):
        h = _step(y0[i], scales[i])
        e = np.zeros(n)
        e[i] = h
        A[:, i] = (f(y0 + e, u0) - f(y0 - e, u0)) / (2 * h)
        C[:, i] = (s(y0 + e) - s(y0 - e)) / (2 * h)
    B = np.zeros((n, m))
    for j in range(m):
        h = _step(u0[j], 1e-3)
        e = np.zeros(m)
        e[j] = h
        B[:, j] = (f(y0, u0 + e) - f(y0, u0 - e)) / (2 * h)
    return ct.ss(A, B, C, np.zeros((len(names), m))), names


def sampled_plant(
    csys: ct.StateSpace,
    signal_names: Sequence[str],
    sensors: Sequence[Sensor],
    T: float,
    *,
    true_signals: Sequence[str] = (),
) -> ct.StateSpace:
    """The ZOH-discretized plant with the sensors, ``dt = T``: inputs the commands ``u0 ..``,
    outputs the measurements in the order of ``sensors`` (named by their labels), then the true
    signals ``true_signals`` at the control instants (named ``true:<signal>``)."""
    A = np.asarray(csys.A)
    B = np.asarray(csys.B)
    n, m = B.shape
    C = np.asarray(csys.C)
    cont = ct.ss(A, B, np.eye(n), np.zeros((n, m)))
    dsys = ct.c2d(cont, T, "zoh")
    Phi, Gam = np.asarray(dsys.A), np.asarray(dsys.B)
    rows: list[tuple[FloatArray, FloatArray | None, FloatArray | None]] = []
    n_reg = 0
    for sn in sensors:
        if sn.signal not in signal_names:
            raise ParameterError("sensor", sn.signal, f"a signal of the world ({signal_names})")
        c = C[list(signal_names).index(sn.signal)]
        if not sn.average or sn.period is None:
            rows.append((c, None, None))
            continue
        n_avg = round(T / sn.period)
        Ms = np.zeros((n, n))
        Gs = np.zeros((n, m))
        for j in range(1, n_avg + 1):
            dj = ct.c2d(cont, j * sn.period, "zoh")
            Ms += np.asarray(dj.A)
            Gs += np.asarray(dj.B)
        rows.append((c, c @ Ms / n_avg, c @ Gs / n_avg))
        n_reg += 1
    N = n + n_reg
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, m))
    Cd = np.zeros((len(sensors) + len(true_signals), N))
    Ad[:n, :n] = Phi
    Bd[:n] = Gam
    r = n
    for i, (c, ca, da) in enumerate(rows):
        if ca is None:
            Cd[i, :n] = c
        else:
            Ad[r, :n] = ca
            Bd[r] = da
            Cd[i, r] = 1.0
            r += 1
    for j, sg in enumerate(true_signals):
        if sg not in signal_names:
            raise ParameterError("signal", sg, f"a signal of the world ({signal_names})")
        Cd[len(sensors) + j, :n] = C[list(signal_names).index(sg)]
    return ct.ss(Ad, Bd, Cd, np.zeros((Cd.shape[0], m)), T,
                 inputs=[f"u{i}" for i in range(m)],
                 outputs=[sn.label for sn in sensors] + [f"true:{sg}" for sg in true_signals])


def nominal_measurements(
    world: World, op: OperatingPoint, labels: Sequence[str], signals: Sequence[str], T: float
) -> Callable[[int], dict[str, FloatArray]]:
    """Measurement k of the nominal motion (state ``op.y + k T op.rate``), noise-free: what the
    controller is linearized around."""
    y0 = np.asarray(op.y, dtype=float)
    rate = np.asarray(op.rate, dtype=float)

    def at(k: int) -> dict[str, FloatArray]:
        out = world.sample(op.t + k * T, y0 + k * T * rate)
        return {lb: np.atleast_1d(np.asarray(out[sg], dtype=float)).copy()
                for lb, sg in zip(labels, signals)}

    return at
