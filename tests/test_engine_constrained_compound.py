"""bilateral-xy's compiled controller step (engine/constrained_step.py ``CompoundStep``, the
compound path of engine/constrained_model.py) against the Python controller (TeleoperatorModel,
HandleTask, TeleoperatorActuation, the couplings' task-map coordinates: the definition): the
compound model's terms and the handle task state by state, the commands and channels step by
step on a run's measurements, a short closed loop, and the routing of a default run."""

from __future__ import annotations

import copy
import dataclasses
import warnings

import numpy as np
import pytest

from same_trajectory import assert_same_trajectory
from slidingmodes.core.model import Context
from slidingmodes.engine import constrained, parts, simulate_sites
from slidingmodes.engine import constrained_step as cs
from slidingmodes.engine import layout as K
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning
from slidingmodes.plants.five_bar import FiveBarPlant, inverse_kinematics
from slidingmodes.sim import link as sim_link

PHI_ATOL = 3e-14
# The central level (four couplings on the compound plant) is ill-conditioned: its J P J^T has
# the handle's inverse inertia (~3 1/kg) beside the stages' (~1e-5 1/kg, mass ratio ~1e7), so
# the hierarchy's solve (the kernel's against LAPACK's) moves the commands by ~1e-8 of their
# scale (measured over a 50-step run: f_s_y 1.1e-8, f_s_x 3.3e-10, tau_a 1.5e-11) while the
# sliding variables agree to ~1e-15.
U_RTOL = 1e-7


def _build(duration=0.05, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        return load_builtin("bilateral-xy").build({"duration": duration, **options})


def _close(mine, ref, rtol, what, floor=0.0):
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    np.testing.assert_allclose(mine, ref, rtol=0, atol=rtol * scale + floor, err_msg=what)


def _states(model, n, seed=0):
    """Closed five-bar configurations near home, stage positions, random velocities."""
    rng = np.random.default_rng(seed)
    plant = FiveBarPlant()
    for _ in range(n):
        P = np.array([0.0, 0.3134]) + rng.uniform(-0.02, 0.02, 2)
        q = np.concatenate([plant.closed_configuration(inverse_kinematics(P)),
                            rng.normal(0.0, 1e-3, model.nv - model.nm)])
        yield q, rng.normal(0.0, 0.5, model.nv)


def test_the_compound_model_block_gives_the_models_terms_and_the_handle_task():
    p = _build()
    c = p.sites[0].controller
    model = c.model
    fast = cs.compile_constrained_step(c)
    assert isinstance(fast, cs.CompoundStep)
    iw, fw, nv, nm = fast.iw, fast.fw, fast.nv, model.nm
    assert (nv, nm) == (6, 4)
    handle = model.master.frame_id("handle")
    row = fast._frame_order.index(handle)
    out = int(iw[int(iw[K.H_O_FRAMES]) + row * K.FR_W + K.FR_OUT])
    task = c.levels[0].manifolds[0].coord.task
    for q, v in _states(model, 200):
        ms = model.evaluate(q, v)
        fast._dynamics(q, v)
        assert parts.run_part("constrained_model", iw, fw, q, v) == 0
        got = fast.terms()
        M = fw[iw[K.H_F_M]:iw[K.H_F_M] + nv * nv].reshape(nv, nv)
        n = fw[iw[K.H_F_N]:iw[K.H_F_N] + nv]
        for key, mine, ref in (("M", M, ms.M), ("P", got["P"], ms.P), ("n", n, ms.n)):
            _close(mine, ref, 1e-12, key)
        np.testing.assert_allclose(got["a0"], ms.a0[:nm], rtol=1e-12, atol=1e-14 * float(
            np.max(np.abs(got["Jt"]))), err_msg="a0")
        assert np.all(ms.a0[nm:] == 0)
        # the stages' masses side by side, exactly: no coupling with the five-bar
        assert np.array_equal(np.diag(M)[nm:], model.ms_)
        assert np.array_equal(np.diag(got["P"])[nm:], 1.0 / model.ms_)
        assert not np.any(M[:nm, nm:]) and not np.any(got["P"][nm:, :nm])
        # the handle task (the frame row the couplings' task terms read), padded to nv
        te = task.compute(Context(0.0, 1e-3, q, v, {}, ms))
        J = fw[out + 12:out + 12 + 6 * nv].reshape(6, nv)
        a = fw[out + 12 + 6 * nv:out + 18 + 6 * nv]
        np.testing.assert_allclose(fw[out:out + 2], te.x, rtol=0, atol=1e-15)
        _close(J[:2], te.J, 1e-12, "J_handle")
        np.testing.assert_allclose(a[:2], te.Jdot_v, rtol=1e-12, atol=1e-14, err_msg="Jdot_v")
        assert not np.any(J[:, nm:])
        # independent of the reference: P moves nothing along the five-bar's loop closure
        assert float(np.max(np.abs(got["J"] @ got["P"][:nm, :nm]))) < 1e-12 * float(
            np.max(np.abs(got["P"][:nm, :nm])))


def _run_measurements(duration=0.05):
    """The measurements and the reset measurement the Python controller saw in a run."""
    p = _build(duration)
    c = p.sites[0].controller
    c.engine = "reference"
    seen: list = []
    first: list = []
    step, reset = c.step, c.reset
    c.step = lambda m: (seen.append(copy.deepcopy(m)), step(m))[1]
    c.reset = lambda m, tau_init=None: (first.append(copy.deepcopy(m)), reset(m, tau_init))[1]
    sim_link.simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, seed=0,
                            tau_init=p.tau_init)
    return first[0], seen, p.tau_init


