"""The super-twisting law in a scenario file: ``law = { type = "super_twisting", k1, k2 }``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.control.reaching import SuperTwisting
from slidingmodes.experiment.files import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "urdf_two_link.toml"
LINEAR = 'law = { type = "linear", D = "${D}" }'


def _file(tmp_path: Path, law: str) -> Path:
    text = EXAMPLE.read_text()
    assert LINEAR in text
    p = tmp_path / "arm.toml"
    p.write_text(text.replace(LINEAR, law, 1))
    # the URDF is next to the example
    (tmp_path / "two_link_arm.urdf").write_text((EXAMPLE.parent / "two_link_arm.urdf").read_text())
    return p


def test_super_twisting_in_a_file_builds_the_law_and_runs(tmp_path: Path, capsys: Any) -> None:
    f = _file(tmp_path, 'law = { type = "super_twisting", k1 = [4.0, 5.0], k2 = 20.0 }')
    parts = load_scenario(f).build({"duration": 0.3})
    law = parts.controller.levels[0].law
    assert isinstance(law, SuperTwisting)
    np.testing.assert_allclose(law.k1, [4.0, 5.0], rtol=0, atol=0)
    np.testing.assert_allclose(np.broadcast_to(law.k2, (2,)), [20.0, 20.0], rtol=0, atol=0)
    out = tmp_path / "run"
    code = main(["run", str(f), "--set", "duration=2.0", "--no-figures", "--quiet", "--json",
                 "--out", str(out)])
    capsys.readouterr()
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert np.isfinite(metrics["rms_tip_error"])


def test_super_twisting_gains_must_be_positive(tmp_path: Path, capsys: Any) -> None:
    f = _file(tmp_path, 'law = { type = "super_twisting", k1 = -1.0, k2 = 20.0 }')
    code = main(["run", str(f), "--set", "duration=0.05", "--no-figures", "--quiet",
                 "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "k1" in err


@pytest.mark.parametrize(("given", "missing"), [("k1 = 1.0", "k2"), ("k2 = 1.0", "k1")])
def test_super_twisting_needs_both_gains(given: str, missing: str, tmp_path: Path,
                                         capsys: Any) -> None:
    f = _file(tmp_path, f'law = {{ type = "super_twisting", {given} }}')
    code = main(["describe", str(f)])
    err = capsys.readouterr().err
    assert code == 2 and missing in err
