"""The Panda worlds' compiled closed loop (engine/multibody.py) against the Python world and loop
(sim/multibody_world.py, sim/simulate.py: the definition): one evaluation of the right-hand side
and of the sensors' signals (table contact with damping and tangential damping, a push on
another frame), whole short runs of panda-contact and panda-plane in contact and under the push
(every channel, spec and the metadata), vector sensors with noise, quantization, averaging and
two sensor ticks per period, and what the loop does not cover."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from same_trajectory import assert_same_trajectory
from slidingmodes.engine import multibody, simulate
from slidingmodes.environment.frame_contact import Table
from slidingmodes.errors import ParameterError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.plants.rigid_body import RigidBodyPlant
from slidingmodes.sim.multibody_world import MultibodyWorld, Push
from slidingmodes.sim.sensors import Sensor, SensorBank

# One evaluation: q'' by a Cholesky factor of Pinocchio's M against the world's ABA, the frame
# block against computeFrameJacobian: measured 1e-15 .. 1e-14 of the scale. The closed loops
# amplify those through the previous-sample estimate (eq. (8)): measured ~1e-10 of a channel's
# scale over 200 steps; channels that are rounding themselves (a torque of 1e-10 N m) are
# compared at ATOL of the unit.
EVAL_RTOL = 1e-12
RTOL = 1e-7
ATOL = 1e-12


def _build(name, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_builtin(name).build(overrides)


def _same(comp, ref, rtol=RTOL):
    assert_same_trajectory(comp, ref, rtol, lambda key, scale: rtol * scale + ATOL)


def _world(push_frame):
    plant = RigidBodyPlant.from_robot("panda")
    fid = plant.frame_id("panda_hand_tcp")
    p_home = plant.frame_position(plant.q0, fid)
    table = Table(p_home + np.array([0.01, -0.02, 0.004]), (0.1, -0.2, 1.0), stiffness=2e4,
                  damping=50.0, tangential_damping=20.0)
    push = Push(push_frame, (3.0, -10.0, 20.0), start=0.1, duration=0.2)
    return MultibodyWorld(plant, table, contact_frame="panda_hand_tcp", push=push)


def _timing():
    from slidingmodes.sim.sampling import Timing

    return Timing(control_period=1e-3, integration_step=2.5e-4, duration=0.01)


@pytest.mark.parametrize("push_frame", ["panda_hand_tcp", "panda_link5"])
def test_one_evaluation_is_the_worlds(push_frame):
    world = _world(push_frame)
    c = _build("panda-contact", {"duration": 0.01})
    loop = multibody.CompiledMultibodyLoop(world, c.controller, c.sensors, _timing(), None, 0)
    y0 = world.initial_state()
    rng = np.random.default_rng(3)
    checked_contact = 0
    for t in (0.0, 0.15, 0.25, 0.31):
        for _ in range(4):
            y = y0 + np.concatenate([rng.normal(0, 0.01, 7), rng.normal(0, 0.3, 7)])
            u = rng.normal(0, 5.0, 7)
            ref = world.derivative(t, y, u)
            comp = loop.derivative(t, y, u)
            np.testing.assert_allclose(comp, ref, rtol=0,
                                       atol=EVAL_RTOL * float(np.max(np.abs(ref))))
            rs, cs = world.sample(t, y), loop.sample(t, y)
            assert set(rs) == set(cs)
            for k in rs:
                r = np.asarray(rs[k], dtype=float).reshape(-1)
                np.testing.assert_allclose(cs[k], r, rtol=0,
                                           atol=EVAL_RTOL * (1.0 + float(np.max(np.abs(r)))),
                                           err_msg=k)
            checked_contact += int(rs["F_n"][0] > 0)
            assert (np.any(rs["F_push"] != 0)) == (0.1 <= t < 0.3)
    assert checked_contact >= 4  # the table pushes in most of these states


def test_panda_contact_in_contact_with_force_noise_matches_the_python_loop():
    p = _build("panda-contact", {"duration": 0.2, "table_gap": 0.002, "approach_time": 0.1,
                                 "force_noise": 0.05, "seed": 4})

    def run(engine):
        return simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                        seed=4, engine=engine)

    ref = run("reference")
    assert multibody.unsupported_reason(p.world, p.controller, p.sensors, p.timing) is None
    comp = run("compiled")
    _same(comp, ref)
    assert float(np.min(ref["F_e_2"])) < -1.0  # pressing on the table
    assert not np.array_equal(ref["F_e_meas_2"], ref["F_e_2"])  # the noise is there


def test_panda_plane_under_the_push_with_vector_sensors_matches_the_python_loop():
    p = _build("panda-plane", {"duration": 0.3, "push_start": 0.05, "push_duration": 0.1})
    # two ticks per period: q noisy and quantized (7 components: the bank's 4096-value noise
    # blocks hold 585 samples, so a block boundary falls inside the run), v averaged, the push
    # and the contact frame's position read once per period
    sensors = [Sensor("q", period=5e-4, noise_std=1e-7, quantization=1e-8),
               Sensor("v", period=5e-4, average=True),
               Sensor("F_push", name="push"), Sensor("p_ee", noise_std=1e-6)]

    def run(engine):
        return simulate(p.world, p.controller, sensors, p.timing, tau_init=p.tau_init, seed=7,
                        engine=engine)

    ref = run("reference")
    comp = run("compiled")
    _same(comp, ref)
    # before the push nothing acts on the arm: the loop's evaluations are the world's own aba
    # (u - friction v, the same RK4 arithmetic), so the states are the same numbers
    before = ref.t < 0.05
    for i in range(7):
        assert np.array_equal(comp[f"q_{i}"][before], ref[f"q_{i}"][before])
        assert np.array_equal(comp[f"v_{i}"][before], ref[f"v_{i}"][before])
    assert float(np.max(np.abs(ref["push_meas_2"]))) > 1.0
    assert float(np.max(np.abs(ref["e_plane_0"]))) > 1e-6  # the push moved the hand


def test_auto_runs_the_compiled_loop_and_reference_the_python_one(monkeypatch):
    p = _build("panda-contact", {"duration": 0.01})
    built = []
    real = multibody.compile_multibody

    def spy(*a, **kw):
        built.append(real(*a, **kw))
        return built[-1]

    monkeypatch.setattr(multibody, "compile_multibody", spy)
    simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init)
    assert len(built) == 1 and isinstance(built[0], multibody.CompiledMultibodyLoop)
    simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
             engine="reference")
    assert len(built) == 1


def test_what_the_compiled_loop_does_not_cover():
    p = _build("panda-contact", {"duration": 0.01})
    why = multibody.unsupported_reason(p.world, p.controller, p.sensors, p.timing,
                                       record="integration")
    assert why is not None and "record='integration'" in why
    with pytest.raises(ParameterError, match="record='integration'"):
        simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                 record="integration", engine="compiled")
    bad = [Sensor("q"), Sensor("v"), Sensor("F_e", faults=((0.0, 0.1),))]
    assert "t = 0" in str(multibody.unsupported_reason(p.world, p.controller, bad, p.timing))
    assert "a MultibodyWorld" in str(multibody.unsupported_reason(object(), p.controller,
                                                                  p.sensors, p.timing))


def test_the_mujoco_backend_is_named():
    pytest.importorskip("mujoco")
    p = _build("panda-contact", {"duration": 0.01, "backend": "mujoco"})
    why = multibody.unsupported_reason(p.world, p.controller, p.sensors, p.timing)
    assert why is not None and "MuJoCo" in why
    with pytest.raises(ParameterError, match="MuJoCo"):
        simulate(p.world, p.controller, p.sensors, p.timing, tau_init=p.tau_init,
                 engine="compiled")


@pytest.mark.parametrize("size", [1, 3, 7])
def test_the_presampled_noise_is_the_sensor_banks(size):
    sensors = [Sensor("v"), Sensor("q", noise_std=0.5)]
    bank = SensorBank(sensors, 11)
    n = 2000  # several of the bank's 4096-value blocks
    drawn = []
    for _ in range(n):
        bank.sample(0.0, {"v": np.zeros(size), "q": np.zeros(size)}, [0, 1])
        drawn.append(bank.read()["q"] / 0.5)
    noise, off = multibody.vector_noise(sensors, [size, size], 11, [n, n])
    assert off[:size].tolist() == [0] * size
    comp = np.column_stack([noise[o:o + n] for o in off[size:]])
    np.testing.assert_array_equal(comp, np.array(drawn))


def test_a_buffer_that_is_not_the_datas_is_refused():
    from slidingmodes.engine import multibody_kernels as MK
    from slidingmodes.errors import ModelError

    p = _build("panda-contact", {"duration": 0.01})
    loop = multibody.CompiledMultibodyLoop(p.world, p.controller, p.sensors, p.timing, None, 0)
    stale = np.array(loop._pm.createData().M)  # a copy of another Data's M, not the loop's
    loop._pi[MK.P_ADDR_M] = stale.__array_interface__["data"][0]
    with pytest.raises(ModelError, match="disagree"):
        loop._check()
