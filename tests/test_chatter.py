"""The chattering, actuator-health and event-count metrics on synthetic signals with known
answers, the "no chattering" pass flag, and the hysteretic contact-cycle count of a noisy PZT run
(physics notes C.4: 2 contact cycles, 2 switches each)."""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.analysis import chatter
from slidingmodes.errors import ParameterError

FS = 10_000.0  # Hz


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261216)


@contextlib.contextmanager
def _no_warning() -> Iterator[None]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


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
    """With 1 nm / 10 mN sensor noise the true contact force grazes zero at each touch (a plain
    F_e > 0 count finds many more); the reported metrics, counted with the 0.1 N / 0.02 N
    hysteresis band and 5 ms minimum duration, have the run's 2 contact cycles and 2 mode
    switches each (physics notes C.4). The reference runs 4 times faster than the default (x_r =
    20 + cos(2 t) um, 10 pi / 4 s, contact from pi / 2 s) to keep the test short."""
    from slidingmodes.analysis import metrics as mt
    from slidingmodes.experiment.files import load_builtin

    sc = load_builtin("pzt-force-limit")
    res = sc.run({"position_noise": 1e-9, "force_noise": 0.01, "x_r_omega": 2.0,
                  "duration": 2.5 * math.pi, "contact_time": 0.5 * math.pi})
    tr = res.trajectory
    naive = len(mt.segments((tr["F_e"] > 0) & (tr["t"] >= 0.5 * math.pi)))
    assert naive > 2
    assert res.metrics["contact_cycles"] == 2
    assert res.metrics["mode_switches"] == 4
    assert res.metrics["switches_per_cycle"] == 2.0
    # the same count from the measured force, which the noise grazes too
    assert chatter.count_events(tr["F_e_meas"], 0.1, 0.02, t=tr["t"], min_duration=5e-3) == 2


def test_oscillation_frequency_sees_a_buzz_under_a_stroke() -> None:
    t = _t(2.0)
    # a 0.5 Hz stroke of 10 units under a 0.2-unit buzz at 165 Hz
    u = 10.0 * np.sin(2 * math.pi * 0.5 * t) + 0.2 * np.sin(2 * math.pi * 165.0 * t)
    assert chatter.dominant_frequency(t, u) == pytest.approx(0.5, abs=0.5)  # the stroke
    assert chatter.oscillation_frequency(t, u) == pytest.approx(165.0, rel=2e-3)


def _channels(t: np.ndarray, u: np.ndarray, bound: float) -> dict[str, np.ndarray]:
    return {"t": t, "f_a": np.clip(u, -bound, bound), "f_a_req": u, "fault": np.zeros(t.size)}


def test_actuator_health_of_a_command_chattering_at_its_bound() -> None:
    """A command whose request jumps between +-30 at 165 Hz, clipped at +-20: at the bound in
    every sample, two full-range jumps per period (index 2 f = 330 /s), oscillation at 165 Hz;
    a smooth stroke within the bound: never at it, index 2 / (period) over whole periods."""
    t = _t(1.0)
    u = np.where(np.sin(2 * math.pi * 165.0 * t + 0.1) >= 0, 30.0, -30.0)
    h = chatter.actuator_health(_channels(t, u, 20.0))["f_a"]
    assert h["saturation_fraction"] == 1.0
    assert h["chattering_index"] == pytest.approx(330.0, rel=0.02)
    assert h["oscillation_frequency"] == pytest.approx(165.0, rel=2e-3)
    smooth = 15.0 * np.sin(2 * math.pi * 2.0 * t)
    # a third of the samples beyond 15 sin at 10: |sin| > 2/3 for 1 - 2 asin(2/3)/(pi/2) of the time
    hs = chatter.actuator_health(_channels(t, smooth, 10.0))["f_a"]
    frac = 1.0 - math.asin(2.0 / 3.0) / (math.pi / 2.0)
    assert hs["saturation_fraction"] == pytest.approx(frac, abs=2e-3)
    h0 = chatter.actuator_health(_channels(t, smooth, 100.0))["f_a"]
    assert h0["saturation_fraction"] == 0.0
    assert h0["chattering_index"] == pytest.approx(4.0, rel=0.01)  # 2 periods x 4 amp / 2 amp
    # faulted samples are left out: a glitch while fault != 0 adds no variation
    ch = _channels(t, smooth, 100.0)
    ch["f_a"] = ch["f_a"].copy()
    ch["f_a"][100:110] = 1e3
    ch["fault"][100:110] = 1.0
    assert chatter.actuator_health(ch)["f_a"]["chattering_index"] == pytest.approx(4.0, rel=0.01)


