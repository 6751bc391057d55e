"""The bilateral coupling manifolds (physics notes D.2): Jacobians, the 2x2 modal map, the
closed loop on the manifolds against its analytic solution, and the sampled design rules."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.actuation import Actuation, DirectActuation
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import DisturbanceObserver, EquivalentControlEstimate, ExactModel
from slidingmodes.control.hierarchy import solve_hierarchy
from slidingmodes.control.reaching import Linear
from slidingmodes.control.saturation import ClipSaturation
from slidingmodes.core.model import ControlModel, ModelState
from slidingmodes.core.types import Measurement
from slidingmodes.environment.operator import HarmonicPath, Operator
from slidingmodes.errors import ModelError, ParameterError
from slidingmodes.manifolds.base import Context, Manifold
from slidingmodes.manifolds.bilateral import (
    DesignRuleWarning,
    ForceCoupling,
    LiteralForceManifold,
    PositionCoupling,
    bilateral_pair,
    check_design,
    modal_matrix,
)
from slidingmodes.plants.models import ConstantInertiaModel
from slidingmodes.sim.bilateral_world import AxisDevice, CoupledAxesWorld
from slidingmodes.sim.link import Site, simulate_sites
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.simulate import Timing


def make_controller(  # the bilateral controller, built here in Python
    period: float,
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

    Args:
        period: control period T [s]. manifolds: the coupling manifolds (one level).
        gains: D per manifold row [1/s]. nominal_masses: the devices' m_hat [kg] (the model
            M_n = diag, unless ``model`` is given). bounds: |f| per device [N].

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
        period=period,
        position_signal="q",
        command_names=list(command_names or [f"f_{n}" for n in names]),
        torque_names=list(torque_names or [f"tau_{n}" for n in names]),
        rank_tol=1e-14,
    )


ALPHA = 20.0 / 3.0
M_M, M_S = 0.3, 3.95e6  # physics notes D.3


def _ctx(q, v, signals, dt=1e-3, t=0.0):
    n = len(q)
    ms = ModelState(np.eye(n), np.eye(n), np.zeros(n), np.zeros(n), np.asarray(q), np.asarray(v))
    return Context(t, dt, np.asarray(q, float), np.asarray(v, float),
                   {k: np.atleast_1d(float(x)) for k, x in signals.items()}, ms)


def _explicit_2x2(f_x, f_F, alpha, gamma, m_m, m_s):
    """physics notes D.2, written out: the map back from modal accelerations."""
    return (m_m * (gamma * f_x + alpha * f_F) / (alpha + gamma),
            m_s * (f_F - f_x) / (alpha + gamma))


@pytest.mark.parametrize("gamma", [ALPHA, 1.0, 0.0, -2.0])
def test_hierarchy_of_the_pair_is_the_2x2_modal_map(rng, gamma):
    mans = bilateral_pair(ALPHA, 1.0, gamma=gamma, C_x=20.0, M_v=1.0, B_v=100.0)
    ctx = _ctx(rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-3, {"F_h": 1.0, "F_e": 0.5})
    J = np.vstack([m.evaluate(ctx, m.new_state()).J for m in mans])
    assert_allclose(J, [[1.0, -ALPHA], [1.0, gamma]], rtol=0, atol=0)
    for masses in ([M_M, M_S], rng.uniform(0.1, 5.0, size=2)):
        P = np.diag(1.0 / np.asarray(masses))
        for _ in range(5):
            target = rng.normal(size=2)
            sol = solve_hierarchy(P, [J], [target], rank_tol=1e-14)
            assert sol.levels[0].rank_loss == 0
            f_m, f_s = _explicit_2x2(target[0], target[1], ALPHA, gamma, *masses)
            assert_allclose(sol.tau, [f_m, f_s], rtol=1e-9, atol=1e-12 * max(masses))
            # and the modal accelerations are the ones asked for
            assert_allclose(J @ P @ sol.tau, target, rtol=1e-9, atol=1e-12)


def test_one_controller_step_realizes_the_modal_map(rng):
    """A full controller step with the exact-model estimate: tau = M A^-1 (-drift - D sigma)."""
    mans = bilateral_pair(ALPHA, 1.0, C_x=20.0, M_v=1.0, B_v=100.0)
    D = np.array([100.0, 80.0])
    ctrl = SlidingModeController(
        ConstantInertiaModel(np.diag([M_M, M_S])), [Level("b", mans, Linear(D))],
        estimator=ExactModel(), period=1e-3, position_signal="q", rank_tol=1e-14)
    q0 = np.zeros(2)
    ctrl.reset(Measurement(0.0, {"q": q0, "F_h": np.zeros(1), "F_e": np.zeros(1)}))
    q1 = rng.normal(size=2) * 1e-4
    Fh, Fe = 0.7, 0.2
    out = ctrl.step(Measurement(1e-3, {"q": q1, "F_h": np.array([Fh]), "F_e": np.array([Fe])}))
    v = np.zeros(2)  # the first step has no previous sample: velocity estimate zero
    zeta = q1[0] - ALPHA * q1[1]
    sig_x = 20.0 * zeta + (v[0] - ALPHA * v[1])
    K_F = (1 + ALPHA / ALPHA) / 1.0
    integral = 1e-3 * (Fh - Fe)
    sig_F = v[0] + ALPHA * v[1] - K_F * (integral - 100.0 * (q1[0] - 0.0))
    drift = np.array([20.0 * (v[0] - ALPHA * v[1]), -K_F * ((Fh - Fe) - 100.0 * v[0])])
    target = -drift - D * np.array([sig_x, sig_F])
    f_m, f_s = _explicit_2x2(target[0], target[1], ALPHA, ALPHA, M_M, M_S)
    assert_allclose(out.u, [f_m, f_s], rtol=1e-9, atol=1e-9)


def test_jacobians_are_d_sigma_d_v(rng):
    """sigma is affine in v; its coefficients (finite differences) are the manifolds' J."""
    q = rng.normal(size=2) * 1e-3
    v = rng.normal(size=2) * 1e-3
    sig = {"F_h": 0.4, "F_e": 0.1}
    for man in (PositionCoupling([1.0, -ALPHA], 20.0),
                ForceCoupling([1.0, 2.5], [("F_h", 1.0), ("F_e", -1.0)], 2.0, 50.0, 0),
                LiteralForceManifold(5000.0, 25.0, 1.0)):
        st = man.new_state()
        man.reset(_ctx(q, v, sig), st)
        base = man.evaluate(_ctx(q, v, sig), st).sigma[0]
        J = man.evaluate(_ctx(q, v, sig), man.new_state()).J
        fd = []
        for i in range(2):
            st2 = man.new_state()
            man.reset(_ctx(q, v, sig), st2)
            dv = np.zeros(2)
            dv[i] = 1e-6
            fd.append((man.evaluate(_ctx(q, v + dv, sig), st2).sigma[0] - base) / 1e-6)
        assert_allclose(fd, J[0], rtol=1e-6, atol=1e-9)


