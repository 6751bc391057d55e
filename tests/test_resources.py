"""Resources are estimated before a run (issue 13.8): a trajectory larger than half the machine's
memory, or absurd work, is refused with the estimate and the remedy (exit 2, nothing run)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError
from slidingmodes.experiment import resources
from slidingmodes.experiment.files import load_builtin
from slidingmodes.experiment.resources import check_resources, estimate


def _parts(**overrides: object):  # the built parts of the PZT run
    sc = load_builtin("pzt-force-limit")
    p = sc.parameters(overrides)
    exp = sc.experiment(p)
    from slidingmodes.experiment.build import build_experiment

    return build_experiment(exp, sc.base_dir)


def test_estimate_counts_rows_channels_and_steps() -> None:
    T, duration, substeps = 5e-5, 0.01, 4
    est = estimate(_parts(T=T, duration=duration, substeps=substeps))
    n_ctrl = math.floor(duration / T + 1e-9)
    assert est.rows == n_ctrl and est.substeps == substeps and est.steps == n_ctrl * substeps
    # the channels of a short real run: the estimate counts at least those recorded
    sc = load_builtin("pzt-force-limit")
    res = sc.run({"T": T, "duration": duration, "substeps": substeps})
    assert len(list(res.trajectory)) - 1 <= est.channels <= 2 * len(list(res.trajectory))
    assert est.memory == est.rows * est.channels * 8 * resources.COPIES


def test_integration_recording_multiplies_rows() -> None:
    parts = _parts(duration=0.01, substeps=4)
    assert estimate(parts, "integration").rows == 4 * estimate(parts).rows + 1


def test_memory_limit_refuses_with_the_estimate_and_remedy() -> None:
    parts = _parts(duration=0.01)
    est = estimate(parts)
    check_resources(parts, memory_limit=est.memory)  # at the limit: allowed
    with pytest.raises(ConfigError, match=r"would need about .* shorten 'duration'"):
        check_resources(parts, memory_limit=est.memory - 1)


@pytest.mark.parametrize("sets, expected", [
    (["duration=5e4", "substeps=1"], "the trajectory would need about"),  # ~1e9 rows
    (["substeps=1000000"], "1000000 integration steps per control period"),
    (["duration=1e7"], "integration steps (more than"),
    (["duration=1e308"], "the run needs 1e+301 integration steps"),  # was an OverflowError
])
def test_cli_refuses_before_running(sets: list[str], expected: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "--quiet", "--json", "--out", str(tmp_path / "r")]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expected in err and "pzt-force-limit" in err, err
    assert not (tmp_path / "r").exists()


def test_machine_memory_is_known() -> None:
    assert resources.machine_memory() > 100e6


@pytest.mark.parametrize("name, sets, expected", [
    # the studies' own runs (each of boundary-layer's records every integration substep)
    ("boundary-layer", ["duration=1e4"], "boundary-layer (law 'relay', T = 0.0001 s): timing: "
                                         "the trajectory would need about"),
    ("boundary-layer", ["duration=1e9"], "integration steps (more than"),
    ("bilateral-delay", ["duration=1e7"], "bilateral-delay (delay = 0 s): timing: the run needs"),
])
def test_a_study_refuses_a_run_beyond_the_limits_before_running(
        name: str, sets: list[str], expected: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Before, these allocated until a MemoryError (an internal error, exit 1)."""
    args = ["run", name, "--quiet", "--json", "--no-figures", "--out", str(tmp_path / "r")]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expected in err and "internal error" not in err, err
    assert not (tmp_path / "r").exists()