def test_a_short_run_chattering_at_its_bound_fails_its_flag() -> None:
    """A 0.1 s run is too short for the index alone (one smooth stroke scores 10 /s), so it
    gets the at-the-bound flag instead: a request banging between +-30 at 165 Hz, clipped at
    +-20 (16.5 periods of 2 full-range sweeps: 33 sweeps, at the bound in every sample) fails
    it; a smooth stroke into the clip that stays there (at the bound in most samples, one
    sweep), and sensor noise on a still command clipped now and then (hundreds of sweeps of its
    tiny range, at the bound in < 5 % of the samples), pass it."""
    t = _t(0.1)
    buzz = np.where(np.sin(2 * math.pi * 165.0 * t + 0.1) >= 0, 30.0, -30.0)
    stroke = np.minimum(30.0 * t / 0.02, 30.0)
    noise = 19.9 + 0.03 * np.random.default_rng(0).standard_normal(t.size)
    for u, ok in ((buzz, False), (stroke, True), (noise, True)):
        metrics = {"pass": {"rms < 2": True}}
        chatter.add_actuator_health(metrics, {}, _channels(t, u, 20.0))
        assert chatter.NO_CHATTER_FLAG not in metrics["pass"]
        assert metrics["pass"][chatter.BOUND_CHATTER_FLAG] is ok, (u[:5], metrics)
        overall = {"all_pass": True}
        chatter.add_actuator_health(overall, {}, _channels(t, u, 20.0))
        assert overall["all_pass"] is ok and overall["no_chattering"] is ok
    h = chatter.actuator_health(_channels(t, noise, 20.0))["f_a"]
    assert h["chattering_index"] > 1000.0 and h["saturation_fraction"] < 0.05  # index alone: no


def test_the_no_chattering_flag_joins_the_pass_flags() -> None:
    t = _t(1.0)
    buzz = np.where(np.sin(2 * math.pi * 165.0 * t) >= 0, 30.0, -30.0)
    smooth = 5.0 * np.sin(2 * math.pi * 1.0 * t)
    for u, ok in ((buzz, False), (smooth, True)):
        metrics = {"rms": 1.0, "pass": {"rms < 2": True}}
        specs: dict = {}
        chatter.add_actuator_health(metrics, specs, _channels(t, u, 20.0))
        assert metrics["pass"][chatter.NO_CHATTER_FLAG] is ok
        assert "actuators" in specs and "< 5 /s" in chatter.NO_CHATTER_FLAG
        overall = {"all_pass": True}
        chatter.add_actuator_health(overall, {}, _channels(t, u, 20.0))
        assert overall["all_pass"] is ok and overall["no_chattering"] is ok
    plain: dict = {"x": 1.0}
    chatter.add_actuator_health(plain, {}, {"t": t, "x": smooth})  # no actuator: unchanged
    assert plain == {"x": 1.0}


