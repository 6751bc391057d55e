"""Scenario files (TOML): every built-in has one home (its file and its preset), exports exactly
that file, and the exported file rerun gives the golden metrics; the examples are not built-ins;
errors name the file and line, or the field path, value and expected unit."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError, ModelError, UnknownNameError
from slidingmodes.experiment.files import (
    ExperimentScenario,
    StudyScenario,
    builtin_names,
    load_builtin,
    load_scenario,
    study,
    study_file,
)
from slidingmodes.experiment.homes import BUILTIN_ROOT, home_folder

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
GOLDEN = ROOT / "tests" / "golden" / "metrics.json"
STUDIES = ("bilateral-delay", "boundary-layer")


def assert_same_metrics(a: Any, b: Any, path: str = "") -> None:
    """Equal nested metrics: floats to 1e-9 relative (NaN equals NaN, None a non-finite float
    as written to metrics.json), everything else exactly."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            assert_same_metrics(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_metrics(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and (isinstance(b, float) or b is None):
        if not math.isfinite(a):
            assert b is None or (math.isnan(a) and math.isnan(b)) or a == b, path
        else:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-300), path
    else:
        assert a == b, path


# ------------------------------------------------------------------------- one home each
def test_every_builtin_is_one_folder_with_its_file_and_preset():
    names = builtin_names()
    assert set(STUDIES) < set(names) and "pzt-force-limit" in names
    for name in names:
        folder = BUILTIN_ROOT / name.replace("-", "_")
        files = sorted(p.name for p in folder.iterdir() if p.suffix in (".toml", ".py"))
        kind = "study" if name in STUDIES else "experiment"
        assert files == sorted([f"{kind}.toml", "preset.py"]), (name, files)
        text = (folder / f"{kind}.toml").read_text()
        if kind == "experiment":  # its name and its preset are the home's
            assert f'name = "{name}"' in text and f'preset = "{name}"' in text, name
        else:
            assert f'scenario = "{name}"' in text, name
    # no second home: no packaged copies, no registries filled on import
    assert not (BUILTIN_ROOT / "files").exists()
    assert not (BUILTIN_ROOT / "registry.py").exists()


@pytest.mark.parametrize("name", builtin_names())
def test_export_writes_the_home_file(name, capsys):
    assert main(["export", name]) == 0
    kind = "study" if name in STUDIES else "experiment"
    assert capsys.readouterr().out == (home_folder(name) / f"{kind}.toml").read_text()


@pytest.mark.parametrize("name", STUDIES)
def test_study_file_holds_the_study_defaults(name):
    """The home's study.toml is the file the study's own parameter defaults give (no drift)."""
    assert (home_folder(name) / "study.toml").read_text() == study_file(study(name))


def _same(a: Any, b: Any) -> bool:
    """Equal nested values, NaN equal to NaN (compared as JSON text)."""
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


@pytest.mark.parametrize("name", builtin_names())
def test_exported_file_loads_as_the_builtin(name, tmp_path):
    """The exported file, read from elsewhere, is the same scenario: name, parameters (units,
    defaults, ranges) and, for experiments, the same validated experiment."""
    path = tmp_path / f"{name}.toml"
    assert main(["export", name, "--out", str(path)]) == 0
    builtin, from_file = load_builtin(name), load_scenario(path)
    assert type(from_file) is type(builtin)
    assert (from_file.name, from_file.summary) == (builtin.name, builtin.summary)
    assert _same(from_file.describe(), builtin.describe())
    assert builtin.source is None and from_file.source == str(path.resolve())
    if isinstance(builtin, ExperimentScenario):
        assert isinstance(from_file, ExperimentScenario)
        p = builtin.parameters({})
        assert _same(from_file.experiment(p).model_dump(), builtin.experiment(p).model_dump())
    else:
        assert isinstance(builtin, StudyScenario) and isinstance(from_file, StudyScenario)


def test_exported_file_rerun_gives_the_golden_metrics(tmp_path):
    """pzt-force-limit exported and run from the file with its defaults: the metrics recorded
    before the redesign (tests/golden/metrics.json, 1e-9 relative)."""
    entry = json.loads(GOLDEN.read_text())["pzt-force-limit"]
    assert entry["argv"] == ["pzt-force-limit"]
    path = tmp_path / "pzt.toml"
    assert main(["export", "pzt-force-limit", "--out", str(path)]) == 0
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-figures", "--json"]) == 0
    assert_same_metrics(entry["metrics"], json.loads((out / "metrics.json").read_text()))


