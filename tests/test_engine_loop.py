"""The engine's compiled 1-DOF loop (engine.loop) against the Python reference loop of sim.simulate.

The reference is an independent implementation (the generic controller, hierarchy solver,
estimators and SensorBank in Python); the compiled loop runs the engine's one step kernel (the
rigid-body step's) on a constant-inertia model, with the plant and the sensors in numba.
Every channel of both trajectories must agree, with the same names, specs and meta. Runs are
short (a few thousand control steps) so the reference takes a fraction of a second.
"""

from __future__ import annotations

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.actuation import DirectActuation, GainActuation
from slidingmodes.control.controller import Level, SlidingModeController
from slidingmodes.control.estimators import (
    DisturbanceObserver,
    EquivalentControlEstimate,
    ExactModel,
    NoEstimate,
    TaskDisturbanceObserver,
)
from slidingmodes.control.reaching import (
    BoundaryLayerRelay,
    FiniteTime,
    Linear,
    Relay,
    SampledLinear,
    SuperTwisting,
)
from slidingmodes.control.saturation import ClipSaturation, NormSaturation, NoSaturation
from slidingmodes.engine import compile_loop, simulate
from slidingmodes.engine import loop_unsupported_reason as unsupported_reason
from slidingmodes.environment.contact import UnilateralSpring
from slidingmodes.errors import FaultWarning, ParameterError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.tracking import JointTask, TrackingManifold
from slidingmodes.plants.axis import Axis1D
from slidingmodes.plants.models import ConstantInertiaModel, LinearForce
from slidingmodes.references import Constant, Ramp, Sinusoid, SumReference
from slidingmodes.sim.sampling import Timing
from slidingmodes.sim.sensors import Sensor
from slidingmodes.sim.world import OneDofWorld

#: relative agreement of every channel; the absolute floor is this times the channel's scale
RTOL = 1e-10
ATOL_REL = 1e-12


def assert_same(ref, fast) -> None:
    """Same channels in the same order, same specs and meta, values equal to rounding."""
    assert list(fast) == list(ref)
    assert fast.specs == ref.specs
    assert fast.meta == ref.meta
    for name in ref:
        a = ref[name]
        b = fast[name]
        assert b.shape == a.shape, name
        assert_allclose(np.isnan(b), np.isnan(a), err_msg=f"NaN pattern of {name}")
        finite = np.isfinite(a)
        scale = float(np.max(np.abs(a[finite]))) if finite.any() else 0.0
        assert_allclose(b, a, rtol=RTOL, atol=ATOL_REL * scale + 1e-300, equal_nan=True,
                        err_msg=f"channel {name}")


def run_both(parts, *, record="control", seed=0, sensors=None, catch=False):
    """(reference, compiled) trajectories of the same configuration, and their warnings;
    ``parts``: built parts, or a dict of world, controller, sensors, timing (and tau_init)."""
    if isinstance(parts, dict):
        parts = SimpleNamespace(**{"tau_init": None, **parts})
    args = (parts.world, parts.controller, sensors or parts.sensors, parts.timing)
    kw = {"tau_init": parts.tau_init, "record": record, "seed": seed,
          "meta": {"case": "test"}}
    with warnings.catch_warnings(record=True) as w_ref:
        warnings.simplefilter("always")
        ref = simulate(*args, engine="reference", **kw)
    with warnings.catch_warnings(record=True) as w_fast:
        warnings.simplefilter("always")
        fast = simulate(*args, engine="compiled", **kw)
    msgs_ref = [(w.category, str(w.message)) for w in w_ref if issubclass(w.category, FaultWarning)]
    msgs_fast = [(w.category, str(w.message)) for w in w_fast
                 if issubclass(w.category, FaultWarning)]
    return ref, fast, msgs_ref, msgs_fast