def test_the_compiled_step_gives_the_controllers_commands_and_channels():
    m0, seen, tau_init = _run_measurements()
    assert {"F_h_x", "F_e_y", "q"} <= set(seen[1].signals)
    ref = _build().sites[0].controller
    comp = cs.for_run(_build().sites[0].controller)
    ref.reset(m0, tau_init)
    comp.reset(m0, tau_init)
    assert isinstance(comp.fast, cs.CompoundStep)
    A: dict[str, list[float]] = {}
    B: dict[str, list[float]] = {}
    us, ur = [], []
    for meas in seen:
        a = ref.step(meas)
        b = comp.step(meas)
        assert b.u.shape == a.u.shape == (4,)
        assert list(b.channels) == list(a.channels)
        us.append(b.u)
        ur.append(a.u)
        for key, val in a.channels.items():
            A.setdefault(key, []).append(val)
            B.setdefault(key, []).append(b.channels[key])
    for i in range(4):  # each command against its own scale over the run
        _close(np.array(us)[:, i], np.array(ur)[:, i], U_RTOL, f"u[{i}]")
    for key in A:
        rtol = U_RTOL if key.startswith(("tau_", "f_s_")) else 1e-11
        _close(np.array(B[key]), np.array(A[key]), rtol, key, floor=1e-300)
    assert max(abs(x) for x in A["zeta_F_y"]) > 0  # the force couplings read the forces


@pytest.mark.parametrize("options", [{}, {"delay": 2e-3, "loss": 0.1, "force_noise": 0.01},
                                     {"master_encoder_counts": 2048}])
def test_a_closed_loop_matches_the_python_controller(options):
    """Measured (0.2 s): the split link's run 2.7e-8 of a channel's scale (v_s_y), the master
    encoders' 3.9e-9 (x_s_y), phi differing in its rounding only."""
    out = []
    for wrap in (None, cs.for_run):
        p = _build(0.2, **options)
        constrained.install(p.world)
        sites = p.sites if wrap is None else [dataclasses.replace(s, controller=wrap(s.controller))
                                              for s in p.sites]
        out.append((sim_link.simulate_sites(p.world, sites, p.sensors, p.timing, link=p.link,
                                            seed=0, tau_init=p.tau_init), sites))
    (ref, _), (comp, sites) = out
    assert all(isinstance(s.controller.fast, cs.CompoundStep) for s in sites)
    assert_same_trajectory(comp, ref, 1e-7, lambda key, scale: (
        PHI_ATOL if key.startswith("phi") else 1e-7 * scale + 1e-18))
    assert float(np.max(np.abs(ref["F_h_y"]))) > 1e-3


