"""The five-bar world's compiled integrator (engine/constrained.py) against the Python world
(sim/constrained_world.py, the definition): the integrated states, every signal, and whole short
runs of fivebar-task and bilateral-xy (every channel, spec and metadata), and what it does not
cover."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from same_trajectory import assert_same_trajectory
from slidingmodes.engine import constrained, simulate, simulate_sites
from slidingmodes.environment.operator import HarmonicPath, Operator
from slidingmodes.errors import ModelError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning
from slidingmodes.plants.five_bar import FiveBarPlant
from slidingmodes.sim.bilateral_world import TeleoperatorWorld
from slidingmodes.sim.constrained_world import ConstrainedWorld

# The compiled q'' sums the small products in another order than numpy's BLAS and inverts the
# 4 x 4 M with numba's LAPACK call: the states agree to ~1e-15 relative over 200 control steps
# (measured), the closed loops to ~1e-10 of a channel's scale over 200 steps (bilateral-xy's
# slave encoders quantize: a rounding-level difference can move one count late in a run).
RTOL = 1e-7
# the loop-closure residual phi is itself rounding (1e-16 .. 1e-13 m): compared in metres at the
# rounding of the handle's position (0.3 m x 1e-13), not relative to its own tiny scale
PHI_ATOL = 3e-14


def _atol(key, rtol, scale):
    return PHI_ATOL if key.startswith("phi") else rtol * scale + 1e-18


def _operator_force(t, p, pd):
    return 5.0 * (np.array([0.01 * np.sin(t), 0.3]) - p) - 0.5 * pd


def _integrate(world, y0, steps=200):
    y, rows = y0.copy(), []
    for k in range(steps):
        rec = np.empty((4, world.n_state))
        y = world.integrate(y, k * 1e-3, np.array([0.05, -0.03]) * np.cos(0.01 * k), 2.5e-4, 4,
                            rec)
        rows.append(rec)
    return np.concatenate(rows)


@pytest.mark.parametrize("handle_force", [None, _operator_force])
def test_the_compiled_integrator_gives_the_worlds_states_and_signals(handle_force):
    world = ConstrainedWorld(FiveBarPlant(gravity=(0.0, -9.81, 0.0)), handle_force=handle_force)
    y0 = world.initial_state()
    t = np.arange(800) * 2.5e-4
    ref = _integrate(world, y0)
    ref_sig = world.signals(t, ref)
    ref_sample = world.sample(0.1, ref[400])
    assert constrained.install(world) == []
    assert isinstance(world.compiled_dynamics, constrained.CompiledConstrainedDynamics)
    comp = _integrate(world, y0)
    comp_sig = world.signals(t, comp)
    comp_sample = world.sample(0.1, ref[400])
    np.testing.assert_allclose(comp, ref, rtol=1e-12, atol=1e-14)
    assert float(np.max(np.abs(ref[:, 4:]))) > 0.05  # it moved
    assert list(comp_sig) == list(ref_sig)
    for key in ref_sig:
        scale = float(np.max(np.abs(ref_sig[key])))
        np.testing.assert_allclose(comp_sig[key], ref_sig[key], rtol=1e-10,
                                   atol=_atol(key, 1e-10, scale), err_msg=key)
        np.testing.assert_allclose(comp_sample[key], ref_sample[key], rtol=1e-10,
                                   atol=_atol(key, 1e-10, scale), err_msg=key)
    assert float(np.max(np.abs(comp_sig["lambda"]))) > 1e-3
    # compiled=False runs the definition even with the integrator installed
    again = world.integrate(y0, 0.0, np.array([0.05, -0.03]), 2.5e-4, 4, compiled=False)
    np.testing.assert_array_equal(again, _integrate(world.__class__(
        world.plant, handle_force=handle_force), y0, 1)[-1])
    constrained.install(world, on=False)
    assert world.compiled_dynamics is None


def test_a_singular_state_raises_the_worlds_model_error():
    world = ConstrainedWorld(FiveBarPlant())
    constrained.install(world)
    y = world.initial_state()
    y[4] = np.nan  # a non-finite velocity: q'' is not finite
    with pytest.raises(ModelError, match="singular or not finite"):
        world.integrate(y, 0.0, np.zeros(2), 1e-4, 1)


def test_what_the_compiled_integrator_does_not_cover():
    class Other(ConstrainedWorld):
        pass

    w = Other(FiveBarPlant())
    assert "Other" in (constrained.unsupported_reason(w) or "")
    assert constrained.install(w) != []
    assert w.compiled_dynamics is None
    assert constrained.unsupported_reason(ConstrainedWorld(FiveBarPlant())) is None


def _build(name, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        return load_builtin(name).build(overrides)


def _same(comp, ref, rtol=RTOL):
    assert_same_trajectory(comp, ref, rtol, lambda key, scale: _atol(key, rtol, scale))


def test_fivebar_task_run_matches_the_python_world():
    p = _build("fivebar-task", {"duration": 0.2})

    def run(engine):
        return simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                        engine=engine)

    ref = run("reference")
    assert p.world.compiled_dynamics is None
    comp = run("auto")
    assert isinstance(p.world.compiled_dynamics, constrained.CompiledConstrainedDynamics)
    _same(comp, ref)
    assert float(np.max(np.abs(ref["tau_a_0"]))) > 1e-3


def test_bilateral_xy_run_matches_the_python_world():
    p = _build("bilateral-xy", {"duration": 0.2})
    assert type(p.world) is TeleoperatorWorld

    def run(engine):
        return simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, seed=0,
                              tau_init=p.tau_init, engine=engine)

    ref = run("reference")
    assert p.world.master.compiled_dynamics is None
    comp = run("auto")
    cd = p.world.master.compiled_dynamics
    assert isinstance(cd, constrained.CompiledConstrainedDynamics)
    assert cd.operator is p.world.operator  # the operator's force compiled
    _same(comp, ref)
    assert float(np.max(np.abs(ref["F_h_y"]))) > 1e-3  # the operator pushes


def test_the_teleoperators_compiled_operator_force_is_the_operators():
    op = Operator(500.0, 5.0, HarmonicPath.circle([0.0, 0.3], 0.004, 2.0))
    world = ConstrainedWorld(FiveBarPlant())
    world.handle_force = lambda t, p, pd: op.force(t, p, pd)[0]
    y0 = world.initial_state()
    ref = _integrate(world, y0, 50)
    cd = constrained.CompiledConstrainedDynamics(world, op)
    world.compiled_dynamics = cd
    comp = _integrate(world, y0, 50)
    np.testing.assert_allclose(comp, ref, rtol=1e-12, atol=1e-14)
    s = world.sample(0.01, ref[-1])
    F = op.force(0.01, s["p_handle"], s["v_handle"])[0]
    np.testing.assert_allclose(s["F_h"], F, rtol=1e-12, atol=1e-15)
    assert float(np.max(np.abs(F))) > 1e-3


def test_the_world_loop_names_what_the_teleoperator_still_lacks():
    from slidingmodes.engine import world_unsupported_reason
    from slidingmodes.errors import ParameterError

    p = _build("bilateral-xy", {"duration": 0.01})
    why = world_unsupported_reason(p.world, p.sites, p.sensors, p.timing, link=p.link)
    assert why is not None and "TeleoperatorWorld" in why and "constrained dynamics" in why
    assert "TeleoperatorModel" not in why  # the controller itself is covered (constrained_step)
    with pytest.raises(ParameterError, match="TeleoperatorWorld"):
        simulate_sites(p.world, p.sites, p.sensors, p.timing, link=p.link, engine="compiled")


@pytest.mark.parametrize("options", [{"projection": True, "projection_tol": 1e-15},
                                     {"closed": False}, {"baumgarte": 0.0}])
def test_projection_open_chain_and_no_baumgarte_match_the_world(options):
    """The projection (the world's own, after each compiled step), the open 2R + 2R chain (no
    multipliers, every joint actuated) and the unstabilized closure."""
    world = ConstrainedWorld(FiveBarPlant(gravity=(0.0, -9.81, 0.0)), **options)
    y0 = world.initial_state()
    u = np.full(world.n_u, 0.02)

    def run():
        y, rows = y0.copy(), []
        for k in range(100):
            rec = np.empty((4, world.n_state))
            y = world.integrate(y, k * 1e-3, u * np.cos(0.02 * k), 2.5e-4, 4, rec)
            rows.append(rec)
        return np.concatenate(rows)

    ref = run()
    n_proj = world.projections
    constrained.install(world)
    world.initial_state()  # clears the log and the projection count
    comp = run()
    np.testing.assert_allclose(comp, ref, rtol=1e-11, atol=1e-13)
    assert world.projections == n_proj
    if options.get("projection"):
        assert n_proj > 0  # the projection acted
    t = np.arange(400) * 2.5e-4
    lam = world.signals(t, comp)["lambda"]
    if options.get("closed") is False:
        assert np.all(lam == 0.0)
    else:
        assert float(np.max(np.abs(lam))) > 1e-3