# ---- PZT ---------------------------------------------------------------------------------
def pzt(**kw):
    # omega = 20 rad/s makes one contact cycle last 0.31 s instead of 12.6 s
    base = {"contact_time": 0.0, "x_r_omega": 20.0, "duration": 0.3}
    base.update(kw)
    return load_builtin("pzt-force-limit").build(base)


def test_pzt_force_mode_entered_and_left():
    ref, fast, _, _ = run_both(pzt())
    assert_same(ref, fast)
    for name in ref:  # the same operations in the same order: bit for bit
        np.testing.assert_array_equal(fast[name], ref[name], err_msg=name)
    fm = fast["force_mode"]
    # in contact from t = 0 (17 N > F_r): limited at once, released, limited again
    assert np.any(np.diff(fm) == -1) and np.any(np.diff(fm) == 1)
    # the paper's claim, measured: while limited the force settles at F_r (after 5 ms)
    t = fast["t"]
    entry = t[1:][np.diff(fm) == 1][0]
    limited = (fm == 1) & (t > entry + 5e-3)
    limited &= np.concatenate([[False], fm[:-1] == 1])
    assert_allclose(fast["F_e"][limited], 11.5, rtol=0, atol=1e-3)


def test_pzt_noise_quantization_averaging_fast_sensors():
    parts = pzt(duration=0.05)
    T = parts.timing.control_period
    sensors = [
        Sensor("x", period=T / 5, noise_std=1e-9, quantization=0.5e-9, average=True),
        Sensor("F_e", period=T / 5, noise_std=0.01, average=True),
    ]
    # 1000 control steps x 5 samples: more than one 4096-block of the SensorBank's noise
    ref, fast, _, _ = run_both(parts, sensors=sensors, seed=7)
    assert_same(ref, fast)
    assert np.std(fast["x_meas"] - fast["x"]) > 1e-10  # the noise is really there


def test_pzt_mixed_sensor_periods_and_latest_sample():
    parts = pzt(duration=0.02)
    T = parts.timing.control_period
    sensors = [
        Sensor("x", period=T / 5, noise_std=2e-9, average=False),
        Sensor("F_e", period=T, noise_std=0.02, quantization=1e-3, average=True),
        Sensor("u_p", name="volts", period=T / 5, average=True),
    ]
    ref, fast, _, _ = run_both(parts, sensors=sensors, seed=3)
    assert_same(ref, fast)


def test_pzt_sensor_fault_window():
    parts = pzt(duration=0.03, fault_start=0.01, fault_duration=0.0021)
    ref, fast, w_ref, w_fast = run_both(parts)
    assert_same(ref, fast)
    faulty = fast["fault"] == 1
    assert_allclose(faulty, np.isnan(fast["x_meas"]))  # fault exactly when x was NaN
    assert abs(np.count_nonzero(faulty) - 0.0021 / 50e-6) <= 1
    assert np.all(np.isfinite(fast["u"]))
    assert w_fast == w_ref and len(w_fast) == 1


def test_pzt_record_integration():
    parts = pzt(duration=0.01)
    ref, fast, _, _ = run_both(parts, record="integration")
    assert_same(ref, fast)
    assert fast.n == 1 + 200 * 10


# ---- Axis1D: every law and estimator -----------------------------------------------------
T_AX = 1e-3