def test_exported_study_runs_and_shows_the_layer_orders(tmp_path, capsys):
    """The exported boundary-layer study, run from its file with two laws: the deadbeat layer is
    O(T^2) and the fixed-D layer O(T) (physics notes B.1: log-log slopes 2 and 1)."""
    f = tmp_path / "b.toml"
    assert main(["export", "boundary-layer", "--out", str(f)]) == 0
    assert 'kind = "study"' in f.read_text()
    capsys.readouterr()
    assert main(["run", str(f), "--set", "laws=deadbeat,fixed_D", "--set", "T_values=1e-3,2e-3",
                 "--set", "duration=3", "--json", "--quiet", "--no-figures", "--out",
                 str(tmp_path / "r")]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["slope"]["deadbeat"] == pytest.approx(2.0, abs=0.02)
    assert m["slope"]["fixed_D"] == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("name", ["pzt-force-limit", "bilateral-delay"])
def test_a_builtin_is_copied_by_reading_its_home_again(name):
    """How a sweep worker gets the scenario: the copy is read from the home's file (its preset
    or study loaded by path), not unpickled from module state."""
    import pickle

    sc = load_builtin(name)
    copy = pickle.loads(pickle.dumps(sc))
    assert copy is not sc and type(copy) is type(sc) and copy.source is None
    assert _same(copy.describe(), sc.describe()) and copy.channel_docs() == sc.channel_docs()


def test_a_file_may_name_its_own_preset_module(tmp_path):
    """``preset = "my_preset.py"`` next to the file: loaded by path, its metrics are the run's."""
    (tmp_path / "my_preset.py").write_text(
        '"""A preset of a user: the largest contact force."""\n'
        "from slidingmodes.experiment.presets import Finished, Preset\n"
        "from slidingmodes.core.types import MetricSpec\n\n\n"
        "def finish(traj, exp, parts, options, progress):\n"
        "    return Finished(traj, {'peak': float(traj['F_e'].max())},\n"
        "                    {'peak': MetricSpec('N', 'largest contact force')})\n\n\n"
        "PRESET = Preset('mine', finish, lambda result, outdir: [])\n")
    text = (home_folder("pzt-force-limit") / "experiment.toml").read_text()
    assert 'preset = "pzt-force-limit"' in text
    path = tmp_path / "mine.toml"
    path.write_text(text.replace('preset = "pzt-force-limit"', 'preset = "my_preset.py"', 1))
    sc = load_scenario(path)
    assert sc.documentation() == "A preset of a user: the largest contact force."
    res = sc.run({"duration": 0.2, "contact_time": 0.0, "x_r_omega": 20.0})
    own = {k: v for k, v in res.metrics.items() if k != "actuators"}  # health: every run's
    assert own == {"peak": pytest.approx(float(np.max(res.trajectory["F_e"])), rel=0)}
    assert set(res.metrics["actuators"]) == {"u"}
    assert res.metrics["peak"] > 0  # the stack pressed the load cell
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('preset = "pzt-force-limit"', 'preset = "pzt-force-limt"', 1))
    with pytest.raises(ConfigError, match=r"unknown preset 'pzt-force-limt'.*pzt-force-limit"):
        load_scenario(bad)


# ------------------------------------------------------------------------------ examples
def example_files() -> list[Path]:
    return sorted(EXAMPLES.glob("*.toml"))


def test_examples_are_not_builtins():
    """examples/ holds the user's kind of file (robots by name, a URDF), no copy of a built-in
    (those are written by ``slidingmodes export NAME``)."""
    import tomllib

    homes = {(home_folder(n) / f).read_text() for n in builtin_names()
             for f in ("experiment.toml", "study.toml") if (home_folder(n) / f).is_file()}
    names = set(builtin_names())
    assert example_files(), "the examples folder has scenario files"
    for path in example_files():
        raw = tomllib.loads(path.read_text())
        assert raw.get("kind", "experiment") == "experiment" and raw.get("name") not in names
        assert path.read_text() not in homes, path.name


def _rms_after(traj: Any, channels: list[str], t_from: float) -> float:
    """RMS of the vector of ``channels`` over t >= t_from, computed here from the trajectory."""
    w = traj["t"] >= t_from
    e = np.column_stack([traj[c][w] for c in channels])
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def test_urdf_example_tracks_its_tip_path():
    res = load_scenario(EXAMPLES / "urdf_two_link.toml").run({"duration": 1.5})
    m, tr = res.metrics, res.trajectory
    assert m["rms_tip_error"] == pytest.approx(_rms_after(tr, ["e_tip_0", "e_tip_1"], 1.0),
                                               rel=1e-12)
    assert m["rms_tip_error"] < 1e-4  # 0.1 mm on a path of centimetres
    assert int(np.count_nonzero(tr["fault"])) == 0


# ---------------------------------------------------------------------------- bad input
PZT = home_folder("pzt-force-limit") / "experiment.toml"


def variant(tmp_path: Path, old: str, new: str) -> Path:
    text = PZT.read_text()
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_toml_syntax_error_names_file_and_line(tmp_path):
    p = variant(tmp_path, 'type = "piezo"', 'type = "piezo')
    with pytest.raises(ConfigError, match=r"bad\.toml.*line \d+"):
        load_scenario(p)


