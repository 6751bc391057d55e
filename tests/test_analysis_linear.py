"""The linear sampled-data analysis against independent references and the simulator.

* the identified controller reproduces the reference controller object's commands on a random
  measurement sequence (superposition around the operating point);
* boundary-layer, deadbeat law with exact velocity: the nominal-mass range m_n / m < 4/3 of the
  characteristic polynomial z^2 - 2(1 - r) z + (1 - r) (physics notes B.2), by bisection on the
  linear model, and the sigma pole 1 - D T of the sampled linear law that reaches -1 at D T = 2;
* predicted limits against the simulated onset (each within 10 %: the simulator is stable at
  0.95 x the predicted limit and unstable at 1.05 x):
  - pzt-force-limit at T = 50 us, the force mode's largest k_e. Onset: with the load cell present
    from t = 0 (the loop force-limited throughout), RMS |F_e - F_r| over t in [0.1, 0.2] s below
    1 mN (stable) or above 1 N (limit cycle);
  - boundary-layer, D T with e' from the backward difference of e. Onset: max |sigma| over the
    last quarter of a 2 s run above that over the quarter before (growth);
  - bilateral-1dof, the master's nominal-mass ratio (previous-sample estimate, default
    observer, and the split pair's free mode over a 1 ms link). Onset: the RMS of the master
    force's oscillation around its 51-sample mean over t in [1.4, 1.6) s;
  - bilateral-delay, the wall stiffness at which the delayed pair's contact becomes a limit
    cycle. Onset: the RMS of e_F minus its 0.2 s mean in contact during the loading phase;
* the linear closed loop against the simulator: a small actuator-disturbance step in position
  mode, the deviation of the simulated position from the undisturbed run against
  ``ct.step_response`` of the closed loop.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import control as ct
import numpy as np
import pytest

from slidingmodes.analysis.linear import analyze_mode, bisect_limit
from slidingmodes.analysis.linear.identify import identify_controller, unbounded
from slidingmodes.analysis.linear.plant import nominal_measurements
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.reaching import SampledLinear
from slidingmodes.core.types import Measurement
from slidingmodes.engine import simulate
from slidingmodes.experiment.files import load_builtin
from slidingmodes.linearize import analyze
from slidingmodes.linearize.adapter import LawParts, scenario_parts
from slidingmodes.linearize.modes import boundary_layer_mode, pzt_modes
from slidingmodes.sim.sampling import Timing


def _law(parts: LawParts, c: float) -> SlidingModeController:
    """The law of ``parts`` with the sampled linear gain D T = c."""
    c0 = parts.controller
    lv = c0.levels[0]
    return SlidingModeController(
        c0.model, [Level(lv.name, lv.manifolds, SampledLinear(c))], estimator=c0.estimator,
        period=c0.period, position_signal=c0.position_signal,
        velocity_signal=c0.velocity_signal, command_names=["tau"], torque_names=["f"],
        initial_velocity=c0.initial_velocity)


def _bl(law: str, T: float = 1e-3) -> LawParts:
    parts = scenario_parts("boundary-layer", law=law, T=T).built
    assert isinstance(parts, LawParts)
    return parts


def test_identified_controller_reproduces_the_object() -> None:
    rng = np.random.default_rng(7)
    sp = scenario_parts("pzt-force-limit")
    spec = pzt_modes(sp.built, sp.params)[2]  # type: ignore[arg-type]  # force mode
    labels = [s.label for s in spec.sensors]
    base = nominal_measurements(spec.world, spec.op, labels, [s.signal for s in spec.sensors],
                                spec.T)
    K = identify_controller(spec.sites[0].controller, base, labels, spec.T, t0=spec.op.t,
                            tau_init=spec.tau_init, scales=spec.scales)
    n, k0 = 120, 30
    dev = np.zeros((n, 2))
    dev[k0:, 0] = rng.normal(0.0, 2e-11, n - k0)  # m
    dev[k0:, 1] = rng.normal(0.0, 2e-4, n - k0)  # N

    def run(d: np.ndarray) -> np.ndarray:
        c = unbounded(spec.sites[0].controller)
        seq = [{lb: base(k)[lb] + d[k, i] for i, lb in enumerate(labels)} for k in range(n)]
        c.reset(Measurement(spec.op.t, seq[0]), spec.tau_init)
        return np.array([c.step(Measurement(spec.op.t + k * spec.T, s)).u[0]
                         for k, s in enumerate(seq)])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        du = run(dev) - run(np.zeros_like(dev))
    pred = np.asarray(ct.forced_response(K.sys, U=dev[k0:].T).outputs).ravel()
    np.testing.assert_allclose(du[k0:], pred, rtol=0, atol=1e-6 * np.max(np.abs(du)))


def test_deadbeat_mass_range_is_four_thirds() -> None:
    from slidingmodes.plants.axis import Axis1D
    from slidingmodes.sim.world import OneDofWorld

    parts = _bl("deadbeat")
    spec = boundary_layer_mode(parts, "deadbeat")

    def stable(ratio: float) -> bool:  # m_n / m = ratio: the world's mass changed
        heavy = Axis1D(parts.plant.mass / ratio, damping=2.0, sin_gain=10.0)
        return analyze_mode(dataclasses.replace(spec, world=OneDofWorld(heavy)), quick=True).stable

    assert bisect_limit(stable, 1.0, 2.0, rtol=4e-3) == pytest.approx(4.0 / 3.0, rel=0.02)


def test_sampled_linear_law_pole_reaches_minus_one_at_DT_2() -> None:
    parts = _bl("deadbeat")

    def radius(c: float) -> float:
        res = analyze_mode(boundary_layer_mode(dataclasses.replace(parts, controller=_law(parts, c)),
                                               f"DT={c:g}"), quick=True)
        z = res.poles[np.argmin(np.abs(res.poles - (1.0 - c)))]  # the sigma pole 1 - D T
        assert z.real == pytest.approx(1.0 - c, abs=0.02)  # O(T) from the plant's damping
        return res.spectral_radius

    assert radius(1.5) == pytest.approx(math.exp(-20.0 * 1e-3), abs=2e-3)  # e^{-G T} dominates
    assert radius(1.995) == pytest.approx(0.995, abs=0.02)


def _pzt_force_error(param: str, value: float) -> float:
    b = load_builtin("pzt-force-limit").build({param: value, "contact_time": 0.0, "duration": 0.2})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = simulate(b.world, b.controller, b.sensors, b.timing, tau_init=b.tau_init)
    t, F = np.asarray(tr["t"]), np.asarray(tr["F_e"])
    return float(np.sqrt(np.mean((F[t > 0.1] - 11.5) ** 2)))


@pytest.mark.parametrize(("param", "lo", "hi", "expected"),
                         [("k_e", 15e6, 25e6, 20.63e6), ("D", 5e3, 2e4, 11.43e3)])
def test_pzt_force_mode_limit_against_the_simulator(param: str, lo: float, hi: float,
                                                    expected: float) -> None:
    """The force mode's largest stable k_e and reaching gain D at T = 50 us."""
    def stable(v: float) -> bool:
        return analyze("pzt-force-limit", {param: v}, quick=True).mode("force").stable

    limit = bisect_limit(stable, lo, hi, rtol=3e-3)
    assert limit == pytest.approx(expected, rel=0.01)
    assert _pzt_force_error(param, 0.95 * limit) < 1e-3 < 1.0 < _pzt_force_error(param, 1.05 * limit)