def axis_parts(law, estimator, variant: int):
    """An Axis1D loop; ``variant`` cycles velocity source, error rate, actuation and bounds."""
    ax = Axis1D(1.0, damping=2.0, sin_gain=10.0, stiffness=5.0 * (variant % 2),
                disturbances=[(2.0, 3.0, 0.0), (1.0, 7.0, 0.5)], x0=0.02, v0=0.1)
    ref = SumReference((
        SumReference((Sinusoid(0.0, 0.5, 2.0, -math.pi / 2), Constant(0.01))),
        Sinusoid(0.0, 0.2, 5.0, -math.pi / 2),
    ))
    rate = "difference" if variant % 3 == 1 else "velocity"
    measured_v = variant % 2 == 0
    manifold = TrackingManifold(JointTask([0], 1), ref, 20.0, error_rate=rate, name="q")
    known = None if variant % 4 == 3 else LinearForce(K=5.0 * (variant % 2), B=1.5)
    model = ConstantInertiaModel(1.1, known)
    actuation = [
        DirectActuation(),
        GainActuation(2.0, ClipSaturation(-15.0, 20.0)),
        DirectActuation(NormSaturation(25.0)),
        GainActuation(0.5, NoSaturation()),
    ][variant % 4]
    controller = SlidingModeController(
        model, [Level("lv", [manifold], law)], estimator=estimator, actuation=actuation,
        period=T_AX, position_signal="x", velocity_signal="v" if measured_v else None,
        initial_velocity=[0.1] if variant % 5 == 0 else None,
    )
    world = OneDofWorld(ax, UnilateralSpring(0.3, 200.0, 1.0) if variant % 3 == 2 else None)
    sensors = [Sensor("x", quantization=1e-6 if variant % 2 else 0.0), Sensor("v"),
               Sensor("F_e")]
    return {"world": world, "controller": controller, "sensors": sensors,
            "timing": Timing(T_AX, T_AX / 20, 1.0), "tau_init": [0.5] if variant % 2 else None}


LAWS = {
    "linear": Linear(50.0),
    "sampled": SampledLinear(0.5),
    "relay": Relay(20.0),
    "finite_half": FiniteTime(rho=30.0, delta=0.5),
    "finite_07": FiniteTime(rho=30.0, delta=0.7),
    "boundary": BoundaryLayerRelay(20.0, 0.05),
    "super_twisting": SuperTwisting(8.0, 100.0),
}
ESTIMATORS = {
    "exact": ExactModel(),
    "none": NoEstimate(),
    "eq_inf": EquivalentControlEstimate(),
    "eq_g": EquivalentControlEstimate(g=300.0, feedforward=False),
    "task_dob": TaskDisturbanceObserver(200.0),
    "dob": DisturbanceObserver(400.0),
    "dob_inf": DisturbanceObserver(math.inf, feedforward=False),
}


@pytest.mark.parametrize("est_name", list(ESTIMATORS))
@pytest.mark.parametrize("law_name", list(LAWS))
def test_axis_laws_and_estimators(law_name, est_name):
    variant = list(LAWS).index(law_name) + 2 * list(ESTIMATORS).index(est_name)
    parts = axis_parts(LAWS[law_name], ESTIMATORS[est_name], variant)
    ref, fast, _, _ = run_both(parts)
    assert_same(ref, fast)


def test_axis_record_integration():
    parts = axis_parts(Relay(20.0), EquivalentControlEstimate(), 4)
    ref, fast, _, _ = run_both(parts, record="integration")
    assert_same(ref, fast)


def test_non_finite_command_is_held():
    """fault = 2: a huge manifold slope makes sigma overflow; the last command is held."""
    ax = Axis1D(1.0, disturbances=[(1.0, 3.0, 0.3)])
    manifold = TrackingManifold(JointTask([0], 1), Constant(0.0), 1e300, name="q")
    controller = SlidingModeController(
        ConstantInertiaModel(1e20), [Level("lv", [manifold], Linear(100.0))],
        estimator=ExactModel(), period=T_AX, position_signal="x", velocity_signal="v")
    parts = {"world": OneDofWorld(ax), "controller": controller,
             "sensors": [Sensor("x"), Sensor("v")], "timing": Timing(T_AX, T_AX / 4, 0.2)}
    ref, fast, w_ref, w_fast = run_both(parts)
    assert_same(ref, fast)
    assert np.any(fast["fault"] == 2)
    assert np.all(np.isfinite(fast["u_0"]))
    assert w_fast == w_ref and len(w_fast) == 1