def test_unknown_key_rejected_with_its_path(tmp_path):
    p = variant(tmp_path, 'type = "piezo"', 'type = "piezo"\nstrok = 1e-5')
    with pytest.raises(ConfigError, match=r"plant\.strok: unknown key"):
        load_scenario(p)


def test_wrong_value_names_path_given_and_unit(tmp_path):
    p = variant(tmp_path, 'x_e = "${x_e}"', 'x_e = "left"')
    with pytest.raises(ConfigError, match=r"environment\[0\]\.x_e = \"left\".*\[m\]"):
        load_scenario(p)
    p = variant(tmp_path, 'G = "${C}"', "G = -5.0")
    with pytest.raises(ConfigError, match=r"levels\[0\]\.objectives\[0\]\.G = -5\.0.*\[1/s\]"):
        load_scenario(p)


def test_parameter_errors(tmp_path):
    p = variant(tmp_path, 'F_r = { default = 11.5, unit = "N", gt = 0,',
                'F_r = { default = 11.5, units = "N", gt = 0,')
    with pytest.raises(ConfigError, match="unknown keys"):
        load_scenario(p)
    sc = load_scenario(PZT)
    with pytest.raises(UnknownNameError, match="F_r"):
        sc.parameters({"F_rr": 1.0})
    with pytest.raises(ValueError, match="F_r"):
        sc.parameters({"F_r": -1.0})
    p = variant(tmp_path, 'G = "${C}"', 'G = "${CC}"')
    with pytest.raises(ConfigError, match="unknown name 'CC'"):
        load_scenario(p)


def test_missing_urdf_and_unknown_robot(tmp_path):
    src = (EXAMPLES / "urdf_two_link.toml").read_text()
    p = tmp_path / "u.toml"
    p.write_text(src)  # the URDF is not next to it
    with pytest.raises((ConfigError, ModelError), match="URDF file not found"):
        load_scenario(p)
    src = (EXAMPLES / "ur5_pose_tracking.toml").read_text().replace('name = "ur5"',
                                                                     'name = "ur55"')
    p.write_text(src)
    with pytest.raises((ConfigError, UnknownNameError), match="ur5"):
        load_scenario(p)


def test_cli_reports_file_errors_without_traceback(capsys, tmp_path):
    p = variant(tmp_path, 'type = "piezo"', 'type = "piezo"\nstrok = 1e-5')
    code = main(["run", str(p), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err
    assert code == 2 and "plant.strok" in err and "Traceback" not in err
    assert not (tmp_path / "never").exists()
    code = main(["run", str(tmp_path / "nope.toml")])
    assert code == 2 and "not found" in capsys.readouterr().err


def test_expressions_are_safe_and_complete():
    from slidingmodes.experiment.expressions import evaluate, substitute

    names = {"a": 2.0, "g": math.nan, "xs": [1, 2, 3]}
    assert evaluate("2 * a + sin(0) - abs(-1)", names) == 3.0
    assert evaluate("isnan(g) and a > 1", names) is True
    assert evaluate("3 in xs and not 5 in xs", names) is True
    assert evaluate("xs[1] if a == 2 else 0", names) == 2
    assert substitute({"v": "${a}", "s": "run-${a}", "l": ["${xs[0]}"]}, names) == \
        {"v": 2.0, "s": "run-2.0", "l": [1]}
    for bad in ("__import__('os')", "a.real", "open('x')", "(lambda: 1)()"):
        with pytest.raises(ConfigError):
            evaluate(bad, names)
    with pytest.raises(ConfigError, match="unknown name 'b'"):
        evaluate("b + 1", names)


def test_controller_engine_key_compiled_matches_reference(tmp_path):
    """controller.engine chooses the compiled or the Python step; both give the same run of the
    UR5 example, whose posture loses all six directions to the 6-D tool task (6 joints)."""
    src = (EXAMPLES / "ur5_pose_tracking.toml").read_text()
    runs = {}
    for engine in ("reference", "compiled"):
        p = tmp_path / f"{engine}.toml"
        p.write_text(src.replace("[controller]\n", f'[controller]\nengine = "{engine}"\n', 1))
        runs[engine] = load_scenario(p).run({"duration": 1.5})
    ref = runs["reference"]
    def leaves(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
        return out

    got = leaves(runs["compiled"].metrics)
    for k, v in leaves(ref.metrics).items():
        assert got[k] == pytest.approx(v, rel=1e-7, abs=1e-12), k
    assert ref.metrics["posture_rank_loss"] == 6
    tool = ["e_tool_0", "e_tool_1", "e_tool_2"]
    assert ref.metrics["rms_tool_error"] == pytest.approx(_rms_after(ref.trajectory, tool, 1.0),
                                                          rel=1e-12)
    assert ref.metrics["rms_tool_error"] < 1e-4  # the square's side is 0.1 m
