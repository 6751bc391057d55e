"""A missing optional extra names its install command and exits 2 (issue 13.6)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest

from slidingmodes.cli import main
from slidingmodes.errors import MissingExtraError, require_extra


def _hide(monkeypatch: Any, *modules: str) -> None:
    real = importlib.util.find_spec

    def find_spec(name: str, *args: Any, **kw: Any) -> Any:
        return None if name.split(".")[0] in modules else real(name, *args, **kw)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    for m in modules:
        monkeypatch.setitem(sys.modules, m, None)  # import m raises ImportError


def test_sweep_without_dask_exits_2_with_the_install_command(
        tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    _hide(monkeypatch, "distributed")
    code = main(["sweep", "pzt-force-limit", "--grid", "F_r=8", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert code == 2
    assert "pip install 'slidingmodes[sweep]'" in err and "internal error" not in err
    assert not (tmp_path / "s").exists()


def test_mujoco_backend_without_mujoco_names_the_extra(monkeypatch: Any) -> None:
    from slidingmodes.sim.mujoco_model import import_mujoco

    _hide(monkeypatch, "mujoco")
    with pytest.raises(MissingExtraError, match=r"pip install 'slidingmodes\[mujoco\]'"):
        import_mujoco()


def test_require_extra_passes_for_installed_modules() -> None:
    require_extra("numpy", extra="core", feature="arrays")
    with pytest.raises(MissingExtraError, match="no_such_module_xyz"):
        require_extra("no_such_module_xyz", extra="x", feature="a test")