def test_differenced_velocity_DT_limit_against_the_simulator() -> None:
    """D T with e' from the backward difference of e (law DT_0.5's configuration)."""
    parts = _bl("DT_0.5")

    def stable(c: float) -> bool:
        spec = boundary_layer_mode(dataclasses.replace(parts, controller=_law(parts, c)), "x")
        return analyze_mode(spec, quick=True).stable

    limit = bisect_limit(stable, 0.3, 1.5, rtol=1e-3)
    assert limit == pytest.approx(0.639, rel=0.01)  # physics notes B.2: about 0.63

    def growth(c: float) -> float:
        T = parts.timing.control_period
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = simulate(parts.world, _law(parts, c), parts.sensors, Timing(T, T / 20, 2.0))
        s = np.abs(np.asarray(tr["sigma_x"]))
        n = s.size
        return float(np.max(s[3 * n // 4:]) / np.max(s[n // 2: 3 * n // 4]))

    assert growth(0.95 * limit) < 1.0 < growth(1.05 * limit)


def test_linear_loop_against_the_simulator() -> None:
    """Position mode in free motion: a 10 mV actuator-disturbance step from t_d; the simulated
    position minus the undisturbed run follows the linear closed loop's step response."""
    from slidingmodes.sim.world import World

    res = analyze("pzt-force-limit", {"hysteresis_a": 0.0})
    mode = res.mode("position/free")
    b = load_builtin("pzt-force-limit").build({"hysteresis_a": 0.0})
    world, T = b.world, b.timing.control_period
    t_d, dv, n = 0.02, 0.01, 300

    class Disturbed(World):
        def __init__(self, inner: World, amp: float) -> None:
            self.inner, self.amp = inner, amp
            self.n_state, self.n_u = inner.n_state, inner.n_u

        def initial_state(self):  # type: ignore[no-untyped-def]
            return self.inner.initial_state()

        def derivative(self, t, y, u):  # type: ignore[no-untyped-def]
            return self.inner.derivative(t, y, u + (self.amp if t >= t_d - 1e-12 else 0.0))

        def signals(self, t, Y):  # type: ignore[no-untyped-def]
            return self.inner.signals(t, Y)

        def signal_specs(self):  # type: ignore[no-untyped-def]
            return self.inner.signal_specs()

        def sample(self, t, y):  # type: ignore[no-untyped-def]
            return self.inner.sample(t, y)

    timing = Timing(T, b.timing.integration_step, t_d + n * T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = [simulate(Disturbed(world, a), b.controller, b.sensors, timing,
                         tau_init=b.tau_init, engine="reference") for a in (dv, 0.0)]
    k0 = round(t_d / T)
    dx = (np.asarray(runs[0]["x"]) - np.asarray(runs[1]["x"]))[k0 : k0 + n]
    out = list(mode.closed_loop.output_labels).index("true:x")
    lin = dv * np.asarray(ct.step_response(mode.closed_loop[out, 0],
                                           T=np.arange(n) * T).outputs).ravel()
    assert np.max(np.abs(dx)) > 0
    np.testing.assert_allclose(dx, lin, rtol=0, atol=0.02 * np.max(np.abs(lin)))


def test_relay_with_amplifier_lag_describing_function_against_the_simulator() -> None:
    """pzt-force-limit in free position mode with its law swapped for a relay Psi = K sign(sigma)
    (K = 50 m/s^2) and the amplifier slowed to 500 Hz: the describing-function prediction
    (:func:`relay_limit_cycle`) of sigma's chattering against the simulated one (t in
    [0.1, 0.3] s): frequency from the upward zero crossings, amplitude of the fundamental
    (sqrt 2 x the RMS of sigma about its mean), each within 20 %."""
    from slidingmodes.analysis.linear.describing import relay_limit_cycle
    from slidingmodes.control.reaching import Linear, Relay

    K = 50.0
    ov = {"amplifier_bandwidth": 500.0, "hysteresis_a": 0.0, "k_e": 0.0, "duration": 0.3}
    sp = scenario_parts("pzt-force-limit", ov)
    b = sp.built
    c0 = b.controller

    def with_law(law: Linear | Relay) -> SlidingModeController:
        lv = c0.levels[0]
        return SlidingModeController(
            c0.model, [Level(lv.name, lv.manifolds, law)], estimator=c0.estimator,
            actuation=c0.actuation, period=c0.period, position_signal=c0.position_signal,
            command_names=["u"], torque_names=["f"], initial_velocity=c0.initial_velocity)

    spec = pzt_modes(b, sp.params)[0]  # type: ignore[arg-type]
    assert spec.name == "position/free"

    def loop_at(D: float):  # type: ignore[no-untyped-def]
        site = dataclasses.replace(spec.sites[0], controller=with_law(Linear(D)))
        return analyze_mode(dataclasses.replace(spec, sites=[site]), quick=True)

    pred = relay_limit_cycle(loop_at, lambda s: K * np.sign(s), 1e4, 3e4, rtol=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = simulate(b.world, with_law(Relay(K)), b.sensors, b.timing, tau_init=b.tau_init)
    t, s = np.asarray(tr["t"]), np.asarray(tr["sigma_x"])
    s = s[t > 0.1] - np.mean(s[t > 0.1])
    tt = t[t > 0.1]
    up = np.flatnonzero(np.diff(np.sign(s)) > 0)
    f_sim = (up.size - 1) / (tt[up[-1]] - tt[up[0]])
    a_sim = math.sqrt(2.0) * float(np.std(s))
    assert pred.frequency == pytest.approx(f_sim, rel=0.2)
    assert pred.amplitude == pytest.approx(a_sim, rel=0.2)
    assert float(np.max(np.abs(s))) < 1.5 * a_sim  # a near-sinusoidal cycle, not bursts
    print(f"relay DF: D* = {pred.gain:.5g} 1/s, f = {pred.frequency:.4g} Hz (sim {f_sim:.4g}), "
          f"a = {pred.amplitude:.4g} m/s (sim {a_sim:.4g})")


def _fast_rms(t: np.ndarray, x: np.ndarray, window: int, t0: float, t1: float,
              mask: np.ndarray | None = None) -> float:
    """RMS over t in [t0, t1) of x minus its centred moving average over ``window`` samples
    (the oscillation around the slow motion)."""
    fast = x - np.convolve(x, np.ones(window) / window, mode="same")
    m = (t >= t0) & (t < t1) & (np.ones_like(t, dtype=bool) if mask is None else mask)
    return float(np.sqrt(np.mean(fast[m] ** 2)))


def _bilateral_run(overrides: dict[str, float]):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = load_builtin("bilateral-1dof").run(overrides).trajectory
    return np.asarray(tr["t"]), tr


#: the largest master nominal-mass ratio m_n / m of bilateral-1dof's free mode on the linear
#: model: (overrides, limit) for the previous-sample estimate, the default observer
#: (1000 rad/s), and the split pair over a 1 ms link with the default observer
MASS_LIMITS = [({"observer_bandwidth": math.inf}, 1.030), ({}, 1.483),
               ({"delay": 1e-3}, 1.463)]


@pytest.mark.slow
@pytest.mark.parametrize(("overrides", "limit"), MASS_LIMITS, ids=["g_inf", "g_1000", "split_1ms"])
def test_bilateral_master_mass_limit_against_the_simulator(overrides: dict[str, float],
                                                           limit: float) -> None:
    """bilateral-1dof: the largest master nominal-mass ratio m_n / m with a stable free mode on
    the linear model (stable at 0.99 x, unstable at 1.01 x the stated limit) against the
    simulator at 0.95 x and 1.05 x. Onset: the master force's oscillation (f_m minus its
    51-sample centred mean, RMS over t in [1.4, 1.6) s of free motion) below 1 mN (stable: the
    slave encoder's floor is ~0.03 mN) or above 10 mN (a limit cycle, 165-185 Hz). The
    ``split_1ms`` case is the split pair's free mode over a 1 ms link (two controllers, the
    other side's signals one period late)."""
    def stable(r: float) -> bool:
        res = analyze("bilateral-1dof", {**overrides, "master_mass_scale": r}, quick=True)
        return res.mode("free").stable

    assert stable(0.99 * limit) and not stable(1.01 * limit)

    def oscillation(r: float) -> float:
        t, tr = _bilateral_run({**overrides, "master_mass_scale": r, "duration": 1.7})
        return _fast_rms(t, np.asarray(tr["f_m"]), 51, 1.4, 1.6)

    assert oscillation(0.95 * limit) < 1e-3 < 1e-2 < oscillation(1.05 * limit)


#: bilateral-delay's contact mode at a 2 ms link: the largest stable wall stiffness on the
#: linear model [N/m] (the delay boundary resolved in k_e, since the simulator's delay is a
#: multiple of T: at the default wall the contact mode is stable at 1 ms, unstable at 2 ms)
DELAY_KE_LIMIT = 166.6e3


@pytest.mark.slow
def test_bilateral_delay_contact_limit_against_the_simulator() -> None:
    """bilateral-delay: where the delayed pair's contact becomes a limit cycle. On the linear
    model the contact mode at d = 2 ms is stable below k_e = 166.6 kN/m (checked at 0.99 x and
    1.01 x); in simulation (the split pair, 8.05 s: contact from 6.1 s) at 0.95 x and 1.05 x
    that k_e. Onset: the RMS of e_F minus its 0.2 s centred moving average, in contact over t in
    [7, 8) s (the loading phase, F_e 4-8 N, around the model's operating point), below 0.01 N
    (no cycle: ~3e-5 N) or above 0.1 N (a limit cycle: ~0.2 N)."""
    base = {"delay": 2e-3}

    def radius(k_e: float) -> float:
        res = analyze("bilateral-delay", {**base, "k_e": k_e}, quick=True)
        return res.mode("contact").spectral_radius

    assert radius(0.99 * DELAY_KE_LIMIT) < 1.0 < radius(1.01 * DELAY_KE_LIMIT)

    def cycle(k_e: float) -> float:
        t, tr = _bilateral_run({**base, "k_e": k_e, "duration": 8.05})
        F_e = np.asarray(tr["F_e"])
        return _fast_rms(t, np.asarray(tr["e_F"]), 200, 7.0, 8.0, F_e > 0)

    assert cycle(0.95 * DELAY_KE_LIMIT) < 0.01 < 0.1 < cycle(1.05 * DELAY_KE_LIMIT)
