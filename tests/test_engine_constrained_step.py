"""The five-bar's compiled controller step (engine/constrained_step.py, engine/constrained_model.py)
against the Python controller (ConstrainedRigidBodyModel, PlanarFramePosition,
ConstrainedActuation: the definition): the constrained model's terms state by state, the
commands and channels step by step, short closed loops of fivebar-task, the singular
constraint's fault 2, and what the step does not cover."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from slidingmodes.core.types import Measurement
from slidingmodes.engine import constrained, parts
from slidingmodes.engine import constrained_step as cs
from slidingmodes.errors import FaultWarning
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning
from slidingmodes.plants.five_bar import constraint_terms
from slidingmodes.sim import simulate as sim

# the loop-closure residual phi is itself rounding (1e-16 .. 1e-13 m): compared in metres
PHI_ATOL = 3e-14
OPTIONS = [
    {},
    {"estimator": "exact", "gravity_y": -9.81},
    {"estimator": "disturbance-observer", "estimator_bandwidth": 200.0},
    {"saturation": "norm", "tau_max": 0.05},
    {"tau_max": 0.02},
]


def _build(**options):
    return load_builtin("fivebar-task").build({"duration": 0.2, **options})


def _states(q0, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield q0 + rng.normal(0.0, 0.05, q0.size), rng.normal(0.0, 0.5, q0.size)


def _close(mine, ref, rtol, what):
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    np.testing.assert_allclose(mine, ref, rtol=0, atol=rtol * scale, err_msg=what)


@pytest.mark.parametrize("gravity_y", [0.0, -9.81])
def test_the_constrained_model_block_gives_the_models_terms(gravity_y):
    p = _build(gravity_y=gravity_y, estimator="exact")
    c = p.controller
    fast = cs.compile_constrained_step(c)
    assert fast is not None
    q0, _, _ = p.world.plant.initial_state()
    worst_null = 0.0
    for q, v in _states(q0, 200):
        ms = c.model.evaluate(q, v)
        ct = constraint_terms(ms)
        fast._dynamics(q, v)
        assert parts.run_part("constrained_model", fast.iw, fast.fw, q, v) == 0
        got = fast.terms()
        for key, ref in (("P", ms.P), ("L", ct.L), ("Jt", ct.Jt), ("J", ct.J)):
            _close(got[key], ref, 1e-12, key)
        # J' v from the joints' a_gf + R^T g (engine/step.py: ~1e-15 m/s^2 of g, not bit for
        # bit with computeAllTerms' data.a): absolute rounding of gravity's size
        floor = 1e-14 * (1.0 + abs(gravity_y))
        for key, ref, gain in (("Jdot_v", ct.Jdot_v, 1.0),
                               ("a0", ms.a0, float(np.max(np.abs(ct.Jt))))):
            np.testing.assert_allclose(got[key], ref, rtol=1e-12, atol=floor * gain, err_msg=key)
        np.testing.assert_allclose(got["phi"], ct.phi, rtol=0, atol=PHI_ATOL)
        # independent of the reference's code: P = N_phi M^-1 moves nothing along the
        # constraint (J_phi P = 0) and J~ is a right inverse of J_phi (J_phi J~ = I)
        worst_null = max(worst_null, float(np.max(np.abs(got["J"] @ got["P"])))
                         / float(np.max(np.abs(got["P"]))))
        np.testing.assert_allclose(got["J"] @ got["Jt"], np.eye(2), atol=1e-12)
    assert worst_null < 1e-12


def _measurements(p, n, seed=1):
    q0, _, _ = p.world.plant.initial_state()
    for k, (q, v) in enumerate(_states(q0, n, seed)):
        yield Measurement(k * p.timing.control_period, {"q": q, "v": v})


@pytest.mark.parametrize("options", [*OPTIONS, {"feedforward": "gravity", "gravity_y": -9.81},
                                     {"feedforward": "none", "gravity_y": -9.81}])
def test_the_compiled_step_gives_the_controllers_commands_and_channels(options):
    options = dict(options)
    feedforward = options.pop("feedforward", None)
    ref, mine = _build(**options), _build(**options)
    if feedforward is not None:  # the model's known forces: b + g, g only, or none
        ref.controller.model.feedforward = mine.controller.model.feedforward = feedforward
    comp = cs.for_run(mine.controller)
    m0 = next(_measurements(ref, 1))
    ref.controller.reset(m0, ref.tau_init)
    comp.reset(m0, mine.tau_init)
    assert isinstance(comp.fast, cs.ConstrainedStep)
    saturated = 0
    for meas in _measurements(ref, 150):
        a = ref.controller.step(meas)
        b = comp.step(meas)
        assert b.u.shape == a.u.shape == (2,)
        _close(b.u, a.u, 1e-12, "u")
        assert list(b.channels) == list(a.channels)
        for key, val in a.channels.items():
            scale = max(abs(val), 1e-300)
            assert abs(b.channels[key] - val) <= 1e-11 * scale + 1e-15, key
        saturated += int(a.channels["saturated"])
    if "tau_max" in options:
        assert saturated > 0  # the bound acted


def _runs(options, duration=0.2):
    out = []
    for wrap in (None, cs.for_run):
        p = load_builtin("fivebar-task").build({"duration": duration, **options})
        constrained.install(p.world)
        ctrl = p.controller if wrap is None else wrap(p.controller)
        out.append((sim.simulate(p.world, ctrl, p.sensors, p.timing, tau_init=p.tau_init), ctrl))
    return out


@pytest.mark.parametrize("options", OPTIONS[:3])
def test_a_closed_loop_matches_the_python_controller(options):
    (ref, _), (comp, ctrl) = _runs(options)
    assert isinstance(ctrl.fast, cs.ConstrainedStep)
    assert list(comp) == list(ref)
    assert comp.specs == ref.specs
    assert comp.meta == ref.meta
    for key in ref:
        scale = float(np.max(np.abs(ref[key])))
        atol = PHI_ATOL if key.startswith("phi") else 1e-7 * scale + 1e-18
        np.testing.assert_allclose(comp[key], ref[key], rtol=1e-7, atol=atol, err_msg=key)
    assert float(np.max(np.abs(ref["e_handle_0"]))) > 1e-6  # it tracked something


def test_a_singular_constraint_holds_the_last_command_as_the_controller_does():
    ref, mine = _build(), _build()
    comp = cs.for_run(mine.controller)
    ms = list(_measurements(ref, 6))
    ref.controller.reset(ms[0], ref.tau_init)
    comp.reset(ms[0], mine.tau_init)
    for meas in ms[:5]:
        a, b = ref.controller.step(meas), comp.step(meas)
    # both chains stretched along y: J_phi of rank 1, L NaN (fault 2, the command held)
    bad = Measurement(5e-3, {"q": np.array([0.5 * math.pi, 0.0, 0.5 * math.pi + 1e-9, 0.0]),
                             "v": np.zeros(4)})
    with pytest.warns(FaultWarning):
        a = ref.controller.step(bad)
    with pytest.warns(FaultWarning):
        b = comp.step(bad)
    assert a.channels["fault"] == b.channels["fault"] == 2.0
    np.testing.assert_array_equal(a.u, ref.controller.workspace.u_prev)
    _close(b.u, a.u, 1e-12, "held u")
    assert list(b.channels) == list(a.channels)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b = ref.controller.step(ms[5]), comp.step(ms[5])  # and on again
    assert a.channels["fault"] == b.channels["fault"] == 0.0
    _close(b.u, a.u, 1e-12, "u after the fault")


def test_what_the_constrained_step_does_not_cover():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        xy = load_builtin("bilateral-xy").build({"duration": 0.01})
    why = [cs.unsupported_reason(s.controller) for s in xy.sites]
    assert why == [None]  # the compound model (tests/test_engine_constrained_compound.py)
    panda = load_builtin("panda-plane").build({"duration": 0.01}).controller
    assert "RigidBodyModel" in str(cs.unsupported_reason(panda))
    p = _build()
    c = p.controller
    assert cs.unsupported_reason(c) is None
    c.levels = [c.levels[0], c.levels[0]]  # a second level below the handle
    c.laws = [c.laws[0], c.laws[0]]
    assert "more than one level" in str(cs.unsupported_reason(c))
    assert cs.compile_constrained_step(c) is None


def test_for_run_steps_a_constrained_model_compiled_and_leaves_the_others_to_the_step():
    from slidingmodes.engine.step import CompiledController
    from slidingmodes.errors import ParameterError

    p = _build()
    c = p.controller
    assert isinstance(cs.for_run(c), cs.CompiledConstrainedController)
    c.engine = "reference"
    assert cs.for_run(c) is c
    panda = load_builtin("panda-plane").build({"duration": 0.01})
    wrapped = cs.for_run(panda.controller)
    assert type(wrapped) is CompiledController
    # engine="compiled" on a controller the step does not cover names the part
    q = _build()
    c = q.controller
    c.engine = "compiled"
    c.levels = [c.levels[0], c.levels[0]]
    c.laws = [c.laws[0], c.laws[0]]
    run = cs.for_run(c)
    with pytest.raises(ParameterError, match="more than one level"):
        run.reset(next(_measurements(q, 1)), q.tau_init)


def test_a_constrained_program_binds_its_blocks_around_the_rigid_body_model():
    from slidingmodes.engine import layout as K

    p = _build()
    fast = cs.compile_constrained_step(p.controller)
    iw = fast.iw
    assert parts.parts_used(iw) == ["frames", "task", "hierarchy", "model", "terms"]
    cb = int(iw[K.H_CONSTRAINED])
    assert cb > 0 and int(iw[K.H_MODEL]) == K.MODEL_CONSTRAINED
    assert int(iw[K.H_ACT]) == K.ACT_CONSTRAINED and int(iw[K.H_NU]) == 2
    assert int(iw[K.H_ADDR_MODEL]) == parts.part_address("constrained_model")
    assert int(iw[cb + K.CB_ADDR_RIGID]) == parts.part_address("model")
    assert int(iw[K.H_ADDR_MANIFOLD]) == parts.part_address("constrained_manifold")
    assert int(iw[cb + K.CB_ADDR_MANIFOLD]) == parts.part_address("manifold")
    # the loop closure's tips are frame rows of the program, beside the handle's
    assert len(fast._frame_order) == 3
    # a plain rigid-body program has no constrained block
    plain = load_builtin("panda-plane").build({"duration": 0.01}).controller
    from slidingmodes.engine import program

    assert int(program.encode(plain).iw[K.H_CONSTRAINED]) == 0
