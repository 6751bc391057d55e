"""The golden record (issue 8): the built-ins' full default metrics recorded before the redesign
must not change (1e-9 relative, flags equal). The quick scenarios run here; all of them, the long
bilateral worlds included, with ``python tests/golden/check_golden.py``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from slidingmodes.cli import main

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from check_golden import differences, load

#: the scenarios whose full default run takes seconds (the others: tests/golden/check_golden.py)
QUICK = ("pzt-force-limit", "panda-plane", "panda-contact")


def test_golden_record_covers_every_builtin(capsys) -> None:
    golden = load()
    capsys.readouterr()
    assert main(["list"]) == 0
    names = {line.split()[0] for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert len(names) >= 9
    recorded = {entry["argv"][0] for entry in golden.values()}
    assert names <= recorded
    assert "panda-contact-mujoco" in golden  # the MuJoCo backend too


@pytest.mark.parametrize("tag", QUICK)
def test_full_default_run_matches_the_golden_record(tag: str, tmp_path: Path, capsys) -> None:
    entry = load()[tag]
    code = main(["run", *entry["argv"], "--json", "--no-figures", "--quiet",
                 "--out", str(tmp_path / tag)])
    capsys.readouterr()
    assert code == 0
    got = json.loads((tmp_path / tag / "metrics.json").read_text())
    assert differences(entry["metrics"], got) == []


def test_the_comparison_can_fail() -> None:
    want = {"rms": 1.0, "n": 4, "ok": True, "nested": {"x": 2.0}}
    assert differences(want, dict(want)) == []
    assert differences(want, {**want, "rms": 1.0 + 2e-9}) != []
    assert differences(want, {**want, "n": 5}) != []
    assert differences(want, {**want, "ok": False}) != []
    assert differences(want, {**want, "nested": {"x": 2.1}}) != []
    assert differences(want, {k: v for k, v in want.items() if k != "n"}) == ["n: missing"]
    listed = {"f": [1.0, 2.0], "s": ["a"]}  # lists element by element, floats to 1e-9
    assert differences(listed, {"f": [1.0 + 1e-15, 2.0], "s": ["a"]}) == []
    assert differences(listed, {"f": [1.0 + 2e-9, 2.0], "s": ["a"]}) != []
    assert differences(listed, {"f": [1.0], "s": ["a"]}) != []
    assert differences(listed, {"f": [1.0, 2.0], "s": ["b"]}) != []
