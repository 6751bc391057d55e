"""The force limit of the force-limited manifold against the reference speed (issue 13.5).

A reference at or above the Nyquist frequency pi / T of the control period is refused before
running (exit 2, naming the parameter and the limit). So is a reference faster than the force
limit can stop: the controller learns of the contact only from the force it samples, so a stack
meeting the cell at speed v just after a sample presses k_e v T before any sampled law knows, the
amplifier delays the answer by tau_a = 1 / (2 pi f_c), and the law of eq. (8) stops the motion at
best within one further sample (v T / 2 more): the limit holds only for
v < v_max = F_r / (c_e + k_e (1.5 T + tau_a)) (slidingmodes.experiment.schema_sampling). Paper
values: v_max = 13.9 mm/s, x_r_omega < 13862 rad/s with A = 1 um; any sampled controller is
bounded by F_r / (k_e (T + tau_a)) = 19.8 mm/s, so 2e4 and 4e4 rad/s (the earlier strict xfails,
peaks 20.3 and 12.8 N) cannot be held by any controller sampling every 50 us.

Below the limit the PZT run (paper Sec. II-D, F_r = 11.5 N, T = 50 us) is driven with
x_r = 20 + cos(w t) um against the load cell, which is switched on at one of three phases around
the *stack's* trough (measured in a contact-free run: the stack lags the reference, and at the
reference's trough it was still up to 0.7 um inside the cell, a force step no law can prevent),
and the peak simulated contact force is compared with F_r. Measured (`pytest
tests/test_force_limit_speed.py -s`): peaks 11.53 N at 50 rad/s, 6.9-9.2 N from 500 rad/s to
0.97 w_max = 13447 rad/s (the lagging stack swings less than x_r and often does not reach F_r).
The bound is conservative: with the refusal bypassed the limit still holds at 1.1 w_max (9.86 N)
and is lost at 1.45 w_max (15.4 N).

Three other designs lost the limit far below their v_max (the earlier strict xfails, now held):
F_r = 5 N at 1000 rad/s (5.89 N, the cell switched on inside the stack, and 5.14 N from the
reference's bias x_r'' T / 2 in the force manifold's speed; now 4.97 N), T = 20 us at 1e4 rad/s
(15.1 N: force mode entered at F_e >= F_r too late to stop a fast stack, and released while a
fast reference came back; now 7.59 N with the predicted overrun and push x_r + x_r'/G - x),
k_e = 20 N/um at 2000 rad/s (12.75 N, only the switch-on step; now 11.37 N). The law and its
derivation: slidingmodes.manifolds.force_limit and docs/limits.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError
from slidingmodes.experiment import files
from slidingmodes.experiment.files import load_builtin

F_R = 11.5
T = 5e-5
#: allowed excess of the peak contact force over F_r [N] (the force loop's overshoot)
TOLERANCE = 0.1
NYQUIST = math.pi / T


#: the approach-speed limit at the paper's values: F_r / (k_e (1.5 T + tau_a)) / A [rad/s]
TAU_A = 1.0 / (2 * math.pi * 2e4)
OMEGA_MAX = F_R / (1e7 * (1.5 * T + TAU_A)) / 1e-6
#: where the load cell appears: a fraction of a reference period after the stack's trough
PHASES = (-0.1, 0.0, 0.1)


def stack_trough(omega: float, **params: float) -> float:
    """Time of the stack's lowest position in its second period, without the load cell: the
    stack lags x_r by up to 90 degrees (the position manifold's pole C), so the reference's trough
    would switch the cell on with the stack inside it (a force step no law can prevent)."""
    sc = load_builtin("pzt-force-limit")
    per = 2 * math.pi / omega
    res = sc.run({"F_r": F_R, **params, "x_r_omega": omega, "contact_time": 1e9,
                  "duration": 2 * per})
    t, x = np.asarray(res.trajectory["t"]), np.asarray(res.trajectory["x"])
    second = t >= per
    return float(t[second][np.argmin(x[second])])


def switch_on_time(omega: float, phase: float, **params: float) -> float:
    """The stack's trough + phase periods, moved earlier (towards the reference's trough) while
    the reference there would press the cell beyond F_r: such a switch-on is refused before
    running (experiment/schema_contact.py), being a force step, not an approach."""
    p = load_builtin("pzt-force-limit").parameters({"F_r": F_R, **params, "x_r_omega": omega,
                                                    "contact_time": 1e9})
    ct = stack_trough(omega, **params) + 2 * math.pi / omega * phase
    while p.k_e * (p.x_r_offset + p.x_r_amplitude * math.cos(omega * ct) - p.x_e) > 0.999 * p.F_r:
        ct -= 2 * math.pi / omega / 400
    return ct


def peak_force(omega: float, phase: float = 0.0, **params: float) -> float:
    """Peak F_e after the load cell appears at :func:`switch_on_time`, over four periods."""
    sc = load_builtin("pzt-force-limit")
    ct = switch_on_time(omega, phase, **params)
    dur = ct + min(8 * math.pi / omega, 0.5)
    res = sc.run({"F_r": F_R, **params, "x_r_omega": omega, "contact_time": ct,
                  "duration": dur})
    t, F = np.asarray(res.trajectory["t"]), np.asarray(res.trajectory["F_e"])
    return float(F[t > ct].max())


@pytest.mark.parametrize("omega", [50.0, 500.0, 2000.0, 5000.0, 1e4, 0.97 * OMEGA_MAX])
def test_force_limit_holds_for_every_accepted_speed(omega: float) -> None:
    peaks = [peak_force(omega, ph) for ph in PHASES]
    print(f"omega = {omega:g} rad/s: peak F_e = {max(peaks):.3f} N (F_r = {F_R} N)")
    assert max(peaks) <= F_R + TOLERANCE


def test_the_speed_limit_is_where_the_simulated_limit_is_lost(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The predicted limit against the simulated onset, run here with the refusal bypassed (it
    is needed): the limit is held at 0.97 w_max (the test above) and still at 1.1 w_max (the
    bound is conservative: the law stops the stack faster than the half sample it allows for),
    and lost at 1.45 w_max."""
    assert OMEGA_MAX == pytest.approx(13862.5, rel=1e-4)
    sc = load_builtin("pzt-force-limit")
    with pytest.raises(ConfigError, match="x_r_omega"):
        sc.parameters({"x_r_omega": 1.1 * OMEGA_MAX})
    monkeypatch.setattr(files, "check_approach_speed", lambda *a, **k: None)
    held = max(peak_force(1.1 * OMEGA_MAX, ph) for ph in PHASES)
    lost = max(peak_force(1.45 * OMEGA_MAX, ph) for ph in PHASES)
    print(f"refused speeds: peak F_e = {held:.3f} N at 1.1 w_max, {lost:.3f} N at 1.45 w_max")
    assert held <= F_R + TOLERANCE  # measured 9.86 N
    assert lost > F_R + 1.0  # measured 15.4 N


