"""The force limit of the force-limited manifold against the reference speed (issue 13.5).

A reference at or above the Nyquist frequency pi / T of the control period is refused before
running (exit 2, naming the parameter and the limit). Below it, the PZT run (paper Sec. II-D,
F_r = 11.5 N, T = 50 us) is driven with x_r = 20 + cos(w t) um against the load cell from the
reference's trough on, and the peak contact force is compared with F_r.

Measured (this file's runs): the limit holds within :data:`TOLERANCE` up to w = 1e4 rad/s
(peak 11.531 N at 50 rad/s; 9.2, 7.3, 7.4, 9.1 N at 500, 2000, 5000, 1e4 rad/s, where the stack
lags the reference and presses less). It does NOT hold at 2e4 rad/s (peak 20.3 N) and 4e4 rad/s
(12.8 N), a third and two thirds of the Nyquist frequency 62832 rad/s: the reference is then near
the stack's resonance on the cell (sqrt((k + k_e) / m) = 21.6 krad/s), where the sampled law
(D = 2500 1/s, six samples per reference period) cannot stop the motion within a sample. Those
cases are strict xfails: the gap is recorded, not hidden.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError
from slidingmodes.experiment.files import load_builtin

F_R = 11.5
T = 5e-5
#: allowed excess of the peak contact force over F_r [N] (the force loop's overshoot)
TOLERANCE = 0.1
NYQUIST = math.pi / T


def peak_force(omega: float) -> float:
    """Peak F_e after contact begins at the reference's trough t = pi / w, over four periods."""
    sc = load_builtin("pzt-force-limit")
    ct = math.pi / omega
    dur = ct + min(8 * math.pi / omega, 0.5)
    res = sc.run({"x_r_omega": omega, "contact_time": ct, "duration": dur, "F_r": F_R})
    t, F = np.asarray(res.trajectory["t"]), np.asarray(res.trajectory["F_e"])
    return float(F[t > ct].max())


@pytest.mark.parametrize("omega", [50.0, 500.0, 2000.0, 5000.0, 1e4])
def test_force_limit_holds_for_reference_speeds_up_to_1e4(omega: float) -> None:
    peak = peak_force(omega)
    print(f"omega = {omega:g} rad/s: peak F_e = {peak:.3f} N (F_r = {F_R} N)")
    assert peak <= F_R + TOLERANCE


@pytest.mark.xfail(strict=True, reason="near the stack's resonance on the load cell the sampled "
                   "law cannot hold the force limit (module docstring)")
@pytest.mark.parametrize("omega", [2e4, 4e4])
def test_force_limit_near_resonance_is_a_known_gap(omega: float) -> None:
    assert peak_force(omega) <= F_R + TOLERANCE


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
    sc.parameters({"x_r_omega": 0.999 * NYQUIST})  # built and checked, not run
    with pytest.raises(ConfigError, match="Nyquist"):
        sc.parameters({"x_r_omega": NYQUIST})


def test_a_zero_amplitude_reference_has_no_content() -> None:
    sc = load_builtin("pzt-force-limit")
    sc.parameters({"x_r_omega": 2 * NYQUIST, "x_r_amplitude": 0.0})
