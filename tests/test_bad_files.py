"""Bad scenario files and --set values are clean errors (issue 13.1, 13.6, 13.7): numbers past
Python's int-to-string limit, invalid UTF-8, deep nesting, booleans where numbers are expected and
an inconsistent ``[parameters]`` table exit 2 naming the file (or the parameter), never an
internal error."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from slidingmodes.cli import main

#: every refusal is quick: it happens while reading, before anything is built
REFUSAL_TIME = 5.0


@pytest.fixture(scope="module")
def base_text(tmp_path_factory: pytest.TempPathFactory) -> str:
    out = tmp_path_factory.mktemp("export") / "pzt.toml"
    assert main(["export", "pzt-force-limit", "--out", str(out)]) == 0
    return out.read_text()


def _describe(tmp_path: Path, data: bytes, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    path = tmp_path / "bad.toml"
    path.write_bytes(data)
    capsys.readouterr()
    t0 = time.perf_counter()
    rc = main(["describe", str(path)])
    assert time.perf_counter() - t0 < REFUSAL_TIME
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err
    return rc, err


F_R = 'F_r = { default = 11.5, unit = "N", gt = 0'

FILE_CASES = {
    "huge integer in a parameter": (lambda t: t.replace(F_R, "F_r = { default = " + "9" * 5000),
                                    "TOML integers are 64-bit"),
    "integer past int64": (lambda t: t.replace(F_R, "F_r = { default = " + "9" * 30),
                           "TOML integers are 64-bit"),
    "huge integer in a table": (lambda t: t + "\n[extra]\nn = " + "1" * 5000 + "\n",
                                "64-bit"),
    "arrays nested 600 deep": (lambda t: t + "\nx = " + "[" * 600 + "]" * 600 + "\n",
                               "nested too deeply"),
    "tables nested 400 deep": (lambda t: t + "\nx = " + "{a = " * 400 + "1" + "}" * 400 + "\n",
                               "nested too deeply"),
    "arrays nested 100 deep": (lambda t: t + "\nx = " + "[" * 100 + "]" * 100 + "\n",
                               "nested"),
    "a boolean for the plant mass": (lambda t: t.replace('mass = "${mass}"', "mass = true", 1),
                                     "not a boolean"),
    "booleans for the hysteresis": (lambda t: t.replace(
        'hysteresis = "${[hysteresis_a, hysteresis_beta, hysteresis_gamma]}"',
        "hysteresis = [true, false, true]"), "not a boolean"),
    # [parameters] (13.7)
    "default outside its bounds": (lambda t: t.replace(F_R, 'F_r = { default = -1.0, unit = "N", '
                                                        "gt = 0"), "outside its bounds"),
    "bounds allowing nothing": (lambda t: t.replace(F_R, F_R + ", lt = -1"), "allow no value"),
    "equal strict bounds": (lambda t: t.replace(F_R, 'F_r = { default = 1.0, unit = "N", ge = 1,'
                                                     " lt = 1"), "allow no value"),
    "a bound of text": (lambda t: t.replace(F_R, 'F_r = { default = 11.5, unit = "N", gt = "0"'),
                        "must be a number"),
    "a boolean bound": (lambda t: t.replace(F_R, 'F_r = { default = 11.5, unit = "N", gt = true'),
                        "must be a number"),
    "bounds on a boolean parameter": (lambda t: t.replace(F_R, 'F_r = { default = true, unit = '
                                                          '"N", gt = 0'), "applies to numbers"),
    "a default of the wrong type": (lambda t: t.replace(F_R, 'F_r = { default = "a", type = '
                                                        '"float", unit = "N"'), "not of type"),
    "a list default for a float": (lambda t: t.replace(F_R, 'F_r = { default = [1.0], type = '
                                                       '"float", unit = "N"'), "does not match"),
    "a default not among the choices": (lambda t: t.replace(F_R, 'F_r = { default = 3.0, '
                                                            'choices = [1.0, 2.0], unit = "N"'),
                                        "not one of the choices"),
    "a unit that is not text": (lambda t: t.replace(F_R, 'F_r = { default = 11.5, unit = 1, '
                                                    "gt = 0"), "must be a string"),
}


@pytest.mark.parametrize("case", sorted(FILE_CASES))
def test_bad_file_is_a_clean_error(case: str, base_text: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    mutate, expected = FILE_CASES[case]
    rc, err = _describe(tmp_path, mutate(base_text).encode(), capsys)
    assert rc == 2, err
    assert "bad.toml" in err and expected in err, err


def test_invalid_utf8_names_the_file_and_line(base_text: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    data = base_text.encode() + b"\n# caf\xe9 \xff\n"
    rc, err = _describe(tmp_path, data, capsys)
    line = base_text.count("\n") + 2
    assert rc == 2 and "bad.toml" in err and f"line {line}" in err and "UTF-8" in err, err


def test_the_unchanged_file_still_loads(base_text: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _describe(tmp_path, base_text.encode(), capsys)
    assert rc == 0, err


SET_CASES = {
    "F_r=" + "9" * 5000: "thousands of digits",
    "F_r=" + "9" * 400: "400 digits",
    "F_r=" + "[" * 3000: "nested too deeply",
    "F_r=true": "not a boolean",
    "F_r=[true]": "not a boolean",
    "substeps=false": "not a boolean",
}


@pytest.mark.parametrize("item", sorted(SET_CASES))
def test_bad_set_value_is_refused_naming_the_parameter(
        item: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--set", item, "--quiet", "--json", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert item.split("=")[0] in err and SET_CASES[item] in err, err
    assert not (tmp_path / "run").exists()  # nothing ran
