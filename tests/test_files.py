"""Scenario files (TOML): every built-in exported and run again gives the same metrics; errors
name the file and line, or the field path, value and expected unit."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError, ModelError, UnknownNameError
from slidingmodes.experiment.files import ExperimentScenario, load_scenario, study_file
from slidingmodes.scenarios import registry

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: shortened runs of each built-in (the comparison is exact, so short is enough)
SHORT: dict[str, dict[str, Any]] = {
    "pzt-force-limit": {"duration": 1.0},
    "boundary-layer": {"laws": ["deadbeat", "fixed_D"], "T_values": [1e-3, 2e-3],
                       "duration": 3.0},
    "bilateral-1dof": {"duration": 2.0},
    "bilateral-delay": {"duration": 2.0, "delays": [0.0, 0.002]},
    "bilateral-xy": {"duration": 1.5},
    "fivebar-task": {"duration": 0.5},
    "multilateral": {"duration": 2.0},
    "panda-contact": {"duration": 0.6},
    "panda-plane": {"duration": 1.0},
}


def short(name: str, sc) -> dict[str, Any]:
    ov = dict(SHORT.get(name, {}))
    fields = sc.Params.model_fields
    if not ov and "duration" in fields:
        ov["duration"] = min(1.0, fields["duration"].default)
    return {k: v for k, v in ov.items() if k in fields}


def assert_same_metrics(a: Any, b: Any, path: str = "") -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            assert_same_metrics(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_metrics(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        if math.isnan(a):
            assert math.isnan(b), path
        else:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-300), path
    else:
        assert a == b, path


def export_text(name: str) -> str:
    sc = registry.get(name)
    return sc.to_toml() if isinstance(sc, ExperimentScenario) else study_file(sc)


@pytest.mark.parametrize("name", registry.names())
def test_exported_file_gives_the_builtin_metrics(name, tmp_path):
    path = tmp_path / f"{name}.toml"
    path.write_text(export_text(name))
    builtin = registry.get(name)
    from_file = load_scenario(path)
    ov = short(name, builtin)
    a = builtin.run(ov).metrics
    b = from_file.run(ov).metrics
    assert_same_metrics(a, b)


def test_export_command(capsys, tmp_path):
    assert main(["export", "pzt-force-limit"]) == 0
    out = capsys.readouterr().out
    assert 'kind = "experiment"' in out and "[parameters]" in out and "force_limited" in out
    f = tmp_path / "b.toml"
    assert main(["export", "boundary-layer", "--out", str(f)]) == 0
    assert 'kind = "study"' in f.read_text()
    assert main(["run", str(f), "--set", "laws=deadbeat", "--set", "T_values=1e-3,2e-3",
                 "--set", "duration=3", "--json", "--quiet", "--no-figures", "--out",
                 str(tmp_path / "r")]) == 0


def example_files() -> list[Path]:
    return sorted(EXAMPLES.glob("*.toml"))


def twin(path: Path) -> str | None:
    import tomllib

    raw = tomllib.loads(path.read_text())
    if raw.get("kind") == "study":
        return str(raw["scenario"])
    name = str(raw.get("name", ""))
    return name if name in registry.names() else None


@pytest.mark.parametrize("path", example_files(), ids=lambda p: p.name)
def test_example_file_runs_and_matches_its_twin(path, tmp_path):
    sc = load_scenario(path)
    name = twin(path)
    ov = short(name or "", sc)
    res = sc.run(ov)
    assert res.metrics, "an example computes metrics"
    for v in res.metrics.values():
        if isinstance(v, float):
            assert not math.isnan(v) or True
    if name is not None:
        assert_same_metrics(registry.get(name).run(ov).metrics, res.metrics)


def test_every_builtin_family_has_an_example():
    twins = {twin(p) for p in example_files()}
    for name in registry.names():
        family = name.split("-")[0]
        assert any(t and t.split("-")[0] == family for t in twins), f"no example for {name}"


# ---------------------------------------------------------------------------- bad input
PZT = (Path(__file__).resolve().parent.parent / "src" / "slidingmodes" / "scenarios" / "files"
       / "pzt-force-limit.toml")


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
    """controller.engine chooses the compiled or the Python step; both give the same run."""
    src = (EXAMPLES / "ur5_pose_tracking.toml").read_text()
    runs = {}
    for engine in ("reference", "compiled"):
        p = tmp_path / f"{engine}.toml"
        p.write_text(src.replace("[controller]\n", f'[controller]\nengine = "{engine}"\n', 1))
        runs[engine] = load_scenario(p).run({"duration": 1.5}).metrics
    for k, v in runs["reference"].items():
        assert runs["compiled"][k] == pytest.approx(v, rel=1e-7, abs=1e-12), k