# ---- what falls back -----------------------------------------------------------------------
def test_unsupported_configurations_fall_back():
    parts = axis_parts(Linear(50.0), ExactModel(), 0)
    world, controller, sensors, timing = (parts[k] for k in ("world", "controller", "sensors",
                                                              "timing"))
    assert compile_loop(world, controller, sensors, timing) is not None
    # a plant with a Python n(x, v, t)
    py_world = OneDofWorld(Axis1D(1.0, n=lambda x, v, t: 2.0 * v + 10.0 * math.sin(x)))
    assert compile_loop(py_world, controller, sensors, timing) is None
    assert "not compiled" in (unsupported_reason(py_world, controller, sensors, timing) or "")
    # a Ramp compiles in the loop as in the rigid-body step (the same encoders)
    ramp = TrackingManifold(JointTask([0], 1), Ramp([0.0], [0.1], 0.0, 0.5), 20.0)
    ctl_ramp = SlidingModeController(ConstantInertiaModel(1.0), [Level("lv", [ramp], Linear(50.0))],
                                     period=T_AX, position_signal="x", velocity_signal="v")
    assert compile_loop(world, ctl_ramp, sensors, timing) is not None
    short = Timing(T_AX, T_AX / 20, 0.05)
    assert_same(simulate(world, ctl_ramp, sensors, short, engine="reference"),
                simulate(world, ctl_ramp, sensors, short, engine="compiled"))

    # a reference the engine does not know (a subclass: it may override evaluate)
    class Shifted(Constant):
        pass

    own = TrackingManifold(JointTask([0], 1), Shifted([0.05]), 20.0)
    ctl_own = SlidingModeController(ConstantInertiaModel(1.0), [Level("lv", [own], Linear(50.0))],
                                    period=T_AX, position_signal="x", velocity_signal="v")
    assert compile_loop(world, ctl_own, sensors, timing) is None
    ref = simulate(world, ctl_own, sensors, short, engine="reference")
    auto = simulate(world, ctl_own, sensors, short)  # auto falls back to the reference
    assert_same(ref, auto)
    with pytest.raises(ParameterError, match=r"not supported: levels.0..manifolds.0..reference: "
                                             r"reference Shifted"):
        simulate(world, ctl_own, sensors, short, engine="compiled")
    with pytest.raises(ParameterError, match="compiled=False"):
        simulate(world, controller, sensors, short, engine="compiled", compiled=False)
    with pytest.raises(ParameterError, match="engine"):
        simulate(world, controller, sensors, short, engine="numba")


def test_sensor_fault_at_time_zero_falls_back():
    parts = pzt(duration=0.002, fault_start=0.0, fault_duration=0.001)
    args = (parts.world, parts.controller, parts.sensors, parts.timing)
    assert "t = 0" in (unsupported_reason(*args) or "")
    with pytest.warns(FaultWarning):
        traj = simulate(*args, tau_init=parts.tau_init)
    assert "fault" in traj


def test_invalid_input_is_refused_like_the_reference():
    parts = pzt(duration=0.01)
    bad = [Sensor("x", period=parts.timing.control_period / 2.5), Sensor("F_e")]
    for engine in ("reference", "compiled"):
        with pytest.raises(ParameterError, match="period"):
            simulate(parts.world, parts.controller, bad, parts.timing, engine=engine)


def test_fault_at_the_first_step_is_run_by_the_reference():
    """A non-finite command at t = 0: the reference records only the fault channel; the
    compiled engine hands the run to it and gives the same trajectory."""
    ax = Axis1D(1.0, x0=1e-3)
    manifold = TrackingManifold(JointTask([0], 1), Constant(0.0), 1e300, name="q")
    controller = SlidingModeController(
        ConstantInertiaModel(1e20), [Level("lv", [manifold], Linear(100.0))],
        estimator=ExactModel(), period=T_AX, position_signal="x", velocity_signal="v")
    parts = {"world": OneDofWorld(ax), "controller": controller,
             "sensors": [Sensor("x"), Sensor("v")], "timing": Timing(T_AX, T_AX / 4, 0.01)}
    ref, fast, w_ref, w_fast = run_both(parts)
    assert_same(ref, fast)
    assert np.all(fast["fault"] == 2)
    assert w_fast == w_ref and len(w_fast) == 1


