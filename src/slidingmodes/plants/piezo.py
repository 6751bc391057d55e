"""The PZT stack actuator of the paper's experiment (Sec. II-D; physics notes C.1).

    m x'' + b x' + k x = k_u u_p - k h - F_e
    u_p' = (u_cmd - u_p) / tau_a                         (amplifier, SVR150/3, first-order lag)
    h'   = a d u_p' - beta |u_p'| h - gamma u_p' |h|      (Bouc-Wen hysteresis, the "nonlinear gain")

x is the stack elongation [m], u_cmd the commanded voltage [V] (limited by the amplifier range),
u_p the voltage at the stack, h the hysteretic elongation [m], F_e the contact force [N].
The defaults are the PSt150/5/60 values of physics notes C.1: stroke 60 um at 150 V, blocking force
800 N, hence k = 13.33 N/um, d = 0.4 um/V and k_u = k d = 5.333 N/V; effective mass 0.05 kg,
damping ratio 0.1, a 20 kHz amplifier.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from ..core.model import ControlModel
from ..core.types import ChannelSpec, FloatArray
from ..environment.contact import CONTACT_PARAMS, contact_force
from ..errors import ParameterError
from .base import Plant
from .models import ConstantInertiaModel, LinearForce

#: parameter layout after the contact slots: m, b, k, k_u, a, beta, gamma, d, tau_a
PZT_PARAMS = 9


# not ``inline="always"``: numba's IR inlining of its four calls per RK4 step into the 1-DOF loop
# took about 4 s of that loop's cold compile; compiled as a function of its own, LLVM inlines it
# at each call site anyway (the loop's optimized module holds no call of it) -- the same
# operations in the same order, so the same numbers
@nb.njit(cache=True)
def pzt_derivative(t: float, x: float, v: float, up: float, h: float, u: float,
                   p: np.ndarray) -> tuple[float, float, float, float]:
    """The PZT's right-hand side on scalars: (x', v', u_p', h') at state (x, v, u_p, h) with the
    command u; p = [contact (5 slots), PZT params]. The one definition: :func:`pzt_rhs` (arrays)
    and the RK4 of :func:`~slidingmodes.sim.integrators.rk4_steps` (scalars held in registers)
    both call it."""
    o = CONTACT_PARAMS
    m = p[o]
    b = p[o + 1]
    k = p[o + 2]
    ku = p[o + 3]
    a = p[o + 4]
    beta = p[o + 5]
    gamma = p[o + 6]
    d = p[o + 7]
    tau_a = p[o + 8]
    fe = contact_force(x, v, t, p, 0)
    # multiplied by the reciprocals (loop-invariant: the compiled RK4 forms them once), so that
    # no division is on the integration's dependency chain
    upd = (u - up) * (1.0 / tau_a)
    dv = (ku * up - k * h - b * v - k * x - fe) * (1.0 / m)
    dh = a * d * upd - beta * abs(upd) * h - gamma * upd * abs(h)
    return v, dv, upd, dh


@nb.njit(cache=True, inline="always")
def pzt_rhs(t: float, y: np.ndarray, u: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
    """State y = [x, v, u_p, h]; p = [contact (5 slots), PZT params] (:func:`pzt_derivative`)."""
    dx, dv, dup, dh = pzt_derivative(t, y[0], y[1], y[2], y[3], u[0], p)
    dy[0] = dx
    dy[1] = dv
    dy[2] = dup
    dy[3] = dh


class PiezoStack(Plant):
    """PZT stack with amplifier lag and Bouc-Wen hysteresis (module docstring).

    Args:
        stroke: x_max [m] at ``v_max`` (60 um). blocking_force: F_max [N] (800 N).
        v_max: voltage for the full stroke [V] (150 V).
        mass: effective mass m [kg] (0.05). damping_ratio: zeta (0.1), b = 2 zeta sqrt(k m).
        hysteresis: (a, beta [1/V], gamma [1/V]) of the Bouc-Wen model ((0.25, 0.015, 0.005));
            a = 0 disables it.
        amplifier_bandwidth: f_c [Hz] of the amplifier lag (20 kHz).
        x0: initial elongation [m]; the stack starts at rest with u_p = x0 / d, h = 0.
    """

    nq = nv = n_u = 1
    nz = 2
    command_unit = "V"

    def __init__(
        self,
        *,
        stroke: float = 60e-6,
        blocking_force: float = 800.0,
        v_max: float = 150.0,
        mass: float = 0.05,
        damping_ratio: float = 0.1,
        hysteresis: tuple[float, float, float] = (0.25, 0.015, 0.005),
        amplifier_bandwidth: float = 20e3,
        x0: float = 21e-6,
    ) -> None:
        for name, val, allowed in (
            ("stroke", stroke, "stroke > 0 [m]"),
            ("blocking_force", blocking_force, "blocking force > 0 [N] (stiffness k > 0)"),
            ("v_max", v_max, "v_max > 0 [V]"),
            ("mass", mass, "mass > 0 [kg]"),
            ("amplifier_bandwidth", amplifier_bandwidth, "bandwidth > 0 [Hz]"),
        ):
            if not (val > 0) or not math.isfinite(val):
                raise ParameterError(name, val, allowed)
        if not (damping_ratio >= 0):
            raise ParameterError("damping_ratio", damping_ratio, "damping ratio >= 0")
        a, beta, gamma = (float(h) for h in hysteresis)
        if a < 0 or beta < 0:
            raise ParameterError("hysteresis", hysteresis, "a >= 0, beta >= 0 [1/V]")
        self.stroke = float(stroke)
        self.blocking_force = float(blocking_force)
        self.v_max = float(v_max)
        self.k = self.blocking_force / self.stroke  # N/m
        self.d = self.stroke / self.v_max  # m/V
        self.k_u = self.k * self.d  # N/V
        self.mass = float(mass)
        self.damping_ratio = float(damping_ratio)
        self.b = 2.0 * self.damping_ratio * math.sqrt(self.k * self.mass)
        self.hysteresis = (a, beta, gamma)
        self.amplifier_bandwidth = float(amplifier_bandwidth)
        self.tau_a = 1.0 / (2.0 * math.pi * self.amplifier_bandwidth)
        self.x0 = float(x0)

    @property
    def u0(self) -> float:
        """Voltage that holds the stack at rest at x0 (h = 0) [V]."""
        return self.x0 / self.d

    def kernel_params(self) -> np.ndarray:
        a, beta, gamma = self.hysteresis
        return np.array(
            [self.mass, self.b, self.k, self.k_u, a, beta, gamma, self.d, self.tau_a]
        )

    compiled = True

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return np.array([[self.mass]])

    def bias(self, q: FloatArray, v: FloatArray, z: FloatArray, t: float) -> FloatArray:
        return np.array([self.b * v[0] + self.k * q[0] + self.k * z[1]])

    def actuator_force(self, u: FloatArray, z: FloatArray) -> FloatArray:
        return np.array([self.k_u * z[0]])

    def initial_state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        return np.array([self.x0]), np.zeros(1), np.array([self.u0, 0.0])

    def nominal_model(
        self, *, mass_scale: float = 1.0, stiffness_feedforward: bool = True, **errors: Any
    ) -> ControlModel:
        """m_n = mass_scale m and the known force k_n x (the stiffness feedforward of C.2)."""
        if errors:
            raise ParameterError("errors", sorted(errors), "mass_scale, stiffness_feedforward")
        if not (mass_scale > 0):
            raise ParameterError("mass_scale", mass_scale, "mass_scale > 0")
        return ConstantInertiaModel(
            self.mass * mass_scale, LinearForce(K=self.k if stiffness_feedforward else 0.0)
        )

    def signal_specs(self) -> dict[str, ChannelSpec]:
        return {
            "x": ChannelSpec("m", "stack elongation x (true)"),
            "v": ChannelSpec("m/s", "stack velocity x' (true)"),
            "u_p": ChannelSpec("V", "voltage at the stack (amplifier output)"),
            "h": ChannelSpec("m", "hysteretic elongation h (Bouc-Wen state)"),
        }