@pytest.mark.parametrize("engine", ["auto", "reference"])
def test_a_default_run_steps_the_compound_controller_compiled(engine, monkeypatch):
    """engine.simulate_sites routes each site's controller through constrained_step.for_run:
    the compiled step unless the controller's own engine is "reference"."""
    used: list = []
    orig = cs.CompiledConstrainedController.reset

    def spy(self, measurement, tau_init=None):
        orig(self, measurement, tau_init)
        used.append(type(self.fast))

    monkeypatch.setattr(cs.CompiledConstrainedController, "reset", spy)
    p = _build(0.005)
    for s in p.sites:
        s.controller.engine = engine
    simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, seed=0,
                   tau_init=p.tau_init)
    assert used == ([cs.CompoundStep] if engine == "auto" else [])


def test_the_split_sites_and_what_the_compound_step_does_not_cover():
    p = _build(0.005, delay=1e-3)
    assert len(p.sites) == 2
    assert all(cs.unsupported_reason(s.controller) is None for s in p.sites)
    c = _build().sites[0].controller
    assert cs.unsupported_reason(c) is None
    c.levels = [c.levels[0], c.levels[0]]
    c.laws = [c.laws[0], c.laws[0]]
    assert "more than one level" in str(cs.unsupported_reason(c))
    assert cs.compile_constrained_step(c) is None


@pytest.mark.parametrize("options", [{}, {"force_noise": 0.02, "master_encoder_counts": 2048},
                                     {"delay": 2e-3, "loss": 0.1, "force_noise": 0.01},
                                     {"average": False, "sensor_period": 5e-4},
                                     {"sensor_period": 1e-3}])
def test_the_compiled_ticks_give_the_sensor_banks_measurements_to_the_bit(options, monkeypatch):
    """The teleoperator's control period with its ticks compiled (engine/teleop_ticks.py)
    against the Python _advance (world.sample_many, SensorBank): every channel, the
    measurements included, bit for bit (same integrator, same noise streams)."""
    from slidingmodes.engine import teleop_ticks

    def run(compiled_ticks):
        p = _build(0.1, **options)
        with monkeypatch.context() as mp:
            if not compiled_ticks:
                mp.setattr(teleop_ticks.CompiledTicks, "start", lambda self, *a, **k: None)
            tr = simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, seed=3,
                                tau_init=p.tau_init)
        assert isinstance(p.world.compiled_ticks, teleop_ticks.CompiledTicks)
        return tr

    ref, comp = run(False), run(True)
    assert list(comp) == list(ref) and comp.specs == ref.specs
    for key in ref:
        assert np.array_equal(comp[key], ref[key], equal_nan=True), key
    if options.get("force_noise"):
        assert float(np.std(np.diff(ref["F_e_x_meas"]))) > 1e-3  # the noise is in


def test_what_the_compiled_ticks_do_not_cover():
    from slidingmodes.engine import teleop_ticks
    from slidingmodes.sim.sensors import Sensor

    p = _build(0.01)
    constrained.install(p.world)
    assert teleop_ticks.unsupported_reason(p.world, p.sensors) is None
    why = teleop_ticks.unsupported_reason(p.world, [*p.sensors, Sensor("x_h_x")])
    assert "x_h_x" in str(why)
    constrained.install(p.world, on=False)
    assert p.world.compiled_ticks is None
    assert "not installed" in str(teleop_ticks.unsupported_reason(p.world, p.sensors))
