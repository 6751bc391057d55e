"""The command line: list, describe, run, and its errors (exit status 2, no traceback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from slidingmodes.cli import main, parse_value
from slidingmodes.core.trajectory import Trajectory
from slidingmodes.experiment.files import builtin_names, load_builtin


def call(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_one_line_per_scenario(capsys):
    code, out, _ = call(capsys, "list")
    assert code == 0
    lines = out.strip().splitlines()
    names = builtin_names()
    assert len(lines) == len(names)
    for name, line in zip(names, lines):
        assert line.startswith(name)
    assert "pzt-force-limit" in names and "boundary-layer" in names


def test_describe_lists_every_parameter_with_unit(capsys):
    code, out, _ = call(capsys, "describe", "pzt-force-limit")
    assert code == 0
    sc = load_builtin("pzt-force-limit")
    for row in sc.describe():
        assert row["name"] in out
        assert row["unit"], f"parameter {row['name']} has no unit"
    for ch in ("x_ref", "F_e", "force_mode"):
        assert ch in out


def test_every_scenario_documents_units():
    for name in builtin_names():
        for row in load_builtin(name).describe():
            assert row["unit"], f"{name}.{row['name']} has no unit"
            assert row["description"], f"{name}.{row['name']} has no meaning"


def test_run_json_prints_only_the_metrics(capsys, tmp_path):
    out_dir = tmp_path / "run"
    code, out, _ = call(capsys, "run", "--set", "duration=1.0", "--out", str(out_dir), "--json",
                        "--quiet")
    assert code == 0
    metrics = json.loads(out)  # the whole stdout is one JSON object
    assert out.strip().count("\n") == 0
    assert metrics == json.loads((out_dir / "metrics.json").read_text())
    tr = Trajectory.from_parquet(out_dir / "trajectory.parquet")
    for ch in ("t", "x", "x_ref", "F_e", "force_mode", "u"):
        assert ch in tr
    assert tr.specs["x"].unit == "m" and tr.specs["F_e"].unit == "N"
    assert list(out_dir.glob("*.png"))
    run_info = json.loads((out_dir / "run.json").read_text())
    assert run_info["params"]["duration"] == 1.0
    assert run_info["param_units"]["F_r"] == "N"


def test_run_table_output(capsys, tmp_path):
    code, out, _ = call(capsys, "run", "pzt-force-limit", "--set", "duration=0.5", "--out",
                        str(tmp_path / "r"), "--quiet", "--no-figures")
    assert code == 0
    assert "rms_error_free" in out and "run folder" in out


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["run", "pzt-force-limt"], "pzt-force-limit"),
        (["describe", "boundary-layr"], "boundary-layer"),
        (["run", "--set", "F_rr=3"], "F_r"),
        (["run", "--set", "T=0"], "'T'"),
        (["run", "--set", "T=-1e-5"], "'T'"),
        (["run", "--set", "D=50000"], "D*T < 2"),
        (["run", "--set", "k_e=-5"], "k_e"),
        (["run", "--set", "F_r=abc"], "F_r"),
        (["run", "boundary-layer", "--set", "ft_delta=1.0"], "1/2 <= delta < 1"),
        (["run", "boundary-layer", "--set", "laws=deadbeet"], "deadbeat"),
        (["run", "--set", "duration"], "PARAM=VALUE"),
    ],
)
def test_bad_input_exit_2_with_clear_message(capsys, tmp_path, argv, expect):
    extra = ["--out", str(tmp_path / "never")] if argv[0] == "run" else []
    code, out, err = call(capsys, *argv, *extra)
    assert code == 2
    assert expect in err
    assert "Traceback" not in err and "Traceback" not in out
    assert not (tmp_path / "never").exists()  # nothing ran


def test_unknown_name_lists_nearest_first(capsys):
    code, _, err = call(capsys, "run", "pzt-forcelimit")
    assert code == 2
    listing = err.split("valid scenarios:")[1]
    assert listing.strip().startswith("pzt-force-limit")
    code, _, err = call(capsys, "run", "--set", "eta=1")
    assert code == 2
    listing = err.split(":", 2)[-1]
    assert listing.strip().startswith("eta_F")


def test_parse_value():
    assert parse_value("22.5") == 22.5
    assert parse_value("true") is True
    assert parse_value("1e-4,2e-4") == [1e-4, 2e-4]
    assert parse_value("relay,deadbeat") == ["relay", "deadbeat"]
    assert parse_value("[1, 2]") == [1, 2]
    assert parse_value("abc") == "abc"


def test_module_entry_point_and_console_script():
    r = subprocess.run([sys.executable, "-m", "slidingmodes", "list"], capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 0 and "pzt-force-limit" in r.stdout
    exe = Path(sys.executable).parent / "slidingmodes"
    if exe.exists():
        r = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=120,
                           check=False)
        assert r.returncode == 0 and "0.1" in r.stdout


def test_an_unknown_parameter_lists_the_valid_ones_nearest_first(capsys) -> None:
    rc = main(["run", "--set", "Dx=1", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "unknown parameter of 'pzt-force-limit' 'Dx'; valid parameters of " \
           "'pzt-force-limit': D, " in err, err
