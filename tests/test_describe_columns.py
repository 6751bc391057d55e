"""``describe`` lists every trajectory column with its unit and meaning (issue 13.10): measured
signals (``x_meas``, ``q_meas_<i>``, ``v_meas_<i>``) and the channel families of multi-device and
multi-case scenarios in full. Checked against the columns of a short run's trajectory.parquet."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from slidingmodes.cli import main
from slidingmodes.experiment.files import load_builtin

SHORT = {"pzt-force-limit": "duration=0.005", "multilateral": "duration=0.01",
         "panda-plane": "duration=0.01", "fivebar-task": "duration=0.01",
         "bilateral-xy": "duration=0.01"}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_describe_lists_every_column_of_a_run(name: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    rc = main(["run", name, "--set", SHORT[name], "--no-figures", "--quiet", "--json",
               "--out", str(out)])
    capsys.readouterr()
    assert rc in (0, 3)
    columns = pq.read_schema(out / "trajectory.parquet").names
    docs = load_builtin(name).channel_docs()
    missing = [c for c in columns if c not in docs]
    assert missing == []
    vague = [c for c in columns if not docs[c][1].strip() or docs[c][1] == "(undocumented)"]
    assert vague == []
    assert any("_meas" in c for c in columns)  # measured signals are among them


def test_describe_prints_the_columns(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["describe", "pzt-force-limit"]) == 0
    text = capsys.readouterr().out
    for col in ("x_meas", "F_e_meas", "u_req", "force_mode", "sigma_F", "saturated", "fault"):
        assert f" {col} " in text, col
