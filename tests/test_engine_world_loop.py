"""The compiled world loop of the compound worlds (engine/world_loop.py) against the Python sites'
loop (sim/link.py, the definition): every channel, its spec and the metadata, on short runs of
the built-in bilateral pair (centralized, split over a delayed lossy link) and the multilateral
dual-slave world, and the configurations it does not cover."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from same_trajectory import assert_same_trajectory
from slidingmodes.engine import simulate_sites
from slidingmodes.engine.world_loop import compile_world_loop, unsupported_reason
from slidingmodes.errors import FaultWarning, ParameterError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.bilateral import DesignRuleWarning

# The controllers' 2 x 2 / 3 x 3 level is ill-conditioned (master 0.3 kg, slave 3.95e6 kg): the
# kernel's eigen-solve and numpy's LAPACK differ by ~1e-11 of the command at the first step, and
# the loop carries that to ~1e-9 of a channel's scale over 300 steps (measured); 1e-7 leaves margin
# and is far below any physical effect (the encoder step of the slave is 5e-10 m of 1e-4 m).
RTOL = 1e-7


def _build(name: str, overrides: dict[str, object]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRuleWarning)
        built = load_builtin(name).build(overrides)
    return built.cases[0].parts if getattr(built, "cases", None) else built


def _run(parts, engine: str):
    return simulate_sites(parts.world, parts.sites, parts.sensors, parts.timing, link=parts.link,
                          seed=0, tau_init=parts.tau_init, engine=engine)


def _compare(parts) -> None:
    assert unsupported_reason(parts.world, parts.sites, parts.sensors, parts.timing,
                              link=parts.link) is None
    with warnings.catch_warnings(record=True) as wc:
        warnings.simplefilter("always")
        comp = _run(parts, "compiled")
    with warnings.catch_warnings(record=True) as wr:
        warnings.simplefilter("always")
        ref = _run(parts, "reference")
    faults = [{str(w.message) for w in ws if issubclass(w.category, FaultWarning)}
              for ws in (wc, wr)]
    assert faults[0] == faults[1]
    assert_same_trajectory(comp, ref, RTOL, lambda key, scale: RTOL * scale + 1e-300)
    return None


def test_bilateral_pair_centralized_matches_the_reference() -> None:
    _compare(_build("bilateral-1dof", {"duration": 0.2}))


def test_bilateral_pair_over_a_delayed_lossy_link_matches_the_reference() -> None:
    parts = _build("bilateral-1dof", {"duration": 0.2, "delay": 0.002, "loss": 0.2, "seed": 3})
    assert [s.name for s in parts.sites] == ["master", "slave"]
    _compare(parts)
    comp = _run(parts, "compiled")
    lost = comp["lost_master_slave"]
    assert 0.1 < float(np.mean(lost)) < 0.3  # the losses happen, on the reference's draws


def test_a_sensor_fault_holds_the_commands_and_both_sides_recover() -> None:
    """F_h reads NaN for 30 ms: the master side (split, 1 ms delay) and then the slave side,
    which gets the NaN over the link, hold their last commands and report fault 1, the same in
    both loops. The running integral of F_h advances with the last finite sample meanwhile (as
    over a lost packet), so once the sensor is back both sides leave the fault and the deviation
    from the same run without the fault decays. (Before, the integral stayed NaN for good and
    neither side ever recovered.)"""
    parts = _build("bilateral-1dof", {"duration": 0.3, "delay": 0.001})
    clean = _run(parts, "reference")
    parts.sensors = [dataclasses.replace(s, faults=((0.05, 0.08),)) if s.signal == "F_h" else s
                     for s in parts.sensors]
    _compare(parts)
    with pytest.warns(FaultWarning, match="non-finite measurement"):
        comp = _run(parts, "compiled")
    t = comp["t"]
    assert np.all(comp["master_fault"][(t > 0.052) & (t < 0.079)] == 1.0)
    assert np.all(comp["slave_fault"][(t > 0.053) & (t < 0.080)] == 1.0)
    after = t > 0.082
    assert np.all(comp["master_fault"][after] == 0.0)
    assert np.all(comp["slave_fault"][after] == 0.0)
    assert np.all(np.isfinite(comp["f_m"][after])) and np.all(np.isfinite(comp["f_s"][after]))
    dev = np.abs(np.asarray(comp["x_s"]) - np.asarray(clean["x_s"]))
    early, late = dev[(t > 0.1) & (t < 0.15)].max(), dev[(t > 0.25) & (t < 0.3)].max()
    assert late < 0.8 * early, (early, late)  # measured 3.0e-7 m -> 2.2e-7 m


def test_multilateral_dual_slave_with_noise_matches_the_reference() -> None:
    _compare(_build("multilateral", {"duration": 0.2, "topology": "dual-slave",
                                     "force_noise": 0.02}))


def test_what_the_world_loop_does_not_cover_is_named() -> None:
    parts = _build("bilateral-1dof", {"duration": 0.05, "manifold": "literal"})
    why = unsupported_reason(parts.world, parts.sites, parts.sensors, parts.timing,
                             link=parts.link)
    assert why is not None and "LiteralForceManifold" in why
    assert compile_world_loop(parts.world, parts.sites, parts.sensors, parts.timing) is None
    with pytest.raises(ParameterError, match="LiteralForceManifold"):
        _run(parts, "compiled")
    assert _run(parts, "auto")["t"].size == 50  # the Python loop runs it


def test_the_cli_runs_the_world_loop_with_engine_compiled(tmp_path, capsys) -> None:
    """``--set engine=compiled`` (bilateral-1dof's parameter) runs the compiled loop: the same
    metrics as the Python loop (engine=reference) on a short run (1e-4: a rounding difference flips an
    occasional 0.49 nm step of the slave's encoder, which moves the 14 nm RMS error by ~1e-5)."""
    import json

    from slidingmodes.cli import main

    got = {}
    for engine in ("reference", "compiled"):
        out = tmp_path / engine
        argv = ["run", "bilateral-1dof", "--set", "duration=1.1", "--set", f"engine={engine}",
                "--json", "--quiet", "--no-figures", "--out", str(out)]
        # a 1.1 s run never reaches the wall; its free-motion slave force scores the index's
        # chattering (its range there is small), so both runs fail that flag alike: exit 3
        assert main(argv) == 3
        capsys.readouterr()
        got[engine] = json.loads((out / "metrics.json").read_text())
    for key in ("rms_ex_free", "max_ex_free", "rms_eF_free", "peak_F_h"):
        np.testing.assert_allclose(got["compiled"][key], got["reference"][key], rtol=1e-4,
                                   err_msg=key)
