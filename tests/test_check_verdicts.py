"""The pre-run check's verdicts kept between runs (:mod:`slidingmodes.analysis.verdicts`).

A stable design is analysed once and then read back (the analysis is not called again); a
changed parameter, another scenario file text or an unstable design is analysed every time;
the records can be turned off.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from slidingmodes.analysis import verdicts
from slidingmodes.cli.analyze import check_design
from slidingmodes.errors import ParameterError


@pytest.fixture
def records(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("SLIDINGMODES_NO_CHECK_CACHE", raising=False)
    return tmp_path / "slidingmodes-checks"


def test_keys_and_records(records: Path, tmp_path: Path,
                          monkeypatch: pytest.MonkeyPatch) -> None:
    k = verdicts.design_key("s", None, {"a": 1.0})
    assert k == verdicts.design_key("s", None, {"a": 1.0})
    assert k != verdicts.design_key("s", None, {"a": 1.5})
    assert k != verdicts.design_key("t", None, {"a": 1.0})
    f = tmp_path / "s.toml"
    f.write_text("x = 1\n")
    kf = verdicts.design_key("s", str(f), {"a": 1.0})
    f.write_text("x = 2\n")
    assert kf != verdicts.design_key("s", str(f), {"a": 1.0})
    assert verdicts.lookup(k) is None
    verdicts.record(k, verdicts.NOTE, "no model")
    assert verdicts.lookup(k) == (verdicts.NOTE, "no model")
    assert (records / f"{k}.json").is_file()
    monkeypatch.setenv("SLIDINGMODES_NO_CHECK_CACHE", "1")
    assert verdicts.folder() is None and verdicts.lookup(k) is None


def test_a_stable_design_is_analysed_once(records: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import slidingmodes.linearize.precheck as pre

    calls: list[dict[str, object]] = []
    real = pre.check_before_run

    def counting(ref, overrides, defaults):  # type: ignore[no-untyped-def]
        calls.append(dict(overrides))
        return real(ref, overrides, defaults)

    monkeypatch.setattr(pre, "check_before_run", counting)
    check_design("pzt-force-limit", {"duration": 0.01})
    check_design("pzt-force-limit", {"duration": 0.01})
    assert len(calls) == 1  # the second check read the record
    check_design("pzt-force-limit", {"duration": 0.01, "D": 3000.0})
    assert len(calls) == 2  # another design: analysed
    for _ in range(2):  # unstable: refused every time, never recorded
        with pytest.raises(ParameterError, match="spectral radius"):
            check_design("pzt-force-limit", {"duration": 0.01, "k_e": 3e7})
    assert len(calls) == 4
    assert len(list(records.glob("*.json"))) == 2