def test_stale_kernel_caches_are_dropped():
    """numba keys a cache on its own module's source: the engine drops cached kernels older than
    any of its kernel modules (they inline each other and freeze the layout's constants)."""
    import os
    from pathlib import Path

    from slidingmodes.engine import layout

    cache = Path(layout.__file__).parent / "__pycache__"
    cache.mkdir(exist_ok=True)
    stale = cache / "loop_kernels.loop_run-0.py0.nbi"
    stale.write_bytes(b"")
    os.utime(stale, (1.0, 1.0))  # older than every source
    assert layout.drop_stale_caches() >= 1
    assert not stale.exists()


def test_pzt_scalar_rk4_equals_the_python_rk4_bit_for_bit():
    """Both loops integrate the PZT with rk4_steps' scalar branch (the state in registers, the
    rhs's scalar form pzt_derivative): it must give the Python RK4 (rk4_reference over the
    array rhs) bit for bit, in free motion, into the contact, recording every substep and not
    recording (the loop's stores of the record are conditional: without them the compiler may
    schedule the same operations otherwise, never change them)."""
    from slidingmodes.plants.piezo import PiezoStack
    from slidingmodes.sim.world import OneDofWorld

    w = OneDofWorld(PiezoStack(), UnilateralSpring(22e-6, 10e6, 1.0))
    y0 = w.initial_state()
    rec_c, rec_p = np.zeros((2000, 4)), np.zeros((2000, 4))
    yc = w.integrate(y0, 0.0, np.array([70.0]), 5e-6, 2000, rec_c, compiled=True)
    yp = w.integrate(y0, 0.0, np.array([70.0]), 5e-6, 2000, rec_p, compiled=False)
    np.testing.assert_array_equal(yc, yp)
    np.testing.assert_array_equal(rec_c, rec_p)
    fe = w.signals(np.zeros(2000), rec_c)["F_e"]
    assert fe[0] == 0.0 and np.any(fe > 0)  # starts free, reaches the contact
    # without a record: the same final state, and the same as the Python RK4 from states on
    # the way, in and out of the contact
    np.testing.assert_array_equal(w.integrate(y0, 0.0, np.array([70.0]), 5e-6, 2000), yp)
    for j0 in range(100, 2000, 300):
        y_j, t_j, u = rec_p[j0 - 1], j0 * 5e-6, np.array([70.0 - 0.01 * j0])
        np.testing.assert_array_equal(w.integrate(y_j, t_j, u, 5e-6, 10),
                                      w.integrate(y_j, t_j, u, 5e-6, 10, compiled=False))


def test_kept_returns_its_argument_bit_for_bit():
    """memory.kept, the optimization barrier of the sensors' quantization branch, is the
    identity on every float64: signed zeros, subnormals, infinities and NaN payloads."""
    import numba as nb

    from slidingmodes.engine.memory import kept

    @nb.njit
    def through(a, out):
        for i in range(a.size):
            out[i] = kept(a[i])

    bits = np.array([0, 1 << 63, 1, 0x000FFFFFFFFFFFFF, 0x7FF0000000000000, 0xFFF0000000000000,
                     0x7FF8000000000001, 0xFFF4000000000123, 0x3FF0000000000001,
                     0x7FEFFFFFFFFFFFFF], dtype=np.uint64)
    a = bits.view(np.float64)
    out = np.empty_like(a)
    through(a, out)
    assert out.view(np.uint64).tolist() == bits.tolist()