@pytest.mark.parametrize("omega", [2e4, 4e4, 1.001 * OMEGA_MAX])
def test_reference_faster_than_the_limit_can_stop_is_refused(
        omega: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--set", f"x_r_omega={omega!r}", "--quiet", "--json",
               "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "'x_r_omega'" in err and "v_max" in err and f"{OMEGA_MAX:g} rad/s" in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("omega", "params"), [
    (1000.0, {"F_r": 5.0}), (1e4, {"T": 2e-5}), (2000.0, {"k_e": 2e7})])
def test_force_limit_holds_for_other_designs(omega: float, params: dict[str, float]) -> None:
    """The three designs that lost the limit far below their v_max (module docstring)."""
    peak = max(peak_force(omega, ph, **params) for ph in PHASES)
    print(f"{params}, omega = {omega:g} rad/s: peak F_e = {peak:.3f} N")
    assert peak <= params.get("F_r", F_R) + TOLERANCE


@pytest.mark.parametrize("omega", [NYQUIST, 1.0001 * NYQUIST, 1e5, 1e7])
def test_reference_at_or_above_nyquist_is_refused(omega: float, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--set", f"x_r_omega={omega!r}", "--quiet", "--json",
               "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "'x_r_omega'" in err and "Nyquist" in err and f"{NYQUIST:g}" in err, err
    assert not (tmp_path / "run").exists()


def test_just_below_nyquist_is_accepted() -> None:
    sc = load_builtin("pzt-force-limit")
    # built and checked, not run; an amplitude of 1 nm keeps the speed below v_max
    sc.parameters({"x_r_omega": 0.999 * NYQUIST, "x_r_amplitude": 1e-9})
    with pytest.raises(ConfigError, match="Nyquist"):
        sc.parameters({"x_r_omega": NYQUIST})


def test_a_zero_amplitude_reference_has_no_content() -> None:
    """A frequency above Nyquist is no aliasing when the sinusoid has no amplitude: accepted."""
    sc = load_builtin("pzt-force-limit")
    p = sc.parameters({"x_r_omega": 2 * NYQUIST, "x_r_amplitude": 0.0})
    assert p.x_r_omega == 2 * NYQUIST and p.x_r_amplitude == 0.0


def test_the_overrun_band_never_releases_the_limit_far_above_it() -> None:
    """The mode rule's overrun band: with T = 20 us at 1e4 rad/s the stack runs ahead of its
    reference while the force rises. Without the band (delta_F = 1e9 N: neither the measured
    nor the predicted overrun) force mode is entered late and released with the force far above
    F_r (peak 16.2 N); with the default 0.1 N band a fast stack is caught on the force
    manifold's prediction F_e + x' / (eta_F D_F) >= F_r + delta_F and held (peak 7.6 N)."""
    off = max(peak_force(1e4, ph, T=2e-5, delta_F=1e9) for ph in PHASES)
    on = max(peak_force(1e4, ph, T=2e-5) for ph in PHASES)
    print(f"T = 20 us, 1e4 rad/s: peak F_e {off:.2f} N without the band, {on:.2f} N with it")
    assert on < off - 5.0