def test_every_run_reports_its_actuators(tmp_path) -> None:
    """A short PZT run: metrics.json has the voltage's health (its clip [-30, 150] V is never
    reached) and the report shows it in the actuators table. (0.3 s of free motion: a load cell
    appearing under the stack, contact_time = 0.05 s, presses 17 N at once and fails the force
    limit's pass flag; a monotone command over 0.2 s scores 1 / 0.2 s = 5 /s, the threshold.)"""
    import json

    from slidingmodes.cli import main

    d = tmp_path / "run"
    assert main(["run", "pzt-force-limit", "--set", "duration=0.3",
                 "--quiet", "--no-figures", "--out", str(d)]) == 0
    acts = json.loads((d / "metrics.json").read_text())["actuators"]
    assert list(acts) == ["u"]
    assert acts["u"]["saturation_fraction"] == 0.0
    assert acts["u"]["chattering_index"] > 0
    html = (d / "report.html").read_text()
    assert 'id="actuators"' in html and f"{acts['u']['chattering_index']:.3g} /s" in html


def test_observer_bandwidth_removes_the_mass_error_limit_cycle() -> None:
    """bilateral-1dof with the master's nominal mass 1.3 x the true one (physics notes D.6: must
    pass). The linearized sampled loop predicts the previous-sample estimate (g = inf) unstable
    at that ratio and the default observer (g = 1000 rad/s) stable; the simulation (3 s, free
    motion) shows the same: a limit cycle with the stage force at its bound, or none."""
    from slidingmodes.experiment.files import load_builtin
    from slidingmodes.linearize import analyze

    ov = {"master_mass_scale": 1.3}
    assert not analyze("bilateral-1dof", {**ov, "observer_bandwidth": math.inf}, quick=True).stable
    assert analyze("bilateral-1dof", ov, quick=True).stable
    sc = load_builtin("bilateral-1dof")
    runs = {}
    for g in (math.inf, 1000.0):
        with _no_warning():
            res = sc.run({"duration": 3.0, **ov, "observer_bandwidth": g})
        runs[g] = res.metrics["actuators"]
    assert runs[math.inf]["f_s"]["saturation_fraction"] > 0.1
    assert runs[math.inf]["f_m"]["chattering_index"] > 50.0
    assert runs[1000.0]["f_s"]["saturation_fraction"] == 0.0
    assert runs[1000.0]["f_m"]["chattering_index"] < chatter.CHATTER_LIMIT


@pytest.mark.parametrize("n", [582, 393, 2 * 131, 4 * 67, 81 * 7 + 81, 5 * 4099, 12])
def test_rfft_magnitude_is_the_dft_at_lengths_with_a_large_prime_factor(
        n: int, rng: np.random.Generator) -> None:
    """The split transform (one Cooley-Tukey step around the large prime factor) against the
    definition of the DFT summed directly (and, at lengths scipy transforms as they are, the
    plain path)."""
    x = rng.standard_normal(n)
    k = np.arange(n // 2 + 1)[:, None]
    j = np.arange(n)[None, :]
    if n <= 1000:
        want = np.abs(np.exp(-2j * math.pi * ((k * j) % n) / n) @ x)
    else:  # numpy's own FFT (a separate implementation) at the larger length
        want = np.abs(np.fft.rfft(x))
    got = chatter.rfft_magnitude(x)
    assert got.shape == want.shape
    assert_allclose(got, want, rtol=0, atol=1e-12 * float(np.max(want)))


def test_rfft_magnitude_at_a_monte_carlo_seeds_length(rng: np.random.Generator) -> None:
    """628 317 = 3^4 x 7757, the increments of a 10 pi s PZT run at 50 us: split (not
    Bluestein over the whole length), and the same spectrum as numpy's FFT to rounding; the
    frequency of a buzz at that length found as before."""
    n = 628_317
    split = chatter._split(n)
    assert split is not None and split[:2] == (81, 7757)
    x = rng.standard_normal(n)
    want = np.abs(np.fft.rfft(x))
    assert_allclose(chatter.rfft_magnitude(x), want, rtol=0, atol=1e-12 * float(np.max(want)))
    t = np.arange(n + 1) * 50e-6
    u = 0.01 * rng.standard_normal(n + 1) + np.where(np.sin(2 * math.pi * 1234.5 * t) >= 0,
                                                     1.0, -1.0)
    assert chatter.oscillation_frequency(t, u) == pytest.approx(1234.5, rel=1e-4)
