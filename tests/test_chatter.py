"""The chattering and event-count metrics on synthetic signals with known answers, and the
hysteretic contact-cycle count of the noisy PZT run (physics notes C.3: 2 contact cycles)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.analysis import chatter
from slidingmodes.errors import ParameterError

FS = 10_000.0  # Hz


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261216)


def _t(duration: float) -> np.ndarray:
    return np.arange(round(duration * FS)) / FS


def test_sine_frequency_and_chattering_index() -> None:
    t = _t(2.0)
    f0, amp = 37.3, 2.5
    u = 1.0 + amp * np.sin(2 * math.pi * f0 * t + 0.3)
    assert chatter.dominant_frequency(t, u) == pytest.approx(f0, rel=2e-3)
    # TV of a sine per period is 4 amp; range 2 amp: index = 2 f0 (whole periods up to one)
    n_per = f0 * (t[-1] - t[0])
    assert chatter.chattering_index(t, u) == pytest.approx(2 * f0, rel=1.5 / n_per)


def test_square_wave_at_known_frequency() -> None:
    t = _t(1.0)
    f0 = 165.0
    u = np.where(np.sin(2 * math.pi * f0 * t + 0.1) >= 0, 20.0, -20.0)
    assert chatter.dominant_frequency(t, u) == pytest.approx(f0, rel=2e-3)
    # two jumps of the full range per period
    assert chatter.chattering_index(t, u) == pytest.approx(2 * f0, rel=0.02)
    assert chatter.saturation_fraction(u, -20.0, 20.0) == 1.0
    assert chatter.saturation_fraction(u, -30.0, 20.0) == pytest.approx(0.5, abs=0.01)
    assert chatter.saturation_fraction(u, None, 20.0) == pytest.approx(0.5, abs=0.01)


def test_per_actuator_columns() -> None:
    t = _t(1.0)
    u = np.column_stack([np.sin(2 * math.pi * 10 * t), np.full(t.size, 0.3),
                         np.clip(2 * np.sin(2 * math.pi * 50 * t), -1, 1)])
    f = chatter.dominant_frequency(t, u)
    assert isinstance(f, np.ndarray) and f.shape == (3,)
    assert_allclose(f[[0, 2]], [10.0, 50.0], rtol=3e-3, atol=0)
    assert f[1] == 0.0
    ci = chatter.chattering_index(t, u)
    assert isinstance(ci, np.ndarray) and ci[1] == 0.0
    sf = chatter.saturation_fraction(u, [-1, -1, -1], [1, 1, 1])
    assert isinstance(sf, np.ndarray)
    # |2 sin| >= 1 for 2/3 of the time
    assert sf[2] == pytest.approx(2 / 3, abs=0.01)
    assert sf[1] == 0.0


def test_noisy_step_crossing_zero_is_one_event(rng: np.random.Generator) -> None:
    t = _t(1.0)
    x = 0.1 * np.tanh((t - 0.5) / 0.05) + rng.normal(0.0, 0.01, t.size)
    naive = int(np.count_nonzero((x[:-1] <= 0) & (x[1:] > 0)))
    assert naive > 1  # the noise grazes zero: a plain crossing count is wrong
    assert chatter.count_events(x, 0.05, -0.05) == 1
    segs = chatter.hysteretic_segments(x, 0.05, -0.05)
    assert segs[0][1] == t.size and abs(t[segs[0][0]] - 0.5) < 0.05
    # minimum duration: the same with a plain threshold and 10 ms
    assert chatter.count_events(x, 0.0, 0.0, t=t, min_duration=0.01) == 1


def test_switch_count_with_minimum_duration() -> None:
    t = _t(1.0)
    flag = ((t > 0.2) & (t < 0.6)).astype(float)
    flag[2500] = 0.0  # a one-sample glitch inside the interval
    flag[8000] = 1.0  # and one outside
    assert chatter.count_switches(flag) == 6
    assert chatter.count_switches(flag, t=t, min_duration=1e-3) == 2
    with pytest.raises(ParameterError, match="off"):
        chatter.hysteretic_segments(flag, 0.2, 0.5)
    with pytest.raises(ParameterError, match="sample times"):
        chatter.count_events(flag, 0.5, 0.5, min_duration=0.1)


def test_pzt_noisy_contact_cycles_are_two() -> None:
    """With 1 nm / 10 mN sensor noise the measured contact force grazes zero; counted with a
    0.1 N / 0.02 N hysteresis band the run has its 2 contact cycles and 2 mode switches each."""
    from slidingmodes.experiment.files import load_builtin

    sc = load_builtin("pzt-force-limit")
    res = sc.run({"position_noise": 1e-9, "force_noise": 0.01})
    tr = res.trajectory
    t = tr["t"]
    Fm = tr["F_e_meas"]
    naive = int(np.count_nonzero((Fm[:-1] <= 0) & (Fm[1:] > 0)))
    assert naive > 2
    cycles = chatter.count_events(Fm, 0.1, 0.02, t=t, min_duration=5e-3)
    assert cycles == 2
    switches = chatter.count_switches(tr["force_mode"], t=t, min_duration=5e-3)
    assert switches / cycles == 2
