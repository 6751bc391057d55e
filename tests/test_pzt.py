"""The paper's PZT experiment (Sec. II-D, Fig. 1) against the pass criteria of physics notes C.4."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.analysis import chatter
from slidingmodes.errors import FaultWarning
from slidingmodes.experiment.files import load_builtin
from slidingmodes.plants.piezo import PiezoStack
from slidingmodes.sim.world import OneDofWorld

UM = 1e-6
NM = 1e-9


def run(**overrides):
    return load_builtin("pzt-force-limit").run(overrides)


@pytest.fixture(scope="module")
def limited():
    return run()


@pytest.fixture(scope="module")
def unlimited():
    return run(F_r=22.5)


def test_force_limit_11_5(limited):
    m = limited.metrics
    assert m["rms_error_free"] < 5 * NM
    assert m["max_error_free"] < 10 * NM
    assert m["contact_cycles"] == 2
    assert m["mode_switches"] == 4  # exactly two per contact cycle
    assert m["switches_per_cycle"] == 2
    assert m["rms_force_error_limited"] < 1e-3
    assert m["force_overshoot"] < 5e-3
    assert abs(m["max_giveway"] - 0.55 * UM) <= 0.01 * UM
    assert m["rms_error_position_contact"] < 10 * NM
    assert m["saturated_samples"] == 0 and m["fault_samples"] == 0


def test_force_limit_trajectory_channels(limited):
    tr = limited.trajectory
    for ch in ("t", "x", "x_ref", "F_e", "force_mode", "u"):
        assert ch in tr, ch
    # the force settles at F_r while limited: the mode flag and the measured force agree
    fm = tr["force_mode"] > 0.5
    assert_allclose(tr["F_e"][fm][-100:], 11.5, atol=1e-3)
    # u stays inside the amplifier range and is finite
    assert np.all(np.isfinite(tr["u"])) and tr["u"].min() >= -30 and tr["u"].max() <= 150


def test_force_limit_22_5_never_limits(unlimited):
    m = unlimited.metrics
    assert m["samples_force_mode"] == 0
    assert abs(m["max_F_e"] - 17.0) <= 0.1  # k_e (21 - 19.3) um
    assert m["rms_error_position_contact"] < 10 * NM
    assert m["rms_error_free"] < 5 * NM


def test_force_limit_with_sensor_noise():
    m = run(position_noise=1e-9, force_noise=0.01, seed=3).metrics
    assert m["mode_switches"] == 4
    assert m["rms_force_error_limited"] < 20e-3
    assert m["force_overshoot"] < 0.1
    assert abs(m["max_giveway"] - 0.55 * UM) <= 0.01 * UM


@pytest.mark.parametrize(
    "overrides",
    [{"mass_scale": 0.7}, {"mass_scale": 1.2}, {"amplifier_bandwidth": 5e3},
     {"T": 20e-6, "D": 2500.0}, {"T": 100e-6}],
    ids=["m0.7", "m1.2", "amp5k", "T20us", "T100us"],
)
def test_robustness(overrides):
    m = run(**overrides).metrics
    assert m["rms_error_free"] < 5 * NM
    assert m["mode_switches"] == 4
    assert m["rms_force_error_limited"] < 1e-3
    assert abs(m["max_giveway"] - 0.55 * UM) <= 0.01 * UM
    assert m["rms_error_position_contact"] < 10 * NM


@pytest.mark.parametrize("overrides", [{"k_e": 30e6, "x_e": 21e-6 - 17.0 / 30e6},
                                       {"stiffness_feedforward": False}],
                         ids=["k_e=30N/um", "no-feedforward"])
def test_known_failures_at_50us(overrides):
    """Physics notes C.3: eta_F D_F k_e T > 0.5, or no stiffness feedforward at 50 us, chatter."""
    m = run(duration=15.0, **overrides).metrics
    assert m["mode_switches"] > 20 or m["max_F_e"] > 20.0


def test_sensor_fault_holds_command_and_recovers():
    with pytest.warns(FaultWarning, match="holding the last valid command"):
        r = run(duration=2.0, fault_start=1.0, fault_duration=0.005)
    tr = r.trajectory
    assert r.metrics["fault_samples"] == 100  # 5 ms at 50 us
    assert np.all(np.isfinite(tr["u"]))
    f = tr["fault"] > 0
    held = tr["u"][f]
    assert np.all(held == held[0])  # the last valid command, held
    late = tr["t"] > 1.1
    assert np.max(np.abs(tr["x"][late] - tr["x_ref"][late])) < 10 * NM


def test_bouc_wen_loop_width():
    """Open loop, slow 0 -> 150 -> 0 V: the hysteresis loop is 6.7 um wide (11 % of the stroke)
    on the full range and 2.6 um on 0-60 V (physics notes C.1)."""

    def width(vmax: float) -> float:
        pz = PiezoStack(x0=0.0)
        w = OneDofWorld(pz)
        y = np.array([0.0, 0.0, 0.0, 0.0])
        T, n = 1e-3, 2000
        xs_up, xs_down = [], []
        for k in range(2 * n):
            u = vmax * (k / n if k < n else 2 - k / n)
            y = w.integrate(y, k * T, np.array([u]), 1e-5, 100)
            (xs_up if k < n else xs_down).append((u, y[0]))
        up = np.array(xs_up)
        down = np.array(xs_down)[::-1]
        grid = np.linspace(0.05 * vmax, 0.95 * vmax, 200)
        return float(np.max(np.interp(grid, down[:, 0], down[:, 1]) -
                            np.interp(grid, up[:, 0], up[:, 1])))

    assert abs(width(150.0) - 6.7e-6) < 0.3e-6
    assert abs(width(60.0) - 2.6e-6) < 0.2e-6


# ---- pass flags (issue 10): what a bench engineer checks, and a failed run that says why ----
def test_a_chattering_stiff_cell_fails_its_pass_flags(tmp_path, capsys) -> None:
    """k_e = 30 N/um at T = 50 us (physics notes C.4 item 5: expected to fail, chattering): the
    run exits 3 naming the flags and the measured values; the force limit's flag sees the true
    peak force (measured 51 N vs F_r = 11.5 N), the shared flag the chattering (6523 /s)."""
    import json

    from slidingmodes.cli import main

    d = tmp_path / "run"
    rc = main(["run", "pzt-force-limit", "--force", "--set", "k_e=3e7", "--set", "contact_time=0",
               "--set", "duration=0.5", "--quiet", "--no-figures", "--json", "--out", str(d)])
    out, err = capsys.readouterr()
    assert rc == 3, err
    assert "pass flags not met" in err and "force limit held" in err and "no chattering" in err
    m = json.loads(out)
    assert m["status"] == "failed"
    flags = m["pass"]
    assert flags["force limit held (max F_e <= F_r + 0.1 N)"] is False
    assert flags["no chattering (chattering index < 5 /s, every actuator)"] is False
    assert m["max_F_e"] > 20.0  # independent of the flag: the true force far above F_r
    assert m["actuators"]["u"]["chattering_index"] > 100.0
    assert json.loads((d / "run.json").read_text())["status"] == "failed"


def test_a_short_smooth_run_is_not_failed_by_the_chattering_index_alone() -> None:
    """A 0.2 s run of free motion: one smooth stroke of the voltage scores 1 / 0.2 s = 5 /s, the
    shared threshold; the health shows it, but a run shorter than 0.4 s
    (chatter.SHORTEST_CHATTER_RUN) gets the at-the-bound flag instead of the index's, which it
    passes, and is not failed."""
    from slidingmodes.analysis.health import run_failure
    from slidingmodes.experiment.files import load_builtin

    res = load_builtin("pzt-force-limit").run({"duration": 0.2})
    flags = res.metrics["pass"]
    assert res.metrics["actuators"]["u"]["chattering_index"] == pytest.approx(5.0, rel=1e-2)
    assert chatter.NO_CHATTER_FLAG not in flags and flags[chatter.BOUND_CHATTER_FLAG], flags
    assert flags and all(flags.values()), flags
    assert res.extra.get("failure") is None and run_failure(res) is None


def test_a_short_run_chattering_at_the_clip_is_a_failed_run(tmp_path, capsys) -> None:
    """D T = 2 (refused by the pre-run check, forced): the voltage bangs between its clips at
    about 4.5 kHz. A 0.05 s run is too short for the chattering index's flag, but the
    at-the-bound flag fails it: exit 3 (before, it passed: every flag of the run held)."""
    from slidingmodes.cli import main

    out = tmp_path / "run"
    rc = main(["run", "--force", "--set", "D=39999", "--set", "duration=0.05", "--quiet",
               "--json", "--no-figures", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "no chattering at the bound" in err, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["pass"][chatter.BOUND_CHATTER_FLAG] is False
    assert m["actuators"]["u"]["saturation_fraction"] > 0.3  # measured 0.58, at 4470 Hz
    assert m["actuators"]["u"]["oscillation_frequency"] > 1000.0


def test_pass_flags_of_a_limited_and_an_unlimited_run() -> None:
    """The flags from the metrics of C.4: both contact cycles limited with 2 switches each; a
    run that never reaches the limit has the 'never limited' flag instead (synthetic metrics,
    so the thresholds are checked without a 10 pi s run; the default run is in the golden
    record and README)."""
    import numpy as np

    from slidingmodes.scenarios.pzt_force_limit.preset import failure, pass_flags

    t = np.linspace(0.0, 10.0, 2001)
    ch = {"t": t, "u": 50.0 + 0.5 * np.sin(0.5 * t), "u_req": 50.0 + 0.5 * np.sin(0.5 * t)}
    m = {"rms_error_free": 0.75e-9, "rms_error_position_contact": 3.3e-9, "max_F_e": 11.5003,
         "rms_force_error_limited": 3.4e-7, "samples_force_mode": 1000, "mode_switches": 4,
         "contact_cycles": 2}
    flags = pass_flags(m, 11.5, 0.0, ch)
    assert all(flags.values()) and len(flags) == 6, flags
    assert failure({**m, "pass": flags}) is None
    assert not pass_flags({**m, "mode_switches": 5}, 11.5, 0.0, ch)[
        "2 mode switches per contact cycle"]
    assert not pass_flags({**m, "max_F_e": 11.61}, 11.5, 0.0, ch)[
        "force limit held (max F_e <= F_r + 0.1 N)"]
    noisy = pass_flags({**m, "rms_force_error_limited": 7.8e-3}, 11.5, 0.01, ch)
    assert noisy["rms_force_error_limited < 20 mN"]
    assert not pass_flags({**m, "rms_force_error_limited": 7.8e-3}, 11.5, 0.0, ch)[
        "rms_force_error_limited < 1 mN"]
    never = pass_flags({**m, "samples_force_mode": 0, "mode_switches": 0,
                        "rms_force_error_limited": float("nan"), "max_F_e": 17.0}, 22.5, 0.0, ch)
    assert never["no mode switch (never limited)"] and "rms_force_error_limited < 1 mN" not in never
    buzz = {**ch, "u": 50.0 + 0.5 * np.sign(np.sin(2 * np.pi * 100 * t))}
    buzz["u_req"] = buzz["u"]
    bad = pass_flags(m, 11.5, 0.0, buzz)
    assert not bad["no chattering (chattering index < 5 /s, every actuator)"]
    assert "no chattering" in (failure({**m, "pass": bad}) or "")


@pytest.mark.parametrize(("seed", "mass_scale"), [
    (14, 0.9269204146476621), (39, 1.0940341434865597), (87, 1.0142832649295865)])
def test_noisy_monte_carlo_seeds_switch_twice_per_cycle(seed: int, mass_scale: float) -> None:
    """Seeds of the issue-9 Monte Carlo (1 nm / 10 mN noise, mass error) in which the force
    limit's predicted overrun, judged whatever the push, re-entered force mode right after a
    release (6 switches in 2 contact cycles: a failed run). The prediction now needs the push."""
    res = load_builtin("pzt-force-limit").run({
        "seed": seed, "mass_scale": mass_scale, "position_noise": 1e-9, "force_noise": 0.01})
    m = res.metrics
    assert m["contact_cycles"] == 2 and m["mode_switches"] == 4, m
    assert m["max_F_e"] <= 11.5 + 0.1
    assert res.extra.get("failure") is None


def test_a_short_run_is_judged_on_its_tracking_from_the_start(tmp_path):
    """A run whose free motion ends before 1 s has its tracking judged from t = 0 (it had no
    window at all from 0.5 s, so a 0.5 s run of a stack that cannot move passed). At the
    defaults the stack starts on its reference: 0.16 nm RMS over [0, 0.5) s, far inside 5 nm;
    with a 1e30 kg stack the voltage is pinned at its bound and the error grows to 31 nm."""
    from slidingmodes.cli import main

    ok = main(["run", "pzt-force-limit", "--set", "duration=0.5", "--json", "--quiet",
               "--no-figures", "--out", str(tmp_path / "ok")])
    m = json.loads((tmp_path / "ok" / "metrics.json").read_text())
    assert ok == 0 and 0 < m["rms_error_free"] < 1e-9 and m["pass"]["rms_error_free < 5 nm"]
    stuck = main(["run", "pzt-force-limit", "--set", "duration=0.5", "--set", "mass=1e30",
                  "--json", "--quiet", "--no-figures", "--out", str(tmp_path / "stuck")])
    m = json.loads((tmp_path / "stuck" / "metrics.json").read_text())
    assert stuck == 3 and m["rms_error_free"] > 5e-9 and not m["pass"]["rms_error_free < 5 nm"]
    run = json.loads((tmp_path / "stuck" / "run.json").read_text())
    assert "rms_error_free < 5 nm" in json.dumps(run) and "RMS error free = " in json.dumps(run)
