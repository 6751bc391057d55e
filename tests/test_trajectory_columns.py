"""Every trajectory column is documented (issue 13.10): unit and meaning in the Parquet metadata,
measured vector signals (``q_meas_<i>``, ``v_meas_<i>``) included."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from slidingmodes.cli import main

SHORT = {"panda-plane": "duration=0.02", "fivebar-task": "duration=0.02",
         "pzt-force-limit": "duration=0.01", "bilateral-1dof": "duration=0.02"}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_every_column_has_a_unit_and_a_meaning(name: str, tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / name
    code = main(["run", name, "--set", SHORT[name], "--no-figures", "--quiet", "--json",
                 "--out", str(out)])
    capsys.readouterr()
    assert code == 0
    schema = pq.read_schema(out / "trajectory.parquet")
    specs = json.loads(schema.metadata[b"slidingmodes.specs"])
    undocumented = [c for c in schema.names
                    if c not in specs or specs[c][0] is None or not specs[c][1].strip()]
    assert undocumented == []
    measured = [c for c in schema.names if "_meas" in c]
    assert measured, "the run records what the controller saw"
    for c in measured:
        assert specs[c][1].startswith("measured "), (c, specs[c])
    if name.startswith("panda"):
        assert specs["q_meas_3"][0] == "rad" and "joint position 3" in specs["q_meas_3"][1]
