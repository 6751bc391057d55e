"""Bounded ``${...}`` expressions (issue 13.1): nothing a shared file writes can hang the tool or
exhaust its memory; each refusal names the field and comes before the work."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from slidingmodes.cli import main
from slidingmodes.errors import ConfigError
from slidingmodes.experiment import expressions as ex
from slidingmodes.experiment.expressions import evaluate

#: every refusal must come well within the issue's 2 s
REFUSAL_TIME = 2.0

REFUSED = {
    "9**9**9**9": "integer power",
    "10**10**8": "integer power",
    "2**4096": "4096 bits",
    "(2**2000)*(2**2000)*(2**2000)": "integer product",
    "[0]*10**6": "repeated list",
    "'a'*10**7": "repeated list or string",
    "[[0]*1000]*1000": "repeated list",
    "-" * 5000 + "1": "characters",
    "-" * 100 + "1": "nesting",
    "(" * 300 + "1" + ")" * 300: "parse",
    "+".join(["1"] * 500): "terms",
    "+".join(["1"] * 100): "nesting",
    "1" + "0" * 5000: "characters",
    "'%0999999999d' % 1": "string formatting",
}


@pytest.mark.parametrize("expr", sorted(REFUSED))
def test_bounded_expressions_are_refused_quickly(expr: str) -> None:
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"levels\[0\]\.D") as info:
        evaluate(expr, {"F": 2.0}, where="levels[0].D")
    assert time.perf_counter() - t0 < REFUSAL_TIME
    assert REFUSED[expr] in str(info.value)


def test_power_limit_is_checked_before_computing() -> None:
    # the largest integer power allowed is computed exactly; one bit more is refused
    assert evaluate("2**4095", {}) == 2**4095
    with pytest.raises(ConfigError, match="4096 bits"):
        evaluate("2**4096", {})
    assert evaluate("(-3)**5", {}) == -243
    assert evaluate("2**-2", {}) == 0.25  # negative powers are floats, never large


def test_repeated_sequences_up_to_the_limit() -> None:
    assert len(evaluate(f"[0]*{ex.MAX_ELEMENTS}", {})) == ex.MAX_ELEMENTS
    with pytest.raises(ConfigError, match="elements"):
        evaluate(f"[0]*{ex.MAX_ELEMENTS + 1}", {})
    # nested lists count every element, shared references included
    with pytest.raises(ConfigError, match="elements"):
        evaluate("[[0, 0]] * 50001", {})


def test_ordinary_expressions_are_unchanged() -> None:
    names = {"F_r": 11.5, "T": 5e-5, "w": [1.0, 2.0, 3.0]}
    assert evaluate("2 * F_r - 1", names) == 22.0
    assert evaluate("0.5 / T", names) == pytest.approx(1e4, rel=1e-15)
    assert evaluate("max(w) * pi", names) == pytest.approx(3.0 * 3.141592653589793, rel=1e-15)
    assert evaluate("w[1] if F_r > 10 else 0", names) == 2.0
    assert evaluate("F_r > 20 or len(w)", names) == 3
    assert evaluate("F_r > 20 and len(w)", names) is False
    assert evaluate("1 in w and not 4 in w", names) is True


def test_a_bad_expression_in_a_file_exits_2_naming_the_field(tmp_path: Path, capsys) -> None:
    src = tmp_path / "pzt.toml"
    assert main(["export", "pzt-force-limit", "--out", str(src)]) == 0
    text = src.read_text()
    assert 'seed = "${seed}"' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('seed = "${seed}"', 'seed = "${9**9**9**9}"', 1))
    capsys.readouterr()
    t0 = time.perf_counter()
    code = main(["describe", str(bad)])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2
    assert elapsed < REFUSAL_TIME + 3.0  # includes loading the file and its parameter model
    assert "seed" in err and "refused" in err
    assert "Traceback" not in err


def test_an_unknown_name_lists_the_nearest_names_first() -> None:
    names = {"D_FF": 1.0, "alpha": 2.0, "T": 5e-5}
    with pytest.raises(ConfigError, match=r"unknown name 'D_F'.*nearest first: D_FF, ") as exc:
        evaluate("2 * D_F", names, where="f.toml: x")
    assert str(exc.value).index("D_FF") < str(exc.value).index("alpha")