def test_drift_completes_the_derivative(rng):
    """sigma' = J q'' + drift along an analytic motion (constant accelerations and forces)."""
    q0, v0, a = rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-3, rng.normal(size=2)
    sig = {"F_h": 0.9, "F_e": 0.3}
    h = 1e-7
    for man in (PositionCoupling([1.0, -ALPHA], 20.0),
                ForceCoupling([1.0, ALPHA], [("F_h", 1.0), ("F_e", -1.0)], 2.0, 100.0, 0)):
        st = man.new_state()
        man.reset(_ctx(q0, v0, sig, dt=h), st)
        t = 0.01
        q = q0 + v0 * t + 0.5 * a * t * t
        v = v0 + a * t
        e0 = man.evaluate(_ctx(q, v, sig, dt=h), st)
        q2 = q0 + v0 * (t + h) + 0.5 * a * (t + h) ** 2
        e1 = man.evaluate(_ctx(q2, v + a * h, sig, dt=h), st)
        rate = (e1.sigma[0] - e0.sigma[0]) / h
        assert_allclose(rate, (e1.J @ a + e1.drift)[0], rtol=1e-5, atol=1e-9)


def test_literal_manifold_has_no_slave_force():
    lit = LiteralForceManifold(5000.0, 25.0, 1.0)
    ev = lit.evaluate(_ctx([1e-3, 2e-4], [1e-3, 0.0], {"F_h": 0.0, "F_e": 2.0}), None)
    assert_allclose(ev.J, [[25.0, 0.0]], rtol=0, atol=0)
    assert_allclose(ev.sigma, [5000.0 * 1e-3 + 25.0 * 1e-3 + 2.0], rtol=1e-14)


