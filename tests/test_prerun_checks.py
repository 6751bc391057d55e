"""Everything checkable before a run is checked before it (issue 13.6): each mistake below, made
in a scenario file, exits 2 at once (nothing simulated, no run folder) with a message naming the
field (or the file and the parser's reason) -- never an internal error."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from slidingmodes.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def pzt(tmp_path_factory: pytest.TempPathFactory) -> str:
    out = tmp_path_factory.mktemp("export") / "pzt.toml"
    assert main(["export", "pzt-force-limit", "--out", str(out)]) == 0
    return out.read_text()


def _refused(path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
             *expected: str) -> str:
    capsys.readouterr()
    rc = main(["run", str(path), "--quiet", "--json", "--no-figures", "--set", "duration=0.01",
               "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "internal error" not in err and "Traceback" not in err, err
    for e in expected:
        assert e in err, err
    assert not (tmp_path / "run").exists()
    return err


def _sub(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


LEVEL = '[[levels]]\nname = "x"'
OBJ_REF = ('reference = { type = "sinusoid", offset = "${x_r_offset}", amplitude = '
           '"${x_r_amplitude}", omega = "${x_r_omega}" }')
FAULTS = 'faults = "${[[fault_start, fault_start + fault_duration]] if fault_start >= 0 else []}"'

PZT_CASES = {
    "unknown metric channel": (lambda t: t + '\n[[metrics]]\nname = "m"\nchannels = ["nope"]\n',
                               ["metrics[0].channels", "nope"]),
    "metric window after the run": (
        lambda t: t + '\n[[metrics]]\nname = "m"\nchannels = ["x"]\nt_from = 100.0\n',
        ["metrics[0]", "t_from"]),
    "reversed metric window": (
        lambda t: t + '\n[[metrics]]\nname = "m"\nchannels = ["x"]\nt_from = 2.0\nt_to = 1.0\n',
        ["metrics[0]", "t_to"]),
    "duplicate level names": (lambda t: t + "\n" + t[t.index(LEVEL):t.index("[preset_options]")],
                              ["levels", "'x'"]),
    "command_names of the wrong size": (lambda t: _sub(t, 'command_names = ["u"]',
                                                       'command_names = ["u", "w"]'),
                                        ["command_names"]),
    "summed reference dimensions": (lambda t: _sub(t, OBJ_REF,
        'reference = { type = "sum", parts = [{ type = "constant", value = [1.0, 2.0] }, '
        '{ type = "constant", value = 2e-5 }] }'), ["reference"]),
    "empty sum": (lambda t: _sub(t, OBJ_REF, 'reference = { type = "sum", parts = [] }'),
                  ["parts"]),
    "negative seed": (lambda t: _sub(t, 'seed = "${seed}"', "seed = -3"), ["seed"]),
    "negative seed parameter": (lambda t: _sub(t, 'seed = { default = 0,', 'seed = { default = -1,'),
                                ["seed"]),
    "reversed fault interval": (lambda t: _sub(t, FAULTS, "faults = [[2.0, 1.0]]"),
                                ["faults"]),
    "infinite fault interval": (lambda t: _sub(t, FAULTS, "faults = [[1.0, inf]]"), ["faults"]),
    "NaN fault interval": (lambda t: _sub(t, FAULTS, "faults = [[nan, 1.0]]"), ["faults"]),
    "NaN initial state": (lambda t: _sub(t, 'x0 = "${x_r_offset + x_r_amplitude}"', "x0 = nan"),
                          ["x0"]),
    "infinite initial state": (lambda t: _sub(t, 'x0 = "${x_r_offset + x_r_amplitude}"',
                                              "x0 = inf"), ["x0"]),
    "boolean for a number": (lambda t: _sub(t, 'G = "${C}"', "G = true"), ["G", "boolean"]),
}


@pytest.mark.parametrize("case", sorted(PZT_CASES))
def test_pzt_file_mistakes_are_refused(case: str, pzt: str, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    mutate, expected = PZT_CASES[case]
    path = tmp_path / "bad.toml"
    path.write_text(mutate(pzt))
    _refused(path, tmp_path, capsys, "bad.toml", *expected)


URDF_CASES = {
    "a link without inertia": (
        ('<inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0080" iyz="0" izz="0.0080"/>', ""),
        ["link2", "inertia"]),
    "a zero mass": (('<mass value="1.0"/>', '<mass value="0"/>'), ["link2", "mass"]),
    "a negative mass": (('<mass value="2.0"/>', '<mass value="-2.0"/>'), ["link1", "mass"]),
    "no movable joint": (('type="revolute"', 'type="fixed"'), ["movable joint"]),
    "malformed XML": (("</robot>", "</robt>"), ["two_link_arm.urdf", "mismatched tag"]),
}


@pytest.mark.parametrize("case", sorted(URDF_CASES))
def test_urdf_mistakes_are_refused(case: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    (old, new), expected = URDF_CASES[case]
    shutil.copy(EXAMPLES / "urdf_two_link.toml", tmp_path / "arm.toml")
    urdf = (EXAMPLES / "two_link_arm.urdf").read_text()
    if case == "no movable joint":
        urdf = urdf.replace(old, new)
    else:
        urdf = _sub(urdf, old, new)
    (tmp_path / "two_link_arm.urdf").write_text(urdf)
    _refused(tmp_path / "arm.toml", tmp_path, capsys, *expected)


def test_a_boolean_for_a_number_names_the_field_and_the_fix(
        pzt: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13: 'plant.mass = true: a number is expected, not a boolean; write mass = 0.05'
    (not 'plant = a table: Value error, ...')."""
    text = pzt
    capsys.readouterr()
    f = tmp_path / "b.toml"
    f.write_text(_sub(text, 'mass = "${mass}"', "mass = true"))
    assert main(["describe", str(f)]) == 2
    err = capsys.readouterr().err
    assert "plant.mass = true: a number is expected, not a boolean; write mass = 0.05 [kg]" in err
    assert "a table" not in err and "Value error" not in err, err
    f.write_text(_sub(text, 'G = "${C}"', "G = [true]"))
    assert main(["describe", str(f)]) == 2
    err = capsys.readouterr().err
    assert "levels[0].objectives[0].G = [true]: a number is expected, not a boolean" in err, err


def test_a_load_cell_appearing_inside_the_stack_is_refused(tmp_path, capsys) -> None:
    """contact_time = 1 s: x_r(1) = 20 + cos(0.5) um = 20.88 um, 1.58 um past the cell at
    x_e = 19.3 um, so the force would jump to k_e (x_r - x_e) = 15.8 N > F_r = 11.5 N in one
    step: refused, naming the parameter and a time at which the reference is clear (before,
    the run failed its force-limit flag with max F_e = 15.8 N). In contact from t = 0 (an
    initial preload) and a cell appearing after the run are run; the default (t_on = 2 pi s,
    x_r = 19 um) is clear."""
    from slidingmodes.cli import main
    from slidingmodes.experiment.files import load_builtin

    rc = main(["run", "--set", "contact_time=1", "--set", "duration=3", "--quiet", "--json",
               "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "environment[0].t_on (set by parameter 'contact_time')" in err, err
    assert "15.78 N > F_r = 11.5 N" in err and "e.g. t_on = 2.209 s" in err, err
    assert not (tmp_path / "r").exists()
    sc = load_builtin("pzt-force-limit")
    sc.parameters({"contact_time": 0.0})  # preloaded from the start: run, judged by its flags
    sc.parameters({"contact_time": 1.0, "duration": 0.5})  # appears after the run
    sc.parameters({})