def test_singular_modal_map_and_bad_gains_are_refused():
    with pytest.raises(ParameterError, match="gamma") as ei:
        modal_matrix(ALPHA, -ALPHA)
    assert ei.value.field == "gamma"
    with pytest.raises(ParameterError, match="alpha"):
        bilateral_pair(-1.0, 1.0, C_x=20.0, M_v=1.0, B_v=100.0)
    with pytest.raises(ParameterError, match="manifold"):
        bilateral_pair(ALPHA, 1.0, C_x=20.0, M_v=1.0, B_v=100.0, manifold="printed")
    with pytest.raises(ParameterError, match="B_v"):
        bilateral_pair(ALPHA, 1.0, C_x=20.0, M_v=1.0, B_v=-1.0)
    with pytest.raises(ParameterError, match="C_x"):
        PositionCoupling([1.0, -ALPHA], 0.0)
    force = ForceCoupling([1.0, 1.0], [("F_h", 1.0)], 1.0, 0.0, 0)
    with pytest.raises(ModelError, match="F_h"):
        force.evaluate(_ctx([0.0, 0.0], [0.0, 0.0], {"F_e": 0.0}), force.new_state())
    with pytest.raises(ModelError, match="sampled"):
        force.evaluate(_ctx([0.0, 0.0], [0.0, 0.0], {"F_h": 0.0}, dt=None), force.new_state())


# ---- sampled design rules ------------------------------------------------------------------
def test_design_rules_raise_or_warn():
    """M_v above the nominal master mass (an error) and the damping margin (a warning); the
    sampled loops' stability is the linearized loop's (tests/test_analysis_linear.py)."""
    kw = dict(T=1e-3, M_v=1.0, m_m_nominal=0.3, B_v=100.0, B_h=25.0, C_h=5000.0, k_e=2e5,
              alpha=ALPHA, beta=1.0)
    margins = check_design(**kw)
    assert margins["damping_margin"] > 1.0
    with pytest.raises(ParameterError, match="M_v") as ei:
        check_design(**{**kw, "M_v": 0.3})
    assert ei.value.field == "M_v"
    with pytest.warns(DesignRuleWarning, match="B_v"):
        check_design(**{**kw, "B_v": 0.0})
    with pytest.warns(DesignRuleWarning):
        check_design(**kw, link_delay=5e-3)


# ---- the closed loop on the manifolds ------------------------------------------------------
def _analytic_virtual_tool(t, x_h, M, B, K):
    """x(0) = x'(0) = 0 of M x'' + B x' + K x = K x_h (underdamped)."""
    wn = math.sqrt(K / M)
    z = B / (2 * math.sqrt(K * M))
    wd = wn * math.sqrt(1 - z * z)
    return x_h * (1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z * wn / wd * np.sin(wd * t)))


def test_master_becomes_the_virtual_tool_and_the_slave_follows():
    """On sigma = 0 the master obeys M_v x'' + (B_v + B_h) x' + C_h x = C_h x_h (operator holding
    a fixed point) and the slave follows x_m / alpha (physics notes D.2), whatever the true
    masses (0.3 kg master, 1 kg slave here, no friction)."""
    x_hold = 1e-3
    M_v, B_v, C_h, B_h = 1.0, 100.0, 5000.0, 25.0
    op = Operator(C_h, B_h, HarmonicPath([x_hold], [0.0], [0.0], 0.0))
    world = CoupledAxesWorld([AxisDevice("m", 0.3, operator=op), AxisDevice("s", 1.0)])
    errors = []
    for T in (1e-4, 5e-5):  # gains scaled with the rate: D T = 0.1, C_x T = 0.02
        mans = bilateral_pair(ALPHA, 1.0, C_x=0.02 / T, M_v=M_v, B_v=B_v)
        ctrl = make_controller(T, mans, [0.1 / T, 0.1 / T], [0.3, 1.0], [1e3, 1e3], ["m", "s"])
        sensors = [Sensor("x_m"), Sensor("x_s"), Sensor("F_h"), Sensor("F_e")]
        tr = simulate_sites(world, [Site("c", ctrl, [0, 1])], sensors, Timing(T, T / 4, 0.4))
        ref = _analytic_virtual_tool(tr["t"], x_hold, M_v, B_v + B_h, C_h)
        errors.append(float(np.max(np.abs(tr["x_m"] - ref))))
        assert_allclose(tr["x_s"], tr["x_m"] / ALPHA, rtol=0, atol=2e-3 * x_hold / ALPHA)
    # within 0.5 % of the stroke at T = 0.1 ms, and the remainder is the O(T) of sampling
    assert errors[0] < 5e-3 * x_hold
    assert 1.6 < errors[0] / errors[1] < 2.4
